//! Every figure the user docs quote from the committed record is checked against `results/`.
//!
//! A doc quotes a figure in a table with a `figure` and a `source` column; the source reads
//! `` `file` › section › row › column `` (see [`lookup`]). The figure must equal what the file
//! holds at the printed precision, so a regenerated record with other numbers fails here until
//! the doc is updated. A decimal number in the rest of the text (outside code) must be one of the
//! doc's checked figures: a figure quoted without a source fails too.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Docs outside this check: `reference-implementations.md` quotes facts of other projects' code,
/// none from `results/`.
const NOT_RESULTS: &[&str] = &["reference-implementations.md"];

/// Words after which a decimal number is a version, not a figure (`WordNet 3.0`, `CC BY 4.0`).
const VERSION_WORDS: &[&str] = &["WordNet", "ConceptNet", "BY", "BY-SA", "PDDL-", "nltk", "v"];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn user_docs(root: &Path) -> Vec<PathBuf> {
    let mut docs = vec![root.join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/ exists")
        .map(|e| e.expect("a docs/ entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .filter(|p| !NOT_RESULTS.iter().any(|n| p.file_name().is_some_and(|f| f == *n)))
        .collect();
    more.sort();
    docs.extend(more);
    docs
}

fn cells(line: &str) -> Vec<String> {
    let t = line.trim();
    let t = t.strip_prefix('|').unwrap_or(t);
    let t = t.strip_suffix('|').unwrap_or(t);
    t.split('|').map(|c| c.trim().replace("**", "")).collect()
}

fn is_separator(line: &str) -> bool {
    line.trim().starts_with('|') && line.chars().all(|c| matches!(c, '|' | '-' | ':' | ' '))
}

/// The decimal numbers of a text, without their signs (`+7.1` and `-7.1` are both `7.1`).
fn decimals(text: &str) -> Vec<String> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() && (i == 0 || !(b[i - 1].is_ascii_digit() || b[i - 1] == b'.')) {
            let start = i;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
            if i + 1 < b.len() && b[i] == b'.' && b[i + 1].is_ascii_digit() {
                i += 1;
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
                let version = (b.get(i) == Some(&b'.') && b.get(i + 1).is_some_and(u8::is_ascii_digit)) || {
                    let before = text[..start].trim_end();
                    VERSION_WORDS.iter().any(|w| before.ends_with(w))
                };
                if !version {
                    out.push(text[start..i].to_string());
                }
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Inline code spans removed (a path or a command is not a figure).
fn without_code_spans(line: &str) -> String {
    line.split('`').step_by(2).collect::<Vec<_>>().join(" ")
}

/// One quoted figure and where it comes from.
struct Quote {
    line: usize,
    figure: String,
    source: String,
}

/// The quotes of a doc and its decimal numbers outside figure tables and code.
fn scan(text: &str) -> (Vec<Quote>, Vec<(usize, String)>) {
    let lines: Vec<&str> = text.lines().collect();
    let (mut quotes, mut prose) = (Vec::new(), Vec::new());
    let (mut fenced, mut i) = (false, 0);
    while i < lines.len() {
        let line = lines[i];
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            i += 1;
            continue;
        }
        if fenced {
            i += 1;
            continue;
        }
        let header = cells(line);
        let figure_col = header.iter().position(|c| c == "figure");
        let source_col = header.iter().position(|c| c == "source");
        if let (true, Some(f), Some(s)) = (line.trim_start().starts_with('|'), figure_col, source_col) {
            i += 1;
            while i < lines.len() && lines[i].trim_start().starts_with('|') {
                if !is_separator(lines[i]) {
                    let row = cells(lines[i]);
                    let (figure, source) = (row.get(f).cloned().unwrap_or_default(), row.get(s).cloned());
                    quotes.push(Quote { line: i + 1, figure, source: source.unwrap_or_default() });
                }
                i += 1;
            }
            continue;
        }
        for d in decimals(&without_code_spans(line)) {
            prose.push((i + 1, d));
        }
        i += 1;
    }
    (quotes, prose)
}

/// The lines of a section of a markdown file: from the heading whose text starts with `section`
/// to the next heading (`*`: the whole file).
fn section<'a>(text: &'a str, section: &str) -> Result<Vec<&'a str>, String> {
    if section == "*" {
        return Ok(text.lines().collect());
    }
    let mut lines =
        text.lines().skip_while(|l| !(l.starts_with('#') && l.trim_start_matches('#').trim().starts_with(section)));
    lines.next().ok_or_else(|| format!("no heading starting with '{section}'"))?;
    Ok(lines.take_while(|l| !l.starts_with('#')).collect())
}

/// The table cell (or, without a column, the line) a markdown source names.
fn markdown_value(lines: &[&str], row: &str, column: Option<&str>) -> Result<String, String> {
    let Some(column) = column else {
        return lines
            .iter()
            .map(|l| l.trim().replace("**", ""))
            .find(|l| l.starts_with(row))
            .ok_or_else(|| format!("no line starting with '{row}'"));
    };
    let mut header: Option<Vec<String>> = None;
    for line in lines {
        if !line.trim_start().starts_with('|') {
            header = None;
            continue;
        }
        if is_separator(line) {
            continue;
        }
        let c = cells(line);
        match &header {
            None => header = Some(c),
            Some(h) => {
                let label_matches =
                    c.first().is_some_and(|c0| c0 == row) || (c.len() > 1 && format!("{} / {}", c[0], c[1]) == row);
                if let (true, Some(k)) = (label_matches, h.iter().position(|x| x == column)) {
                    return c.get(k).cloned().ok_or_else(|| format!("row '{row}' has no column '{column}'"));
                }
            }
        }
    }
    Err(format!("no table row '{row}' with a column '{column}'"))
}

/// A CSV source: `selector` is `key=value[,key=value]`, `column` a column name, `×100` appended
/// for a fraction printed in percent.
fn csv_value(path: &Path, selector: &str, column: &str) -> Result<f64, String> {
    let (column, scale) = match column.strip_suffix(" ×100") {
        Some(c) => (c, 100.0),
        None => (column, 1.0),
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| e.to_string())?;
    let headers = reader.headers().map_err(|e| e.to_string())?.clone();
    let index = |name: &str| headers.iter().position(|h| h == name).ok_or_else(|| format!("no column '{name}'"));
    let keys: Vec<(usize, &str)> = selector
        .split(',')
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("selector '{kv}' is not key=value"))?;
            Ok((index(k)?, v))
        })
        .collect::<Result<_, String>>()?;
    let col = index(column)?;
    for record in reader.records() {
        let record = record.map_err(|e| e.to_string())?;
        if keys.iter().all(|(k, v)| record.get(*k) == Some(*v)) {
            let text = record.get(col).unwrap_or_default();
            return text.parse::<f64>().map(|v| v * scale).map_err(|e| format!("'{text}': {e}"));
        }
    }
    Err(format!("no row {selector}"))
}

/// Whether `figure` prints `value`: equal within half a unit of its last printed digit.
fn prints(figure: &str, value: f64) -> bool {
    let Ok(f) = figure.parse::<f64>() else { return false };
    let digits = figure.split_once('.').map_or(0, |(_, d)| d.len());
    (value - f).abs() <= 0.5 * 10f64.powi(-(digits as i32)) + 1e-9
}

/// Whether `text` holds `figure` as a whole: not as part of a longer number (`0.5` is not in `10.5`).
fn contains_figure(text: &str, figure: &str) -> bool {
    // A '.' continues a number only next to a digit ("10.5"), not as a full stop ("1.3.").
    let joins = |near: Option<char>, far: Option<char>| {
        near.is_some_and(|c| c.is_ascii_digit() || (c == '.' && far.is_some_and(|f| f.is_ascii_digit())))
    };
    text.match_indices(figure).any(|(i, _)| {
        let mut before = text[..i].chars().rev();
        let mut after = text[i + figure.len()..].chars();
        !joins(before.next(), before.next()) && !joins(after.next(), after.next())
    })
}

/// Checks one quote against its source under `root`.
fn lookup(root: &Path, q: &Quote) -> Result<(), String> {
    let rest = q.source.strip_prefix('`').ok_or("a source starts with `file`")?;
    let (file, rest) = rest.split_once('`').ok_or("a source's file ends with `")?;
    let parts: Vec<&str> = rest.split(" › ").skip(1).map(str::trim).collect();
    let path = root.join(file);
    if file.ends_with(".csv") {
        let [selector, column] = parts[..] else {
            return Err("a CSV source is `file` › key=value › column".into());
        };
        let value = csv_value(&path, selector, column)?;
        return if prints(&q.figure, value) { Ok(()) } else { Err(format!("the file holds {value}")) };
    }
    let (sec, row, column) = match parts[..] {
        [s, r] => (s, r, None),
        [s, r, c] => (s, r, Some(c)),
        _ => return Err("a source is `file` › section › row [› column]".into()),
    };
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let found = markdown_value(&section(&text, sec)?, row, column)?;
    if contains_figure(&found, &q.figure) {
        Ok(())
    } else {
        Err(format!("the file holds '{found}'"))
    }
}

/// Every problem of one doc: stale or unresolvable figures, and prose decimals no quote checks.
fn problems(root: &Path, name: &str, text: &str) -> (usize, Vec<String>) {
    let (quotes, prose) = scan(text);
    let mut out = Vec::new();
    let mut checked = BTreeSet::new();
    for q in &quotes {
        if q.figure.is_empty() {
            out.push(format!("{name}:{}: a figure row without a figure", q.line));
            continue;
        }
        match lookup(root, q) {
            Ok(()) => checked.extend(decimals(&q.figure)),
            Err(e) => out.push(format!("{name}:{}: '{}' from {}: {e}", q.line, q.figure, q.source)),
        }
    }
    for (line, d) in prose {
        if !checked.contains(&d) {
            out.push(format!("{name}:{line}: {d} is quoted without a source (put it in a figure table)"));
        }
    }
    (quotes.len(), out)
}

#[test]
fn every_quoted_figure_matches_the_committed_results() {
    let root = repo_root();
    let mut all = Vec::new();
    let mut findings_quotes = 0;
    for doc in user_docs(&root) {
        let text = std::fs::read_to_string(&doc).expect("a readable doc");
        let name = doc.strip_prefix(&root).unwrap_or(&doc).display().to_string();
        let (n, p) = problems(&root, &name, &text);
        if name.ends_with("findings.md") {
            findings_quotes = n;
        }
        all.extend(p);
    }
    assert!(
        findings_quotes >= 50,
        "docs/findings.md quotes {findings_quotes} checked figures: its tables were not read"
    );
    assert!(all.is_empty(), "figures that do not match results/:\n{}", all.join("\n"));
}

#[test]
fn a_stale_or_unsourced_figure_fails() {
    let dir = tempfile::tempdir().expect("a temp dir");
    std::fs::write(dir.path().join("t.csv"), "model,re\nSGFN,0.132981\n").expect("write");
    std::fs::write(dir.path().join("t.md"), "## o160r26\n\n| model | RE |\n|---|---|\n| SGFN | 13.3 ± 0.6 |\n")
        .expect("write");
    let doc = |figure_csv: &str, figure_md: &str, prose: &str| {
        format!(
            "{prose}\n\n| what | figure | source |\n|---|---|---|\n\
             | a | {figure_csv} | `t.csv` › model=SGFN › re ×100 |\n\
             | b | {figure_md} | `t.md` › o160r26 › SGFN › RE |\n"
        )
    };
    let (n, ok) = problems(dir.path(), "doc", &doc("13.3", "13.3 ± 0.6", "SGFN gets 13.3 (WordNet 3.0, `v0.26`)."));
    assert_eq!((n, ok), (2, vec![]));
    let (_, stale) = problems(dir.path(), "doc", &doc("13.4", "13.3 ± 0.7", ""));
    assert_eq!(stale.len(), 2, "{stale:?}");
    assert!(!contains_figure("10.5", "0.5") && !contains_figure("0.55", "0.5") && contains_figure("SE 0.5;", "0.5"));
    assert!(contains_figure("Obj@1 Δ +0.7 [+0.2, +1.3].", "+0.7 [+0.2, +1.3]"));
    let (_, unsourced) = problems(dir.path(), "doc", &doc("13.3", "13.3 ± 0.6", "SGFN gets 14.2."));
    assert_eq!(unsourced.len(), 1, "{unsourced:?}");
}
