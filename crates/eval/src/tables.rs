//! Table II of the paper (Markdown, LaTeX booktabs, CSV) and the ablation table.
//!
//! Layout as the paper's Table II: one row per model, one column group per setting (O160R26,
//! O27R7, then any other setting present), columns RE, RE_single, Obj@1, Obj@5, in percent.
//! Several seeds of a (model, setting) give `mean ± std` (sample standard deviation, n − 1);
//! one seed gives the value alone. The best of **our** rows per column is bold (only when at
//! least two of our rows have a value there). The paper's published numbers follow as reference
//! rows, clearly marked ([`paper_reference_rows`]); a reference value that is absent prints as
//! `n/a` with a footnote.

use crate::stats::mean_sd;
use crate::{EvalError, Metrics, Result};
use ksgn_vocab::Setting;
use serde::{Deserialize, Serialize};

/// One finished run: a model in a setting with one seed, and its test metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Row label, e.g. `"SGPN"`, `"SGFN"`, `"KSGN (internal KG)"`, `"KSGN (external KG)"`.
    pub model: String,
    pub setting: Setting,
    pub seed: u64,
    pub metrics: Metrics,
}

/// A published row of the paper's Table II. Values in **percent**, as printed in the paper;
/// `None` = not retrieved (rendered `n/a`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceRow {
    pub model: String,
    pub setting: Setting,
    pub re: Option<f64>,
    pub re_single: Option<f64>,
    pub obj1: Option<f64>,
    pub obj5: Option<f64>,
}

/// The paper's Table II as published (Qiu & Christensen 2023, "3D Scene Graph Prediction on
/// Point Clouds Using Knowledge Graphs", Table II; fractions, as printed), embedded from
/// `data/paper_table2.csv` (see `data/SOURCES.md`).
pub const PAPER_TABLE2_CSV: &str = include_str!("../data/paper_table2.csv");

/// Row labels of the paper's model keys (the labels of our Table II rows).
const PAPER_MODELS: [(&str, &str); 4] = [
    ("sgpn", "SGPN"),
    ("sgfn", "SGFN"),
    ("ksgn_internal", "KSGN (internal KG)"),
    ("ksgn_external", "KSGN (external KG)"),
];

/// The paper's published Table II rows: SGPN, SGFN, KSGN with internal / external KG × O160R26
/// and O27R7 (settings outer), in percent, parsed from [`PAPER_TABLE2_CSV`].
pub fn paper_reference_rows() -> Vec<ReferenceRow> {
    parse_paper_table2(PAPER_TABLE2_CSV).expect("the embedded Table II parses (tested)")
}

/// Parses a Table II CSV of the form of [`PAPER_TABLE2_CSV`]: `#` comment lines, a header
/// `model,{setting}_{metric},…` with metrics `re`, `re_single`, `obj1`, `obj5`, and one line per
/// model key (`sgpn`, `sgfn`, `ksgn_internal`, `ksgn_external`) with fractions. Returns one row
/// per (setting, model), settings in header order, values converted to percent.
pub fn parse_paper_table2(text: &str) -> Result<Vec<ReferenceRow>> {
    let path = std::path::Path::new("data/paper_table2.csv");
    let csv_err = |source| EvalError::Csv { path: path.to_path_buf(), source };
    let mut reader = csv::ReaderBuilder::new().comment(Some(b'#')).from_reader(text.as_bytes());
    let header = reader.headers().map_err(csv_err)?.clone();
    let header_line = header.position().map_or(1, |p| p.line());
    let bad = |line: u64, msg: String| EvalError::PaperTable { line, msg };
    if header.get(0) != Some("model") {
        return Err(bad(header_line, format!("the first column is {:?}, expected \"model\"", header.get(0))));
    }
    // (setting, metric index) of every value column.
    let mut columns: Vec<(Setting, usize)> = Vec::new();
    for name in header.iter().skip(1) {
        let parsed = name.split_once('_').and_then(|(setting, metric)| {
            let j = ["re", "re_single", "obj1", "obj5"].iter().position(|m| *m == metric)?;
            Some((setting.parse::<Setting>().ok()?, j))
        });
        columns.push(parsed.ok_or_else(|| bad(header_line, format!("unknown column {name:?}")))?);
    }
    let mut settings: Vec<Setting> = Vec::new();
    for &(setting, _) in &columns {
        if !settings.contains(&setting) {
            settings.push(setting);
        }
    }
    // Per model line: its label and the four values of each setting.
    let mut models: Vec<(&str, Vec<[Option<f64>; 4]>)> = Vec::new();
    for record in reader.records() {
        let record = record.map_err(csv_err)?;
        let line = record.position().map_or(0, |p| p.line());
        let key = &record[0];
        let label = PAPER_MODELS
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, label)| *label)
            .ok_or_else(|| bad(line, format!("unknown model key {key:?}")))?;
        let mut cells = vec![[None; 4]; settings.len()];
        for (field, &(setting, j)) in record.iter().skip(1).zip(&columns) {
            let fraction: f64 = field.trim().parse().map_err(|_| bad(line, format!("{field:?} is not a number")))?;
            let s = settings.iter().position(|&x| x == setting).expect("settings come from the columns");
            cells[s][j] = Some(100.0 * fraction);
        }
        models.push((label, cells));
    }
    let rows = settings
        .iter()
        .enumerate()
        .flat_map(|(s, &setting)| {
            models.iter().map(move |(label, cells)| {
                let [re, re_single, obj1, obj5] = cells[s];
                ReferenceRow { model: label.to_string(), setting, re, re_single, obj1, obj5 }
            })
        })
        .collect();
    Ok(rows)
}

const METRIC_NAMES: [&str; 4] = ["RE", "RE_single", "Obj@1", "Obj@5"];
const METRIC_LATEX: [&str; 4] = ["RE", "RE$_\\mathrm{single}$", "Obj@1", "Obj@5"];
const NA_FOOTNOTE: &str = "n/a: the paper's published value could not be retrieved for this \
reproduction (see crates/eval/data/SOURCES.md); no number was filled in from memory.";

/// Mean and sample standard deviation (percent) of one cell.
#[derive(Debug, Clone, Copy)]
struct Cell {
    mean: f64,
    std: Option<f64>,
}

struct Row {
    model: String,
    /// `[setting][metric]`.
    cells: Vec<[Option<Cell>; 4]>,
    /// Seeds per setting.
    seeds: Vec<usize>,
}

fn metric_values(m: &Metrics) -> [f64; 4] {
    [m.re, m.re_single, m.obj_at_1, m.obj_at_5].map(|v| 100.0 * v)
}

/// Settings of the columns: the paper's two, then any other setting present, in enum order.
fn table_settings(results: &[RunResult], always: &[Setting]) -> Vec<Setting> {
    let mut s: Vec<Setting> = always.to_vec();
    let mut extra: Vec<Setting> = results.iter().map(|r| r.setting).filter(|x| !s.contains(x)).collect();
    extra.sort();
    extra.dedup();
    s.extend(extra);
    s
}

/// Aggregates runs into rows (models in order of first appearance).
fn our_rows(results: &[RunResult], settings: &[Setting]) -> Vec<Row> {
    let mut models: Vec<&str> = Vec::new();
    for r in results {
        if !models.contains(&r.model.as_str()) {
            models.push(&r.model);
        }
    }
    models
        .into_iter()
        .map(|model| {
            let mut cells = Vec::new();
            let mut seeds = Vec::new();
            for &setting in settings {
                let runs: Vec<[f64; 4]> = results
                    .iter()
                    .filter(|r| r.model == model && r.setting == setting)
                    .map(|r| metric_values(&r.metrics))
                    .collect();
                seeds.push(runs.len());
                cells.push(std::array::from_fn(|j| {
                    let vals: Vec<f64> = runs.iter().map(|v| v[j]).collect();
                    mean_sd(&vals).map(|m| Cell { mean: m.mean, std: m.sd })
                }));
            }
            Row { model: model.to_string(), cells, seeds }
        })
        .collect()
}

fn reference_rows(reference: &[ReferenceRow], settings: &[Setting]) -> Vec<Row> {
    let mut models: Vec<&str> = Vec::new();
    for r in reference {
        if !models.contains(&r.model.as_str()) {
            models.push(&r.model);
        }
    }
    models
        .into_iter()
        .map(|model| {
            let cells = settings
                .iter()
                .map(|&setting| {
                    let row = reference.iter().find(|r| r.model == model && r.setting == setting);
                    let vals = row.map_or([None; 4], |r| [r.re, r.re_single, r.obj1, r.obj5]);
                    vals.map(|v| v.filter(|x| x.is_finite()).map(|mean| Cell { mean, std: None }))
                })
                .collect();
            Row { model: model.to_string(), cells, seeds: vec![0; settings.len()] }
        })
        .collect()
}

fn fmt_mean(x: f64) -> String {
    format!("{x:.2}")
}

/// Per column (`[setting][metric]`), the formatted best mean among `rows` when ≥ 2 rows have a
/// value (compared after rounding, so equal printed values are all bold).
fn best_of(rows: &[Row], n_settings: usize) -> Vec<[Option<String>; 4]> {
    (0..n_settings)
        .map(|s| {
            std::array::from_fn(|j| {
                let vals: Vec<f64> = rows.iter().filter_map(|r| r.cells[s][j]).map(|c| c.mean).collect();
                if vals.len() < 2 {
                    return None;
                }
                let best = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                Some(fmt_mean(best))
            })
        })
        .collect()
}

/// `(text, is_na)` of a cell in the given style.
fn fmt_cell(
    cell: Option<Cell>,
    reference: bool,
    best: &Option<String>,
    pm: &str,
    bold: fn(&str) -> String,
) -> (String, bool) {
    match cell {
        None if reference => ("n/a".to_string(), true),
        None => ("–".to_string(), false),
        Some(c) => {
            let mean = fmt_mean(c.mean);
            let text = match c.std {
                Some(sd) => format!("{mean} {pm} {sd:.2}"),
                None => mean.clone(),
            };
            if !reference && best.as_deref() == Some(mean.as_str()) {
                (bold(&text), false)
            } else {
                (text, false)
            }
        }
    }
}

fn seeds_text(seeds: &[usize]) -> String {
    let present: Vec<usize> = seeds.iter().copied().filter(|&n| n > 0).collect();
    match present.as_slice() {
        [] => "0".to_string(),
        [first, rest @ ..] if rest.iter().all(|n| n == first) => first.to_string(),
        _ => seeds.iter().map(|n| n.to_string()).collect::<Vec<_>>().join("/"),
    }
}

fn markdown(results: &[RunResult], reference: &[ReferenceRow], header_note: &str, settings: &[Setting]) -> String {
    let ours = our_rows(results, settings);
    let refs = reference_rows(reference, settings);
    let best = best_of(&ours, settings.len());
    let mut out = String::new();
    for line in header_note.lines() {
        out.push_str(&format!("> {line}\n"));
    }
    if !header_note.trim().is_empty() {
        out.push('\n');
    }
    let mut head = vec!["Model".to_string(), "Seeds".to_string()];
    for s in settings {
        head.extend(METRIC_NAMES.iter().map(|m| format!("{} {m}", s.name().to_uppercase())));
    }
    out.push_str(&format!("| {} |\n", head.join(" | ")));
    let align: Vec<&str> = std::iter::once(":---").chain(std::iter::repeat_n("---:", head.len() - 1)).collect();
    out.push_str(&format!("|{}|\n", align.join("|")));
    let mut any_na = false;
    let bold = |t: &str| format!("**{t}**");
    for (rows, reference) in [(&ours, false), (&refs, true)] {
        for row in rows {
            let label = if reference { format!("*Paper:* {}", row.model) } else { row.model.clone() };
            let seeds = if reference { "–".to_string() } else { seeds_text(&row.seeds) };
            let mut cells = vec![label, seeds];
            for (s, group) in row.cells.iter().enumerate() {
                for (j, &c) in group.iter().enumerate() {
                    let (t, na) = fmt_cell(c, reference, &best[s][j], "±", bold);
                    any_na |= na;
                    cells.push(t);
                }
            }
            out.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
    }
    out.push_str("\nValues in %: mean ± sample std over seeds (value alone for one seed; a/b = seeds per setting); ");
    out.push_str("– = not run or undefined. ");
    out.push_str("**Bold**: best of our rows per column.");
    if !refs.is_empty() {
        out.push_str(" Rows marked *Paper:* are the numbers published by Qiu & Christensen (Table II), not our runs.");
    }
    out.push('\n');
    if any_na {
        out.push_str(&format!("\n{NA_FOOTNOTE}\n"));
    }
    out
}

/// Table II as Markdown: `header_note` (e.g. "numbers come from synthetic scans") as a quote
/// above the table, our rows, then the paper's rows marked `*Paper:*`, then the legend.
pub fn table2_markdown(results: &[RunResult], reference: &[ReferenceRow], header_note: &str) -> String {
    let settings = table_settings(results, &[Setting::O160R26, Setting::O27R7]);
    markdown(results, reference, header_note, &settings)
}

/// The ablation runs (KG none / internal / stats / external, external without each source,
/// T = 1, 2, 3) as one Markdown table, same columns as Table II, settings that occur only.
pub fn ablation_markdown(results: &[RunResult]) -> String {
    let settings = table_settings(results, &[]);
    markdown(results, &[], "", &settings)
}

fn latex_escape(s: &str) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        match ch {
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(ch);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '\\' => out.push_str("\\textbackslash{}"),
            _ => out.push(ch),
        }
    }
    out
}

/// Table II as a LaTeX `tabular` (booktabs): a `\multicolumn` group per setting, best of our
/// rows in `\textbf`, the paper's rows under their own `\midrule`. `header_note` becomes `%`
/// comment lines above the table.
pub fn table2_latex(results: &[RunResult], reference: &[ReferenceRow], header_note: &str) -> String {
    let settings = table_settings(results, &[Setting::O160R26, Setting::O27R7]);
    let ours = our_rows(results, &settings);
    let refs = reference_rows(reference, &settings);
    let best = best_of(&ours, settings.len());
    let n_cols = 2 + 4 * settings.len();
    let mut out = String::new();
    for line in header_note.lines() {
        out.push_str(&format!("% {line}\n"));
    }
    out.push_str("% requires \\usepackage{booktabs}\n");
    out.push_str(&format!("\\begin{{tabular}}{{lc{}}}\n\\toprule\n", " cccc".repeat(settings.len())));
    let groups: Vec<String> =
        settings.iter().map(|s| format!("\\multicolumn{{4}}{{c}}{{{}}}", s.name().to_uppercase())).collect();
    out.push_str(&format!(" & & {} \\\\\n", groups.join(" & ")));
    let rules: Vec<String> =
        (0..settings.len()).map(|i| format!("\\cmidrule(lr){{{}-{}}}", 3 + 4 * i, 6 + 4 * i)).collect();
    out.push_str(&format!("{}\n", rules.join(" ")));
    let mut head = vec!["Model".to_string(), "Seeds".to_string()];
    for _ in &settings {
        head.extend(METRIC_LATEX.iter().map(|m| m.to_string()));
    }
    out.push_str(&format!("{} \\\\\n\\midrule\n", head.join(" & ")));
    let bold = |t: &str| format!("\\textbf{{{t}}}");
    let mut any_na = false;
    for (rows, reference) in [(&ours, false), (&refs, true)] {
        if reference && !rows.is_empty() {
            out.push_str(&format!(
                "\\midrule\n\\multicolumn{{{n_cols}}}{{l}}{{\\textit{{Published (Qiu \\& Christensen, Table II)}}}} \\\\\n"
            ));
        }
        for row in rows {
            let seeds = if reference { "--".to_string() } else { seeds_text(&row.seeds) };
            let mut cells = vec![latex_escape(&row.model), seeds];
            for (s, group) in row.cells.iter().enumerate() {
                for (j, &c) in group.iter().enumerate() {
                    let (t, na) = fmt_cell(c, reference, &best[s][j], "$\\pm$", bold);
                    any_na |= na;
                    cells.push(if t == "–" { "--".to_string() } else { t });
                }
            }
            out.push_str(&format!("{} \\\\\n", cells.join(" & ")));
        }
    }
    out.push_str("\\bottomrule\n\\end{tabular}\n");
    out.push_str("% Values in %: mean $\\pm$ sample std over seeds (a/b = seeds per setting); -- = not run or undefined; bold = best of our rows.\n");
    if any_na {
        out.push_str(&format!("% {NA_FOOTNOTE}\n"));
    }
    out
}

/// Table II as CSV, one line per (row, setting):
/// `model,source,setting,n_seeds,re_mean,re_std,re_single_mean,re_single_std,obj1_mean,obj1_std,obj5_mean,obj5_std`
/// with `source` = `ours` or `paper`, values in percent (6 decimals), empty when absent.
pub fn table2_csv(results: &[RunResult], reference: &[ReferenceRow]) -> String {
    let settings = table_settings(results, &[Setting::O160R26, Setting::O27R7]);
    let ours = our_rows(results, &settings);
    let refs = reference_rows(reference, &settings);
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = [
        "model",
        "source",
        "setting",
        "n_seeds",
        "re_mean",
        "re_std",
        "re_single_mean",
        "re_single_std",
        "obj1_mean",
        "obj1_std",
        "obj5_mean",
        "obj5_std",
    ];
    let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.6}"));
    // Writing into a Vec cannot fail.
    w.write_record(header).expect("in-memory csv");
    for (rows, source) in [(&ours, "ours"), (&refs, "paper")] {
        for row in rows {
            for (s, setting) in settings.iter().enumerate() {
                if source == "ours" && row.seeds[s] == 0 {
                    continue;
                }
                let mut rec = vec![
                    row.model.clone(),
                    source.to_string(),
                    setting.name().to_string(),
                    if source == "ours" { row.seeds[s].to_string() } else { String::new() },
                ];
                for c in row.cells[s] {
                    rec.push(num(c.map(|c| c.mean)));
                    rec.push(num(c.and_then(|c| c.std)));
                }
                w.write_record(&rec).expect("in-memory csv");
            }
        }
    }
    String::from_utf8(w.into_inner().expect("in-memory csv")).expect("csv of UTF-8 strings")
}

#[cfg(test)]
mod tests;
