//! Label sets of the paper's settings and the mapping of a 3RScan label onto each.
//!
//! Choices (all fixed here, used by every crate):
//! * **Object classes.** `O160R26`: the 160 classes of `classes160.txt` in file order (sorted); a
//!   3RScan label is kept iff it is literally in the list (docs/reference-implementations.md §1.3,
//!   the 3DSSG code's "3RScan160"; no synonyms). `O27R7`: the RIO27 classes 1..=27 in **RIO27 id
//!   order** (class index = RIO27 id − 1: wall 0, floor 1, … blanket 26); a label is kept iff its RIO27 id
//!   in the mapping table is not 0. `ScanNet20`: the 20 NYU40 names of SGFN's l20 set, **sorted**
//!   (bathtub 0 … window 19, as the reference), a label is kept iff its NYU40 name (mapping
//!   column 4) is one of them.
//! * **Predicates.** The models are multi-label (one sigmoid per predicate), so `none` is **not** an
//!   output: an edge with no predicate has an all-zero target. Output predicate `k` of a setting is
//!   the `k`-th entry of [`LabelSet::predicate_ids`], kept in **3DSSG id order**: `O160R26` → ids
//!   1..=26 (output = id − 1); `O27R7` and `ScanNet20` → the 7 support predicates
//!   [`crate::SUPPORT_PREDICATE_IDS`]. Tuples with other ids are dropped for that setting.
//! * **Knowledge-graph predicate nodes** are `none` at node 0 followed by the outputs, so a KG over a
//!   setting has `n_predicates + 1` predicate nodes (27 for O160R26, where node = 3DSSG id; 8 for O27R7).

use crate::{classes160, mapping_table, predicate_name, VocabError, SUPPORT_PREDICATE_IDS};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::OnceLock;

/// A label setting: which objects and predicates are predicted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Setting {
    /// 160 objects, 26 predicates (Wald et al. 2020; the paper's first setting).
    O160R26,
    /// RIO27 objects, 7 support predicates (the paper's second setting).
    O27R7,
    /// SGFN's ScanNet-20 objects ("l20"), 7 support predicates.
    ScanNet20,
}

impl Setting {
    pub const ALL: [Setting; 3] = [Setting::O160R26, Setting::O27R7, Setting::ScanNet20];

    /// Lower-case name used on the command line and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Setting::O160R26 => "o160r26",
            Setting::O27R7 => "o27r7",
            Setting::ScanNet20 => "scannet20",
        }
    }

    /// The label set of this setting.
    pub fn labels(self) -> &'static LabelSet {
        static SETS: OnceLock<[LabelSet; 3]> = OnceLock::new();
        let sets = SETS.get_or_init(|| Setting::ALL.map(LabelSet::build));
        &sets[self as usize]
    }
}

impl std::fmt::Display for Setting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Setting {
    type Err = VocabError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "o160r26" | "l160" => Ok(Setting::O160R26),
            "o27r7" => Ok(Setting::O27R7),
            "scannet20" | "l20" => Ok(Setting::ScanNet20),
            _ => Err(VocabError::UnknownSetting(s.to_string())),
        }
    }
}

/// RIO27 class names, index = RIO27 id − 1.
pub const RIO27_CLASSES: [&str; 27] = [
    "wall",
    "floor",
    "cabinet",
    "bed",
    "chair",
    "sofa",
    "table",
    "door",
    "window",
    "counter",
    "shelf",
    "curtain",
    "pillow",
    "clothes",
    "ceiling",
    "fridge",
    "tv",
    "towel",
    "plant",
    "box",
    "nightstand",
    "toilet",
    "sink",
    "lamp",
    "bathtub",
    "object",
    "blanket",
];

/// ScanNet-20 class names (NYU40 spellings, sorted).
pub const SCANNET20_CLASSES: [&str; 20] = [
    "bathtub",
    "bed",
    "bookshelf",
    "cabinet",
    "chair",
    "counter",
    "curtain",
    "desk",
    "door",
    "floor",
    "otherfurniture",
    "picture",
    "refridgerator",
    "shower curtain",
    "sink",
    "sofa",
    "table",
    "toilet",
    "wall",
    "window",
];

/// Object classes and predicates of one setting, with the 3RScan-label mapping.
#[derive(Debug, Clone)]
pub struct LabelSet {
    pub setting: Setting,
    /// Class names; index = class index of the setting.
    pub classes: Vec<String>,
    /// 3DSSG predicate ids of the outputs, in output order.
    pub predicate_ids: Vec<u8>,
    /// 3RScan label → class index.
    label_to_class: HashMap<String, usize>,
}

impl LabelSet {
    fn build(setting: Setting) -> LabelSet {
        let table = mapping_table();
        let (classes, predicate_ids): (Vec<String>, Vec<u8>) = match setting {
            Setting::O160R26 => (classes160().to_vec(), (1..=26).collect()),
            Setting::O27R7 => (RIO27_CLASSES.iter().map(|s| s.to_string()).collect(), SUPPORT_PREDICATE_IDS.to_vec()),
            Setting::ScanNet20 => {
                (SCANNET20_CLASSES.iter().map(|s| s.to_string()).collect(), SUPPORT_PREDICATE_IDS.to_vec())
            }
        };
        let mut label_to_class = HashMap::new();
        for row in table.rows() {
            let class = match setting {
                Setting::O160R26 => classes.iter().position(|c| *c == row.label),
                Setting::O27R7 => (row.rio27_id > 0).then(|| row.rio27_id as usize - 1),
                Setting::ScanNet20 => classes.iter().position(|c| *c == row.nyu40),
            };
            if let Some(c) = class {
                label_to_class.insert(row.label.clone(), c);
            }
        }
        LabelSet { setting, classes, predicate_ids, label_to_class }
    }

    pub fn n_classes(&self) -> usize {
        self.classes.len()
    }

    /// Number of predicate outputs (without `none`).
    pub fn n_predicates(&self) -> usize {
        self.predicate_ids.len()
    }

    /// Class index of a 3RScan label, `None` if the label is not part of this setting.
    pub fn class_of_label(&self, label: &str) -> Option<usize> {
        self.label_to_class.get(label).copied()
    }

    /// Output index of a 3DSSG predicate id, `None` if the predicate is not predicted here.
    pub fn predicate_index(&self, predicate_id: u8) -> Option<usize> {
        self.predicate_ids.iter().position(|&p| p == predicate_id)
    }

    /// Name of output predicate `k`.
    pub fn predicate_name(&self, k: usize) -> &'static str {
        predicate_name(self.predicate_ids[k]).expect("label-set predicate ids are valid")
    }

    /// Predicate names of the knowledge-graph predicate nodes: `none`, then the outputs.
    pub fn kg_predicate_names(&self) -> Vec<&'static str> {
        std::iter::once("none").chain((0..self.n_predicates()).map(|k| self.predicate_name(k))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_of_settings() {
        assert_eq!(Setting::O160R26.labels().n_classes(), 160);
        assert_eq!(Setting::O160R26.labels().n_predicates(), 26);
        assert_eq!(Setting::O27R7.labels().n_classes(), 27);
        assert_eq!(Setting::O27R7.labels().n_predicates(), 7);
        assert_eq!(Setting::ScanNet20.labels().n_classes(), 20);
        assert_eq!(Setting::O27R7.labels().kg_predicate_names().len(), 8);
    }

    #[test]
    fn rio27_names_match_mapping_table() {
        for row in mapping_table().rows() {
            if row.rio27_id > 0 {
                assert_eq!(RIO27_CLASSES[row.rio27_id as usize - 1], row.rio27, "{}", row.label);
            }
        }
    }

    #[test]
    fn known_label_mappings() {
        let o160 = Setting::O160R26.labels();
        assert_eq!(o160.class_of_label("armchair"), Some(0));
        assert_eq!(o160.class_of_label("armoire"), None); // not literally in the 160
        let o27 = Setting::O27R7.labels();
        assert_eq!(o27.class_of_label("armchair"), Some(4)); // RIO27 5 = chair
        assert_eq!(o27.class_of_label("wood box"), Some(19)); // RIO27 20 = box
        assert_eq!(o27.class_of_label("xbox"), None); // RIO27 0
        let l20 = Setting::ScanNet20.labels();
        assert_eq!(l20.class_of_label("armchair"), Some(4)); // NYU40 chair
        assert_eq!(l20.class_of_label("air conditioner"), None); // otherprop
        assert_eq!(l20.class_of_label("armoire"), Some(3)); // NYU40 cabinet
                                                            // predicate outputs
        assert_eq!(o160.predicate_index(15), Some(14));
        assert_eq!(o27.predicate_index(15), Some(2));
        assert_eq!(o27.predicate_index(2), None);
        assert_eq!(o27.predicate_name(6), "build in");
        assert_eq!("O27R7".parse::<Setting>().unwrap(), Setting::O27R7);
        assert!("o99".parse::<Setting>().is_err());
    }

    #[test]
    fn every_160_class_is_in_mapping_table() {
        for c in classes160() {
            assert!(mapping_table().by_label(c).is_some(), "{c}");
        }
    }
}
