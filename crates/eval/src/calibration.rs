//! How a model's predicate scores depend on the pair: per predicate, over the candidate edges,
//! the mean sigmoid on the edges that carry the predicate (positives) and on those that do not
//! (negatives), the recall at the threshold, and the ROC AUC of the scores (the probability that
//! a random positive edge scores above a random negative one, ties counting half). A head that
//! outputs the predicate's prior whatever the pair has an AUC near 0.5 and, for a predicate on
//! fewer than half the edges, a recall of 0 at 0.5; a low recall with a high AUC is a threshold
//! (calibration) problem, not a missing signal. Most negatives are pairs with nothing in common
//! with the predicate, so the AUC mostly says "this pair is of the kind that carries it"; the
//! **group AUC** takes as negatives only the edges that carry another predicate of the same
//! group ([`crate::PredicateGroup`]) and not this one (for `left`: the pairs that are right,
//! front, behind or close by only), so it says whether the score tells the predicate from its
//! siblings, e.g. `left` from `right`. Written by `ksgn eval` as `predicate_scores.csv`.

use crate::metrics::ScenePrediction;
use crate::PredicateGroup;
use crate::Result;
use ksgn_plumbing::write_atomic;
use ksgn_vocab::LabelSet;
use std::fmt::Write as _;
use std::path::Path;

/// The scores of one predicate output over the candidate edges.
#[derive(Debug, Clone, PartialEq)]
pub struct PredicateScores {
    pub name: String,
    pub positives: usize,
    pub negatives: usize,
    /// Mean sigmoid on the positive / negative edges (NaN without any).
    pub mean_positive: f64,
    pub mean_negative: f64,
    /// Share of the positive edges scored at or above the threshold.
    pub recall: f64,
    /// ROC AUC of the scores (NaN without positives or negatives).
    pub auc: f64,
    /// ROC AUC against the negatives that carry another predicate of the same group (NaN
    /// without such negatives, or for a predicate in no group).
    pub group_auc: f64,
}

/// ROC AUC of `positive` against `negative` scores by ranks (Mann–Whitney U over both sorted
/// lists, ties half); NaN when either is empty.
pub fn roc_auc(positive: &[f32], negative: &[f32]) -> f64 {
    if positive.is_empty() || negative.is_empty() {
        return f64::NAN;
    }
    let mut pos = positive.to_vec();
    let mut neg = negative.to_vec();
    pos.sort_by(f32::total_cmp);
    neg.sort_by(f32::total_cmp);
    // For each positive: negatives strictly below it, and negatives equal to it (half).
    let (mut below, mut equal_end, mut u) = (0usize, 0usize, 0f64);
    for &p in &pos {
        while below < neg.len() && neg[below] < p {
            below += 1;
        }
        equal_end = equal_end.max(below);
        while equal_end < neg.len() && neg[equal_end] <= p {
            equal_end += 1;
        }
        u += below as f64 + 0.5 * (equal_end - below) as f64;
    }
    u / (pos.len() as f64 * neg.len() as f64)
}

/// [`PredicateScores`] of every predicate output over the candidate edges of `scenes`.
pub fn predicate_scores(scenes: &[ScenePrediction], labels: &LabelSet, threshold: f32) -> Vec<PredicateScores> {
    let r = labels.n_predicates();
    // The group of each output, and for each edge whether it carries a predicate of each group.
    let group: Vec<Option<PredicateGroup>> = (0..r).map(|j| PredicateGroup::of(labels.predicate_name(j))).collect();
    let mut pos: Vec<Vec<f32>> = vec![Vec::new(); r];
    let mut neg: Vec<Vec<f32>> = vec![Vec::new(); r];
    let mut sibling_neg: Vec<Vec<f32>> = vec![Vec::new(); r];
    for s in scenes {
        let n = r.min(s.n_predicates);
        for (k, q) in s.predicate_probs.chunks_exact(s.n_predicates).enumerate().take(s.edges.len()) {
            let t = &s.predicate_targets[k * s.n_predicates..(k + 1) * s.n_predicates];
            for j in 0..n {
                if t[j] >= 0.5 {
                    pos[j].push(q[j]);
                    continue;
                }
                neg[j].push(q[j]);
                if group[j].is_some() && (0..n).any(|i| t[i] >= 0.5 && group[i] == group[j]) {
                    sibling_neg[j].push(q[j]);
                }
            }
        }
    }
    let mean =
        |v: &[f32]| if v.is_empty() { f64::NAN } else { v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64 };
    (0..r)
        .map(|j| PredicateScores {
            name: labels.predicate_name(j).to_string(),
            positives: pos[j].len(),
            negatives: neg[j].len(),
            mean_positive: mean(&pos[j]),
            mean_negative: mean(&neg[j]),
            recall: if pos[j].is_empty() {
                f64::NAN
            } else {
                pos[j].iter().filter(|&&x| x >= threshold).count() as f64 / pos[j].len() as f64
            },
            auc: roc_auc(&pos[j], &neg[j]),
            group_auc: roc_auc(&pos[j], &sibling_neg[j]),
        })
        .collect()
}

/// The table as CSV (`predicate,positives,negatives,mean_positive,mean_negative,recall,auc,
/// group_auc`; an undefined value is empty).
pub fn predicate_scores_csv(rows: &[PredicateScores]) -> String {
    let f = |v: f64| if v.is_finite() { format!("{v:.6}") } else { String::new() };
    let mut s = String::from("predicate,positives,negatives,mean_positive,mean_negative,recall,auc,group_auc\n");
    for p in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            p.name,
            p.positives,
            p.negatives,
            f(p.mean_positive),
            f(p.mean_negative),
            f(p.recall),
            f(p.auc),
            f(p.group_auc)
        );
    }
    s
}

/// Writes [`predicate_scores_csv`] of `scenes` to `path` (atomically).
pub fn write_predicate_scores(
    scenes: &[ScenePrediction],
    labels: &LabelSet,
    threshold: f32,
    path: &Path,
) -> Result<()> {
    write_atomic(path, predicate_scores_csv(&predicate_scores(scenes, labels, threshold)).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the definition, counted pair by pair.
    fn brute_auc(p: &[f32], n: &[f32]) -> f64 {
        let mut u = 0.0;
        for &a in p {
            for &b in n {
                u += if a > b {
                    1.0
                } else if a == b {
                    0.5
                } else {
                    0.0
                };
            }
        }
        u / (p.len() * n.len()) as f64
    }

    #[test]
    fn auc_counts_pairs_and_ties() {
        assert_eq!(roc_auc(&[0.9, 0.8], &[0.1, 0.2]), 1.0);
        assert_eq!(roc_auc(&[0.1], &[0.9]), 0.0);
        // A constant score (a prior) whatever the pair: every pair ties.
        assert_eq!(roc_auc(&[0.3; 4], &[0.3; 7]), 0.5);
        let (p, n) = ([0.5, 0.2, 0.7, 0.2, 0.9], [0.2, 0.6, 0.1, 0.7, 0.2, 0.5]);
        assert_eq!(roc_auc(&p, &n), brute_auc(&p, &n));
        assert!(roc_auc(&[], &n).is_nan() && roc_auc(&p, &[]).is_nan());
    }

    #[test]
    fn scores_per_predicate_over_candidate_edges() {
        let labels = ksgn_vocab::Setting::O27R7.labels();
        let r = labels.n_predicates();
        // Two edges: predicate 0 on the first only, scored 0.8 there and 0.3 on the second.
        let mut probs = vec![0.1f32; 2 * r];
        let mut targets = vec![0f32; 2 * r];
        probs[0] = 0.8;
        probs[r] = 0.3;
        targets[0] = 1.0;
        let scene = ScenePrediction {
            scan_id: "s".into(),
            n_classes: labels.n_classes(),
            n_predicates: r,
            object_probs: vec![0.0; 2 * labels.n_classes()],
            object_labels: vec![0, 1],
            edges: vec![[0, 1], [1, 0]],
            predicate_probs: probs,
            predicate_targets: targets,
            gt_triplets: vec![[0, 1, 0]],
        };
        let rows = predicate_scores(&[scene], labels, 0.5);
        assert_eq!(rows.len(), r);
        let p0 = &rows[0];
        assert_eq!((p0.positives, p0.negatives, p0.recall, p0.auc), (1, 1, 1.0, 1.0));
        assert!((p0.mean_positive - 0.8).abs() < 1e-6 && (p0.mean_negative - 0.3).abs() < 1e-6);
        // A predicate on no edge: recall and AUC undefined, empty in the CSV.
        assert!(rows[1].recall.is_nan() && rows[1].auc.is_nan());
        let csv = predicate_scores_csv(&rows);
        assert!(csv.lines().nth(2).unwrap().ends_with(",0,2,,0.100000,,,"), "{csv}");
    }

    /// `left` scored higher on a `right` pair than on its own: the AUC over all negatives still
    /// credits it against the unrelated pair, the group AUC does not.
    #[test]
    fn group_auc_compares_with_sibling_predicates_only() {
        let labels = ksgn_vocab::Setting::O160R26.labels();
        let r = labels.n_predicates();
        let (left, right) = (labels.predicate_index(2).unwrap(), labels.predicate_index(3).unwrap());
        let mut probs = vec![0.0f32; 3 * r];
        let mut targets = vec![0f32; 3 * r];
        for (k, score) in [0.6f32, 0.7, 0.1].into_iter().enumerate() {
            probs[k * r + left] = score;
        }
        targets[left] = 1.0;
        targets[r + right] = 1.0;
        let scene = ScenePrediction {
            scan_id: "s".into(),
            n_classes: labels.n_classes(),
            n_predicates: r,
            object_probs: vec![0.0; 3 * labels.n_classes()],
            object_labels: vec![0, 1, 2],
            edges: vec![[0, 1], [1, 0], [0, 2]],
            predicate_probs: probs,
            predicate_targets: targets,
            gt_triplets: vec![[0, 1, left as u32], [1, 0, right as u32]],
        };
        let rows = predicate_scores(&[scene], labels, 0.5);
        assert_eq!((rows[left].auc, rows[left].group_auc, rows[left].recall), (0.5, 0.0, 1.0));
        // `right` scores 0 everywhere: against its one sibling negative (the left pair) a tie.
        assert_eq!(rows[right].group_auc, 0.5);
    }
}
