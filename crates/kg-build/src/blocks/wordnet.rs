//! `pred_pred[1]`: WordNet Wu-Palmer similarity between the predicates' synsets (NLTK's
//! `wup(sender, receiver)`), kept sparse: each predicate links to its [`WUP_TOP_K`] most similar
//! predicates (ties at the cut kept), as GB-Net's commonsense edge types are sparse, instead of
//! to every predicate with a small score (every pair of verbs has a Wu-Palmer score > 0, so the
//! dense block would be a near-uniform average). Also the synset lookup of the mapping table
//! shared with the ConceptNet block's fallback.

use crate::error::{KgError, Result};
use crate::graph::Matrix3;
use crate::mapping;
use crate::wordnet::{SynsetId, WordNet};

/// The synset `name` (e.g. `chair.n.01`) of the mapping table; an error if the database lacks it.
pub(crate) fn synset_of(wn: &WordNet, name: &str) -> Result<SynsetId> {
    wn.synset(name).ok_or_else(|| {
        KgError::Invalid(format!(
            "synset {name} of the mapping table is not in the WordNet database {}",
            wn.dir.display()
        ))
    })
}

/// Neighbours each predicate keeps in the Wu-Palmer block.
pub const WUP_TOP_K: usize = 5;

/// The Wu-Palmer block as stored: [`wu_palmer_dense`] with each row's [`WUP_TOP_K`] largest
/// scores kept.
pub(crate) fn wu_palmer_matrix(wn: &WordNet, pred_names: &[&str]) -> Result<Matrix3> {
    Ok(keep_top_k_per_row(&wu_palmer_dense(wn, pred_names)?, WUP_TOP_K))
}

/// Keeps, per row of layer 0, the `k` largest positive entries and any equal to the k-th
/// (so the result does not depend on column order); the rest become 0.
pub(crate) fn keep_top_k_per_row(m: &Matrix3, k: usize) -> Matrix3 {
    let mut out = Matrix3::zeros(1, m.rows, m.cols);
    for r in 0..m.rows {
        let mut row: Vec<f32> = (0..m.cols).map(|c| m.get(0, r, c)).filter(|&v| v > 0.0).collect();
        row.sort_by(|a, b| b.total_cmp(a));
        let Some(&cut) = row.get(k.min(row.len()).saturating_sub(1)) else { continue };
        for c in 0..m.cols {
            let v = m.get(0, r, c);
            if v > 0.0 && v >= cut {
                out.set(0, r, c, v);
            }
        }
    }
    out
}

/// Wu-Palmer `[1, R+1, R+1]` between every pair, zero diagonal, `none` row/column zero.
pub(crate) fn wu_palmer_dense(wn: &WordNet, pred_names: &[&str]) -> Result<Matrix3> {
    let p = pred_names.len();
    let mut syn = vec![None; p];
    for (i, n) in pred_names.iter().enumerate().skip(1) {
        let m = mapping::predicate_mapping(n)
            .ok_or_else(|| KgError::Invalid(format!("predicate '{n}' is not in data/predicate_map.tsv")))?;
        syn[i] = Some(synset_of(wn, &m.wordnet)?);
    }
    let mut out = Matrix3::zeros(1, p, p);
    for a in 1..p {
        for b in 1..p {
            if a != b {
                let w = wn.wup_similarity(syn[a].unwrap(), syn[b].unwrap()).unwrap_or(0.0);
                out.set(0, a, b, w as f32);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_keeps_the_largest_per_row_and_ties_at_the_cut() {
        let mut m = Matrix3::zeros(1, 3, 4);
        for (c, v) in [0.0, 0.9, 0.5, 0.7].into_iter().enumerate() {
            m.set(0, 0, c, v);
        }
        for (c, v) in [0.4, 0.0, 0.4, 0.1].into_iter().enumerate() {
            m.set(0, 1, c, v);
        }
        let t = keep_top_k_per_row(&m, 2);
        let row = |r: usize| (0..4).map(|c| t.get(0, r, c)).collect::<Vec<_>>();
        assert_eq!(row(0), [0.0, 0.9, 0.0, 0.7]);
        assert_eq!(row(1), [0.4, 0.0, 0.4, 0.0], "both 0.4 are at the cut");
        assert_eq!(row(2), [0.0; 4], "an empty row stays empty");
        assert_eq!(keep_top_k_per_row(&m, 10), m, "k above the row length keeps every positive entry");
    }
}
