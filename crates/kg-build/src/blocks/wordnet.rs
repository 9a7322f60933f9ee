//! `pred_pred[1]`: WordNet Wu-Palmer similarity between the predicates' synsets (NLTK's
//! `wup(sender, receiver)`), and the synset lookup of the mapping table shared with the
//! ConceptNet block's fallback.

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

/// Wu-Palmer `[1, R+1, R+1]`, zero diagonal, `none` row/column zero.
pub(crate) fn wu_palmer_matrix(wn: &WordNet, pred_names: &[&str]) -> Result<Matrix3> {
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
