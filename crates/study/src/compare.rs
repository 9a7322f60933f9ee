//! Comparing a freshly reproduced Table II with the committed record, cell by cell.

use std::collections::BTreeMap;

/// One cell (or whole row) that differs between two Table II CSVs.
#[derive(Debug, Clone, PartialEq)]
pub struct CellDiff {
    /// `model / source / setting`.
    pub row: String,
    /// The column, or `(row)` when the row exists on one side only.
    pub column: String,
    pub committed: String,
    pub fresh: String,
}

impl CellDiff {
    /// `fresh − committed` when both cells are numbers.
    pub fn delta(&self) -> Option<f64> {
        Some(self.fresh.parse::<f64>().ok()? - self.committed.parse::<f64>().ok()?)
    }
}

type Rows = BTreeMap<String, BTreeMap<String, String>>;

/// Rows keyed by their first three columns (model, source, setting), the other cells by header.
fn rows(text: &str, which: &str) -> Result<Rows, String> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().map_err(|e| format!("{which}: {e}"))?.clone();
    if header.len() < 3 {
        return Err(format!("{which}: header has {} columns, expected model, source, setting, …", header.len()));
    }
    let mut out = Rows::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| format!("{which}: record {}: {e}", i + 1))?;
        let key = format!("{} / {} / {}", &rec[0], &rec[1], &rec[2]);
        let cells = header.iter().zip(rec.iter()).skip(3).map(|(h, v)| (h.to_string(), v.to_string())).collect();
        out.insert(key, cells);
    }
    Ok(out)
}

/// The cells of `fresh` that differ from `committed` (Table II CSVs as `ksgn_eval::table2_csv`
/// writes them). Empty when the tables are identical.
pub fn compare_tables(committed: &str, fresh: &str) -> Result<Vec<CellDiff>, String> {
    let (a, b) = (rows(committed, "committed table")?, rows(fresh, "fresh table")?);
    let mut diffs = Vec::new();
    let missing = |row: &str, committed: &str, fresh: &str| CellDiff {
        row: row.to_string(),
        column: "(row)".into(),
        committed: committed.into(),
        fresh: fresh.into(),
    };
    for (key, cells) in &a {
        let Some(other) = b.get(key) else {
            diffs.push(missing(key, "present", "absent"));
            continue;
        };
        for (column, value) in cells {
            let new = other.get(column).cloned().unwrap_or_default();
            if &new != value {
                diffs.push(CellDiff { row: key.clone(), column: column.clone(), committed: value.clone(), fresh: new });
            }
        }
    }
    diffs.extend(b.keys().filter(|k| !a.contains_key(*k)).map(|k| missing(k, "absent", "present")));
    Ok(diffs)
}

/// `identical`, or one line per differing cell with the change.
pub fn describe(diffs: &[CellDiff]) -> String {
    if diffs.is_empty() {
        return "identical".into();
    }
    let mut s = format!("{} cells differ:\n", diffs.len());
    for d in diffs {
        let delta = d.delta().map(|x| format!(" ({x:+.6})")).unwrap_or_default();
        s.push_str(&format!("  {} [{}]: {} -> {}{delta}\n", d.row, d.column, d.committed, d.fresh));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: &str = "model,source,setting,n_seeds,re_mean,re_std\n\
                         SGPN,ours,o160r26,1,17.019027,\n\
                         SGFN,ours,o160r26,1,22.621564,\n";

    #[test]
    fn identical_tables_have_no_differences() {
        let diffs = compare_tables(TABLE, TABLE).unwrap();
        assert!(diffs.is_empty());
        assert_eq!(describe(&diffs), "identical");
    }

    #[test]
    fn changed_cells_and_rows_are_listed_with_their_change() {
        let fresh = TABLE.replace("22.621564", "23.121564") + "KSGN (external KG),ours,o160r26,1,30.000000,\n";
        let diffs = compare_tables(TABLE, &fresh).unwrap();
        assert_eq!(diffs.len(), 2, "{diffs:?}");
        assert_eq!((diffs[0].row.as_str(), diffs[0].column.as_str()), ("SGFN / ours / o160r26", "re_mean"));
        assert!((diffs[0].delta().unwrap() - 0.5).abs() < 1e-9);
        assert_eq!((diffs[1].column.as_str(), diffs[1].fresh.as_str()), ("(row)", "present"));
        let text = describe(&diffs);
        assert!(text.starts_with("2 cells differ") && text.contains("22.621564 -> 23.121564 (+0.500000)"), "{text}");
        let dropped = compare_tables(TABLE, "model,source,setting,n_seeds,re_mean,re_std\n").unwrap();
        assert_eq!(dropped.len(), 2);
        assert!(dropped.iter().all(|d| d.committed == "present" && d.fresh == "absent"));
    }
}
