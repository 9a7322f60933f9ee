//! The 3RScan v2 semantic class mapping (`3RScan.v2_Semantic_Classes_Mapping.csv`).
//!
//! Layout: free-text header lines, a column header, then 528 rows
//! `GlobalID, Label, NYU40 id, NYU40 name, Eigen id, Eigen name, RIO27 id, RIO27 name,
//! RIO7 id, RIO7 name, #sum, #train, #test, #val`. As in the reference parser, rows whose first
//! field is not a number are skipped, and `-` (with id 0) means "not mapped".

use crate::VocabError;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// One 3RScan label and its mappings. Ids of 0 mean "unmapped" (`-` in the file).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelRow {
    pub global_id: u16,
    pub label: String,
    pub nyu40_id: u8,
    pub nyu40: String,
    pub eigen13_id: u8,
    pub eigen13: String,
    pub rio27_id: u8,
    pub rio27: String,
    pub rio7_id: u8,
    pub rio7: String,
    pub n_sum: u32,
    pub n_train: u32,
    pub n_test: u32,
    pub n_val: u32,
}

/// The whole mapping table, indexed by label and by global id.
#[derive(Debug, Clone)]
pub struct MappingTable {
    rows: Vec<LabelRow>,
    by_label: HashMap<String, usize>,
    by_global_id: HashMap<u16, usize>,
}

impl MappingTable {
    /// Parses the CSV text; `file` names the source in error messages.
    pub fn parse(text: &str, file: &str) -> Result<Self, VocabError> {
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let f: Vec<&str> = line.split(',').map(|s| s.trim()).collect();
            if f.first().is_none_or(|s| s.parse::<u32>().is_err()) {
                continue;
            }
            let err = |msg: String| VocabError::Parse { file: file.to_string(), line: i + 1, msg };
            if f.len() != 14 {
                return Err(err(format!("expected 14 comma-separated fields, found {}", f.len())));
            }
            let num = |k: usize| -> Result<u32, VocabError> {
                f[k].parse::<u32>().map_err(|_| err(format!("field {} ('{}') is not a number", k + 1, f[k])))
            };
            let small = |k: usize| -> Result<u8, VocabError> {
                let v = num(k)?;
                u8::try_from(v).map_err(|_| err(format!("field {} ({v}) out of range", k + 1)))
            };
            rows.push(LabelRow {
                global_id: u16::try_from(num(0)?).map_err(|_| err("global id out of range".into()))?,
                label: f[1].to_string(),
                nyu40_id: small(2)?,
                nyu40: f[3].to_string(),
                eigen13_id: small(4)?,
                eigen13: f[5].to_string(),
                rio27_id: small(6)?,
                rio27: f[7].to_string(),
                rio7_id: small(8)?,
                rio7: f[9].to_string(),
                n_sum: num(10)?,
                n_train: num(11)?,
                n_test: num(12)?,
                n_val: num(13)?,
            });
        }
        let by_label = rows.iter().enumerate().map(|(i, r)| (r.label.clone(), i)).collect();
        let by_global_id = rows.iter().enumerate().map(|(i, r)| (r.global_id, i)).collect();
        Ok(Self { rows, by_label, by_global_id })
    }

    pub fn rows(&self) -> &[LabelRow] {
        &self.rows
    }

    /// The row of a 3RScan label (exact string, as in semseg.v2.json).
    pub fn by_label(&self, label: &str) -> Option<&LabelRow> {
        self.by_label.get(label).map(|&i| &self.rows[i])
    }

    /// The row of a 3RScan global class id (the PLY `globalId`).
    pub fn by_global_id(&self, id: u16) -> Option<&LabelRow> {
        self.by_global_id.get(&id).map(|&i| &self.rows[i])
    }
}

#[cfg(test)]
mod tests {
    use crate::mapping_table;

    #[test]
    fn table_rows_and_known_examples() {
        let t = mapping_table();
        assert_eq!(t.rows().len(), 528);
        let a = t.by_label("armchair").unwrap();
        assert_eq!((a.global_id, a.nyu40_id, a.nyu40.as_str()), (4, 5, "chair"));
        assert_eq!((a.eigen13_id, a.rio27_id, a.rio27.as_str(), a.rio7_id), (4, 5, "chair", 1));
        assert_eq!((a.n_sum, a.n_train, a.n_test, a.n_val), (375, 332, 38, 43));
        let x = t.by_global_id(528).unwrap();
        assert_eq!((x.label.as_str(), x.rio27_id, x.rio27.as_str()), ("xbox", 0, "-"));
        assert_eq!(t.by_label("wood box").unwrap().rio27, "box");
    }

    #[test]
    fn bad_row_names_line() {
        let text = "Global ID,Label\n1,chair,5,chair,4,Chair,5,chair,1,seating,1,1,0,0\n2,bad,x,chair,4,Chair,5,chair,1,seating,1,1,0,0\n";
        let e = super::MappingTable::parse(text, "m.csv").unwrap_err().to_string();
        assert!(e.starts_with("m.csv:3:"), "{e}");
    }
}
