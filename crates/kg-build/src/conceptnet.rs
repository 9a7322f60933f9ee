//! ConceptNet 5.7 assertions (`conceptnet-assertions-5.7.0.csv.gz`,
//! docs/reference-implementations.md §6.2): one assertion per line, 5 tab-separated columns
//! (assertion URI, relation URI, start URI, end URI, JSON info), no header. Streamed line by line
//! through a gzip decoder in bounded memory. Lines that do not have that shape are a **counted
//! skip** (the dump is large and occasionally dirty); a truncated or corrupt gzip stream is an
//! error naming the file and the last good line.

use crate::error::{KgError, Result};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// One assertion, borrowing the current line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assertion<'a> {
    /// `/a/[/r/<Rel>/,<start>/,<end>/]`
    pub uri: &'a str,
    /// `/r/<Rel>`
    pub rel: &'a str,
    pub start: &'a str,
    pub end: &'a str,
    /// The JSON object of column 5 (not parsed unless asked).
    pub info: &'a str,
}

impl Assertion<'_> {
    /// The `"weight"` of the info column, found without a full JSON parse.
    pub fn weight(&self) -> Option<f64> {
        let i = self.info.find("\"weight\":")? + 9;
        let rest = self.info[i..].trim_start();
        let end = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e' || c == 'E'))
            .unwrap_or(rest.len());
        rest[..end].parse().ok()
    }
}

/// Line counts of one pass.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ParseStats {
    pub lines: usize,
    pub assertions: usize,
    /// Lines skipped because they are not 5 tab-separated columns of the expected shape.
    pub dirty: usize,
    /// Up to 10 skipped lines as (1-based line number, reason).
    pub first_dirty: Vec<(usize, String)>,
    pub bytes: u64,
}

/// Opens a ConceptNet dump: gzip (detected by its magic bytes) or plain text.
pub fn open(path: &Path) -> Result<Box<dyn BufRead>> {
    let mut f = std::fs::File::open(path).map_err(|e| KgError::io(path, e))?;
    let mut magic = [0u8; 2];
    let n = f.read(&mut magic).map_err(|e| KgError::io(path, e))?;
    let f = std::fs::File::open(path).map_err(|e| KgError::io(path, e))?;
    Ok(if n == 2 && magic == [0x1f, 0x8b] {
        Box::new(BufReader::with_capacity(
            1 << 20,
            flate2::read::MultiGzDecoder::new(BufReader::with_capacity(1 << 20, f)),
        ))
    } else {
        Box::new(BufReader::with_capacity(1 << 20, f))
    })
}

/// Streams every assertion of the dump at `path` into `f`. Dirty lines are a counted skip, but a
/// dump without a single usable assertion is an error naming its first dirty line.
pub fn for_each_assertion(path: &Path, f: impl FnMut(&Assertion)) -> Result<ParseStats> {
    let stats = read_assertions(open(path)?, path, f)?;
    if stats.assertions == 0 {
        return Err(match stats.first_dirty.first() {
            Some((line, reason)) => KgError::parse(
                path,
                *line,
                format!(
                    "no usable assertion in {} lines ({} dirty); first dirty line: {reason}",
                    stats.lines, stats.dirty
                ),
            ),
            None => KgError::Format { file: path.to_path_buf(), msg: "no assertion: the dump is empty".into() },
        });
    }
    Ok(stats)
}

/// Streams the assertions of `r` into `f` (`path` names the source in errors).
pub fn read_assertions<R: BufRead>(mut r: R, path: &Path, mut f: impl FnMut(&Assertion)) -> Result<ParseStats> {
    let mut stats = ParseStats::default();
    let mut buf = Vec::with_capacity(4096);
    loop {
        buf.clear();
        let n = r.read_until(b'\n', &mut buf).map_err(|source| KgError::Gzip {
            file: PathBuf::from(path),
            line: stats.lines,
            source,
        })?;
        if n == 0 {
            break;
        }
        stats.lines += 1;
        stats.bytes += n as u64;
        let mut line = &buf[..];
        if line.last() == Some(&b'\n') {
            line = &line[..line.len() - 1];
        }
        match split_line(line) {
            Ok(a) => {
                stats.assertions += 1;
                f(&a);
            }
            Err(reason) => {
                stats.dirty += 1;
                if stats.first_dirty.len() < 10 {
                    stats.first_dirty.push((stats.lines, reason));
                }
            }
        }
    }
    Ok(stats)
}

fn split_line(line: &[u8]) -> std::result::Result<Assertion<'_>, String> {
    let text = std::str::from_utf8(line).map_err(|e| format!("not UTF-8 ({e})"))?;
    let mut cols = text.splitn(6, '\t');
    let mut next = || cols.next();
    let (uri, rel, start, end, info) = (next(), next(), next(), next(), next());
    let extra = next();
    match (uri, rel, start, end, info, extra) {
        (Some(uri), Some(rel), Some(start), Some(end), Some(info), None) => {
            if !uri.starts_with("/a/") || !rel.starts_with("/r/") {
                return Err(format!("columns 1–2 are not an assertion and a relation URI ('{}')", truncate(text)));
            }
            if !info.starts_with('{') {
                return Err("column 5 is not a JSON object".into());
            }
            Ok(Assertion { uri, rel, start, end, info })
        }
        _ => {
            Err(format!("expected 5 tab-separated columns, found {} ('{}')", text.split('\t').count(), truncate(text)))
        }
    }
}

fn truncate(s: &str) -> &str {
    match s.char_indices().nth(80) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

/// The English term of a concept URI: `/c/en/chair/n` → `chair`; `None` for other languages and
/// non-concept ends (URLs, `/r/dbpedia/...`).
pub fn english_term(uri: &str) -> Option<&str> {
    let rest = uri.strip_prefix("/c/en/")?;
    let term = rest.split('/').next()?;
    (!term.is_empty()).then_some(term)
}

/// `(rel, start, end)` rows of a small edge table with a header line (the committed sample of
/// real ConceptNet 5.7 edges, `data/conceptnet_edges.tsv`).
pub fn parse_edge_table(text: &str, file: &Path) -> Result<Vec<(String, String, String)>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 3 || !f[0].starts_with("/r/") {
            return Err(KgError::parse(file, i + 1, format!("expected `rel<TAB>start<TAB>end`, got '{line}'")));
        }
        out.push((f[0].to_string(), f[1].to_string(), f[2].to_string()));
    }
    Ok(out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::io::Write;

    /// Real line in the dump format (docs/reference-implementations.md §6.2).
    pub const REAL_LINE: &str = "/a/[/r/CapableOf/,/c/en/context/,/c/en/matter_lot/]\t/r/CapableOf\t/c/en/context\t/c/en/matter_lot\t{\"dataset\": \"/d/conceptnet/4/en\", \"license\": \"cc:by/4.0\", \"sources\": [{\"activity\": \"/s/activity/omcs/omcs1_possibly_free_text\", \"contributor\": \"/s/contributor/omcs/comdotatdotcom\"}], \"surfaceEnd\": \"matter a lot\", \"surfaceStart\": \"context\", \"surfaceText\": \"[[context]] can [[matter a lot]]\", \"weight\": 1.0}";

    pub fn gz(text: &str) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(text.as_bytes()).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn real_line_parses_and_dirty_lines_are_counted() {
        let related = "/a/[/r/RelatedTo/,/c/en/example/n/,/c/en/behaviour/]\t/r/RelatedTo\t/c/en/example/n\t/c/en/behaviour\t{\"weight\": 0.5}";
        let text = format!("{REAL_LINE}\nbroken line without tabs\n{related}\n/a/x\t/r/X\tonly four\n");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cn.csv.gz");
        std::fs::write(&p, gz(&text)).unwrap();
        let mut seen = Vec::new();
        let stats = for_each_assertion(&p, |a| {
            seen.push((a.rel.to_string(), english_term(a.start).unwrap().to_string(), a.weight()))
        })
        .unwrap();
        assert_eq!(stats.lines, 4);
        assert_eq!(stats.assertions, 2);
        assert_eq!(stats.dirty, 2);
        assert_eq!(stats.first_dirty[0].0, 2);
        assert_eq!(stats.first_dirty[1].0, 4);
        assert_eq!(seen[0], ("/r/CapableOf".into(), "context".into(), Some(1.0)));
        assert_eq!(seen[1], ("/r/RelatedTo".into(), "example".into(), Some(0.5)));
        // plain text works too
        let q = dir.path().join("cn.csv");
        std::fs::write(&q, &text).unwrap();
        assert_eq!(for_each_assertion(&q, |_| {}).unwrap().assertions, 2);
    }

    #[test]
    fn dump_without_any_assertion_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("dirty.csv");
        std::fs::write(&p, "a\tb\tc\nd\te\tf\n").unwrap();
        let err = for_each_assertion(&p, |_| {}).unwrap_err().to_string();
        assert!(err.contains("dirty.csv:1:") && err.contains("no usable assertion"), "{err}");
        std::fs::write(&p, "").unwrap();
        assert!(for_each_assertion(&p, |_| {}).unwrap_err().to_string().contains("dirty.csv"));
    }

    #[test]
    fn truncated_gzip_is_an_error_with_file_and_line() {
        let text = format!("{REAL_LINE}\n").repeat(2000);
        let bytes = gz(&text);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cut.csv.gz");
        std::fs::write(&p, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let err = for_each_assertion(&p, |_| {}).unwrap_err();
        assert!(matches!(err, KgError::Gzip { .. }), "{err}");
        assert!(err.to_string().contains("cut.csv.gz") && err.to_string().contains("truncated"), "{err}");
    }

    #[test]
    fn terms_of_uris() {
        assert_eq!(english_term("/c/en/chair/n"), Some("chair"));
        assert_eq!(english_term("/c/en/marie_curie/n/wn/person"), Some("marie_curie"));
        assert_eq!(english_term("/c/fr/chaise"), None);
        assert_eq!(english_term("http://dbpedia.org/x"), None);
    }
}
