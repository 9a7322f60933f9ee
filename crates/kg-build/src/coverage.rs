//! What each source covers and misses, per class and predicate ([`CoverageReport`]). The
//! per-name part comes from the mapping table, the VG150 counts and GloVe; the blocks add their
//! counts while they are built. `report` renders it.

use crate::conceptnet;
use crate::mapping::{self, ClassMapping, VgMatch};
use serde::Serialize;
use std::collections::HashMap;

/// VG150 object and predicate counts of the VG-SGG dicts (`kind<TAB>name<TAB>count`).
pub const VG150_COUNTS_TSV: &str = include_str!("../data/vg150_counts.tsv");

/// Per-class coverage of the sources.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassCoverage {
    pub name: String,
    pub wordnet: String,
    pub vg150: Option<String>,
    pub vg_match: VgMatch,
    /// VG150 object count of the mapped label (VG-SGG dicts), if any.
    pub vg_object_count: Option<u64>,
    pub conceptnet_edges: usize,
    pub wordnet_fallback_edges: usize,
    pub glove_missing_tokens: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredicateCoverage {
    pub name: String,
    pub wordnet: String,
    pub vg50: Vec<String>,
    pub glove_missing_tokens: Vec<String>,
}

/// What each source covers and misses.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct CoverageReport {
    pub classes: Vec<ClassCoverage>,
    pub predicates: Vec<PredicateCoverage>,
    /// Most frequent raw VG object names that map to no class (raw dumps only).
    pub unmapped_vg_names: Vec<(String, u64)>,
    pub unmapped_vg_predicates: Vec<(String, u64)>,
    pub vg_images: usize,
    pub vg_relationships: u64,
    pub vg_relationships_mapped: u64,
    pub conceptnet: Option<conceptnet::ParseStats>,
    pub conceptnet_related_to_edges: usize,
    pub wordnet_fallback_edges: usize,
}

impl CoverageReport {
    /// The per-name part: mapping table, VG150 object counts and the tokens GloVe lacks
    /// (`preds[0]` = `none` is left out); the source counts start at zero.
    pub(crate) fn of_names(
        classes: &[&ClassMapping],
        preds: &[&str],
        missing_class_tokens: &[Vec<String>],
        missing_pred_tokens: &[Vec<String>],
    ) -> CoverageReport {
        let counts = vg_object_counts();
        CoverageReport {
            classes: classes
                .iter()
                .zip(missing_class_tokens)
                .map(|(m, miss)| ClassCoverage {
                    name: m.name.clone(),
                    wordnet: m.wordnet.clone(),
                    vg150: m.vg150.clone(),
                    vg_match: m.vg_match,
                    vg_object_count: m.vg150.as_ref().and_then(|l| counts.get(l).copied()),
                    conceptnet_edges: 0,
                    wordnet_fallback_edges: 0,
                    glove_missing_tokens: miss.clone(),
                })
                .collect(),
            predicates: preds
                .iter()
                .zip(missing_pred_tokens)
                .skip(1)
                .map(|(n, miss)| {
                    let m = mapping::predicate_mapping(n);
                    PredicateCoverage {
                        name: n.to_string(),
                        wordnet: m.map(|m| m.wordnet.clone()).unwrap_or_default(),
                        vg50: m.map(|m| m.vg50.clone()).unwrap_or_default(),
                        glove_missing_tokens: miss.clone(),
                    }
                })
                .collect(),
            ..Default::default()
        }
    }

    pub fn classes_without_vg(&self) -> Vec<&str> {
        self.classes.iter().filter(|c| c.vg150.is_none()).map(|c| c.name.as_str()).collect()
    }
    pub fn classes_without_conceptnet(&self) -> Vec<&str> {
        self.classes.iter().filter(|c| c.conceptnet_edges == 0).map(|c| c.name.as_str()).collect()
    }
}

fn vg_object_counts() -> HashMap<String, u64> {
    VG150_COUNTS_TSV
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f.len() == 3 && f[0] == "object").then(|| (f[1].to_string(), f[2].parse().unwrap_or(0)))
        })
        .collect()
}
