//! `pred_pred[0]`: the hand-made predicate–predicate matrix (the paper's Table I).

use crate::graph::Matrix3;

/// The predicate categories: predicates of one category are linked pairwise (binary, symmetric,
/// zero diagonal).
pub const PREDICATE_CATEGORIES: [(&str, &[&str]); 3] = [
    ("directional", &["left", "right", "front", "behind"]),
    ("comparison", &["bigger than", "smaller than", "higher than", "lower than"]),
    ("attachment", &["attached to", "standing on", "lying on"]),
];

/// The category matrix `[1, R+1, R+1]` over the KG predicate nodes.
pub fn category_matrix(pred_names: &[&str]) -> Matrix3 {
    let p = pred_names.len();
    let mut m = Matrix3::zeros(1, p, p);
    for (_, members) in PREDICATE_CATEGORIES {
        for (a, na) in pred_names.iter().enumerate() {
            for (b, nb) in pred_names.iter().enumerate() {
                if a != b && members.contains(na) && members.contains(nb) {
                    m.set(0, a, b, 1.0);
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_vocab::Setting;

    #[test]
    fn category_matrix_as_specified() {
        let preds = Setting::O160R26.labels().kg_predicate_names();
        let m = category_matrix(&preds);
        let id = |n: &str| preds.iter().position(|p| *p == n).unwrap();
        let groups: [&[&str]; 3] = [
            &["left", "right", "front", "behind"],
            &["bigger than", "smaller than", "higher than", "lower than"],
            &["attached to", "standing on", "lying on"],
        ];
        let mut expected = 0;
        for g in groups {
            for a in g {
                for b in g {
                    assert_eq!(m.get(0, id(a), id(b)), if a == b { 0.0 } else { 1.0 }, "{a}–{b}");
                }
            }
            expected += g.len() * (g.len() - 1);
        }
        assert_eq!(m.data.iter().filter(|x| **x != 0.0).count(), expected, "no edge across categories");
        assert_eq!(m.get(0, id("left"), id("bigger than")), 0.0);
        assert_eq!(m.get(0, id("attached to"), id("hanging on")), 0.0);
        // O27R7: of the 7 support predicates only attached to and standing on are categorised.
        let p27 = Setting::O27R7.labels().kg_predicate_names();
        let m27 = category_matrix(&p27);
        let i = |n: &str| p27.iter().position(|p| *p == n).unwrap();
        assert_eq!(m27.data.iter().filter(|x| **x != 0.0).count(), 2);
        assert_eq!(m27.get(0, i("attached to"), i("standing on")), 1.0);
    }
}
