//! Predicate groups of the 3DSSG vocabulary, for RE per group ([`crate::Metrics::per_group`]).
//!
//! The 26 predicates fall into four groups, matched by name against
//! `crates/vocab/data/relationships.txt`. Every predicate is in exactly one group. A setting
//! reports only the groups it has predicates of: O160R26 all four; O27R7 (the 7 "support"
//! predicates of 3DSSG) support (supported by, attached to, standing on, hanging on) and semantic
//! (connected to, part of, build in).
//!
//! [`GROUP_RE_DEFINITION`] states how RE is computed for a group; [`PredicateGroup::footnote`]
//! lists a group's members, both meant for table footnotes.

use ksgn_vocab::LabelSet;
use serde::{Deserialize, Serialize};

/// A group of predicates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PredicateGroup {
    /// Support: one object carries, holds or contains the other (every "on" and "in"
    /// predicate): supported by, attached to, standing on, lying on, hanging on, standing in,
    /// lying in, hanging in, inside.
    Support,
    /// Viewpoint-dependent spatial relations: left, right, front, behind, close by.
    Viewpoint,
    /// Comparisons of size, height or shape: bigger than, smaller than, higher than, lower than,
    /// same symmetry as.
    Comparative,
    /// Semantic relations (identity, parts, ownership, contact): same as, part of, belonging
    /// to, build in, connected to, cover, leaning against.
    Semantic,
}

impl PredicateGroup {
    /// Every group, in reporting order.
    pub const ALL: [PredicateGroup; 4] =
        [PredicateGroup::Support, PredicateGroup::Viewpoint, PredicateGroup::Comparative, PredicateGroup::Semantic];

    /// Lower-case name (as serialised): `support`, `viewpoint`, `comparative`, `semantic`.
    pub fn name(self) -> &'static str {
        match self {
            PredicateGroup::Support => "support",
            PredicateGroup::Viewpoint => "viewpoint",
            PredicateGroup::Comparative => "comparative",
            PredicateGroup::Semantic => "semantic",
        }
    }

    /// The 3DSSG names of the group's predicates (all 26 predicates between the four groups).
    ///
    /// `inside` is not named in the study's grouping; it is a containment relation like "lying
    /// in", so it counts as support.
    pub fn predicates(self) -> &'static [&'static str] {
        match self {
            PredicateGroup::Support => &[
                "supported by",
                "attached to",
                "standing on",
                "lying on",
                "hanging on",
                "standing in",
                "lying in",
                "hanging in",
                "inside",
            ],
            PredicateGroup::Viewpoint => &["left", "right", "front", "behind", "close by"],
            PredicateGroup::Comparative => {
                &["bigger than", "smaller than", "higher than", "lower than", "same symmetry as"]
            }
            PredicateGroup::Semantic => {
                &["same as", "part of", "belonging to", "build in", "connected to", "cover", "leaning against"]
            }
        }
    }

    /// The group of a 3DSSG predicate name; `None` for a name outside the vocabulary (`none`).
    pub fn of(predicate: &str) -> Option<PredicateGroup> {
        PredicateGroup::ALL.into_iter().find(|g| g.predicates().contains(&predicate))
    }

    /// Output indices of `labels` that belong to the group, ascending (empty when the setting
    /// has none of its predicates).
    pub fn outputs(self, labels: &LabelSet) -> Vec<u32> {
        (0..labels.n_predicates())
            .filter(|&k| PredicateGroup::of(labels.predicate_name(k)) == Some(self))
            .map(|k| k as u32)
            .collect()
    }

    /// The groups `labels` has predicates of, each with its output indices.
    pub fn present(labels: &LabelSet) -> Vec<(PredicateGroup, Vec<u32>)> {
        PredicateGroup::ALL.into_iter().map(|g| (g, g.outputs(labels))).filter(|(_, o)| !o.is_empty()).collect()
    }

    /// A table footnote listing the group's predicates in `labels`, e.g.
    /// `viewpoint = left, right, front, behind, close by`.
    pub fn footnote(self, labels: &LabelSet) -> String {
        let names: Vec<&str> = self.outputs(labels).into_iter().map(|k| labels.predicate_name(k as usize)).collect();
        format!("{} = {}", self.name(), names.join(", "))
    }
}

/// How RE of a predicate group is computed, for a table footnote.
pub const GROUP_RE_DEFINITION: &str = "RE of a predicate group: RE restricted to the group's \
predicates. Over every ground-truth object pair with at least one predicate of the group, a hit \
when both objects' top-1 classes are right and the predicted predicates of the group \
(sigmoid ≥ the threshold, 0.5) are exactly the pair's ground-truth predicates of the group; a pair that is not \
a candidate edge is a miss. With every predicate in one group this is RE.";
