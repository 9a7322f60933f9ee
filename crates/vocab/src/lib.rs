//! The scene-graph vocabulary shared by every ksgn crate.
//!
//! * [`classes160`]: the 160 3DSSG object classes. **Class index = line position** of
//!   `classes160.txt` (the file is sorted in Python byte order, as both reference branches sort).
//! * [`predicates`]: the 27 lines of 3DSSG `relationships.txt`. **Predicate id = line index**:
//!   `none` = 0, then `supported by` = 1 … `hanging in` = 26. These ids are the third field of every
//!   3DSSG relationship tuple and are used unchanged on disk and in the knowledge graph.
//! * [`mapping::MappingTable`]: the 528-row 3RScan label mapping (global id, label, NYU40, Eigen13,
//!   RIO27, RIO7, split counts), parsed as the reference does (`,` delimiter, rows whose first
//!   field is not numeric skipped, `-` = unmapped).
//! * [`LabelSet`]: the label sets of the paper's two settings and SGFN's ScanNet-20 set, with the
//!   mapping of a 3RScan label onto each (see [`Setting`] for every ordering choice).
//! * [`formats`]: serde records of the 3RScan / 3DSSG JSON files.
//! * [`sample::SceneSample`]: one preprocessed scan (or sub-graph) ready for the models.

pub mod formats;
pub mod label_set;
pub mod mapping;
pub mod sample;

pub use label_set::{LabelSet, Setting};
pub use mapping::{LabelRow, MappingTable};
pub use sample::SceneSample;

use std::sync::OnceLock;

/// `classes160.txt` as shipped (no trailing newline).
pub const CLASSES160_TXT: &str = include_str!("../data/classes160.txt");
/// `relationships.txt` of 3DSSG_subset: `none` and the 26 predicates.
pub const RELATIONSHIPS_TXT: &str = include_str!("../data/relationships.txt");
/// The 3RScan v2 semantic class mapping CSV.
pub const MAPPING_CSV: &str = include_str!("../data/3RScan.v2_Semantic_Classes_Mapping.csv");

/// Predicate id of `none` (no relationship).
pub const NONE_PREDICATE: u8 = 0;
/// Number of 3DSSG predicate ids including `none`.
pub const N_PREDICATE_IDS: usize = 27;
/// Length of the per-object and per-edge geometric context vectors
/// (docs/reference-implementations.md §2.5 / §2.6).
pub const CONTEXT_DIM: usize = 11;

/// The 7 support predicates of the O27R7 / l20 setting, as 3DSSG predicate ids, in id order:
/// supported by, attached to, standing on, hanging on, connected to, part of, build in.
pub const SUPPORT_PREDICATE_IDS: [u8; 7] = [1, 14, 15, 17, 18, 20, 22];

/// Errors of the vocabulary tables (only reachable when parsing a user-supplied table).
#[derive(Debug, thiserror::Error)]
pub enum VocabError {
    #[error("{file}:{line}: {msg}")]
    Parse { file: String, line: usize, msg: String },
    #[error("unknown setting '{0}' (expected o160r26, o27r7 or scannet20)")]
    UnknownSetting(String),
}

fn lines(text: &str) -> Vec<String> {
    text.lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect()
}

/// The 160 3DSSG classes; index = position.
pub fn classes160() -> &'static [String] {
    static C: OnceLock<Vec<String>> = OnceLock::new();
    C.get_or_init(|| lines(CLASSES160_TXT))
}

/// The 27 predicate names; index = 3DSSG predicate id (`none` = 0).
pub fn predicates() -> &'static [String] {
    static P: OnceLock<Vec<String>> = OnceLock::new();
    P.get_or_init(|| lines(RELATIONSHIPS_TXT))
}

/// 3DSSG predicate id of a predicate name (exact match, as in `relationships.txt`).
pub fn predicate_id(name: &str) -> Option<u8> {
    predicates().iter().position(|p| p == name).map(|i| i as u8)
}

/// Name of a 3DSSG predicate id.
pub fn predicate_name(id: u8) -> Option<&'static str> {
    predicates().get(id as usize).map(|s| s.as_str())
}

/// Index of a class name in the 160-class list.
pub fn class160_index(name: &str) -> Option<usize> {
    classes160().binary_search_by(|c| c.as_str().cmp(name)).ok()
}

/// The embedded 3RScan mapping table.
pub fn mapping_table() -> &'static MappingTable {
    static M: OnceLock<MappingTable> = OnceLock::new();
    M.get_or_init(|| {
        MappingTable::parse(MAPPING_CSV, "3RScan.v2_Semantic_Classes_Mapping.csv")
            .expect("embedded mapping table parses (checked by tests)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vocab_sizes_and_ids() {
        assert_eq!(classes160().len(), 160);
        assert_eq!(predicates().len(), N_PREDICATE_IDS);
        assert_eq!(predicates()[0], "none");
        assert_eq!(predicate_id("standing on"), Some(15));
        assert_eq!(predicate_id("attached to"), Some(14));
        assert_eq!(predicate_name(26), Some("hanging in"));
        let names: Vec<&str> = SUPPORT_PREDICATE_IDS.iter().map(|&i| predicate_name(i).unwrap()).collect();
        assert_eq!(
            names,
            ["supported by", "attached to", "standing on", "hanging on", "connected to", "part of", "build in"]
        );
        // sorted, so binary search is valid
        let mut sorted = classes160().to_vec();
        sorted.sort();
        assert_eq!(sorted, classes160());
        assert_eq!(class160_index("armchair"), Some(0));
        assert_eq!(class160_index("windowsill"), Some(159));
        assert_eq!(class160_index("not a class"), None);
    }

    /// Reads the originals in `../shared/data` (present for developers and CI, not for users;
    /// `scripts/test.sh` runs it when the folder is there).
    #[test]
    #[ignore = "needs ../shared/data (3DSSG and 3RScan label files)"]
    fn shared_data_embedded_tables_equal_the_sources() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
        let read = |p: &str| std::fs::read_to_string(root.join(p)).unwrap();
        assert_eq!(lines(&read("3dssg/classes160.txt")), classes160());
        assert_eq!(lines(&read("3dssg/relationships27.txt")), predicates());
        assert_eq!(read("3rscan/3RScan.v2_Semantic_Classes_Mapping.csv"), MAPPING_CSV);
    }
}
