//! Property tests of the metrics on random scenes (O27R7: 27 classes, 7 predicates), with
//! probabilities on a coarse grid so that ties, which the rank rules must break the 3DSSG way,
//! are common:
//!
//! * the metrics do not depend on the order of objects or of candidate edges;
//! * RE ≤ RE_single, Obj@1 ≤ Obj@5, every recall in [0, 1] (or NaN without support);
//! * the 3DSSG protocol (object, predicate and triplet R@k, with the no-relation rule for edges
//!   without ground truth) against a slow reference written from the definitions in
//!   `metrics.rs`'s module doc: every triplet score is listed and counted, no sorting tricks.
//!
//! Case counts are set so the file runs in a few seconds.

use ksgn_eval::metrics::{evaluate, EvalConfig, Metrics, ScenePrediction};
use ksgn_vocab::{LabelSet, Setting};
use proptest::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

fn labels() -> &'static LabelSet {
    Setting::O27R7.labels()
}

/// Probabilities on a grid of 7 values: ties within a row and across products are frequent.
fn prob() -> impl Strategy<Value = f32> {
    prop::sample::select(vec![0.0f32, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0])
}

/// One scene: N in 2..=6 objects, a random subset of the ordered pairs as candidate edges, a
/// random set of ground-truth triplets (some on pairs that are not candidates, some self-pairs).
fn scene(id: usize) -> impl Strategy<Value = ScenePrediction> {
    let (c, r) = (labels().n_classes(), labels().n_predicates());
    (2usize..=6).prop_flat_map(move |n| {
        let pairs: Vec<[u32; 2]> =
            (0..n as u32).flat_map(|s| (0..n as u32).filter(move |&o| o != s).map(move |o| [s, o])).collect();
        let max_e = pairs.len();
        (
            prop::collection::vec(0..c as i64, n),
            prop::collection::vec(prob(), n * c),
            prop::sample::subsequence(pairs, 0..=max_e),
            prop::collection::vec(prob(), max_e * r),
            prop::collection::btree_set((0..n as u32, 0..n as u32, 0..r as u32), 0..10),
        )
            .prop_map(move |(object_labels, object_probs, edges, q, gt)| {
                let gt_triplets: Vec<[u32; 3]> = gt.into_iter().map(|(s, o, p)| [s, o, p]).collect();
                let predicate_targets = edges
                    .iter()
                    .flat_map(|&[s, o]| {
                        let gt = &gt_triplets;
                        (0..r as u32).map(move |p| if gt.contains(&[s, o, p]) { 1.0 } else { 0.0 })
                    })
                    .collect();
                ScenePrediction {
                    scan_id: format!("scene{id}"),
                    n_classes: c,
                    n_predicates: r,
                    object_probs,
                    object_labels,
                    predicate_probs: q[..edges.len() * r].to_vec(),
                    edges,
                    predicate_targets,
                    gt_triplets,
                }
            })
    })
}

fn scenes() -> impl Strategy<Value = Vec<ScenePrediction>> {
    (scene(0), scene(1), scene(2), 1usize..=3).prop_map(|(a, b, c, k)| [a, b, c].into_iter().take(k).collect())
}

/// The scene with its objects renumbered by `perm` (old index i becomes perm[i]) and its
/// candidate edges reordered by `edge_order`.
fn permuted(s: &ScenePrediction, perm: &[usize], edge_order: &[usize]) -> ScenePrediction {
    let (c, r, n) = (s.n_classes, s.n_predicates, s.object_labels.len());
    let mut out = s.clone();
    for i in 0..n {
        out.object_labels[perm[i]] = s.object_labels[i];
        out.object_probs[perm[i] * c..(perm[i] + 1) * c].copy_from_slice(&s.object_probs[i * c..(i + 1) * c]);
    }
    let p = |i: u32| perm[i as usize] as u32;
    out.edges = edge_order.iter().map(|&e| [p(s.edges[e][0]), p(s.edges[e][1])]).collect();
    let rows = |v: &[f32]| edge_order.iter().flat_map(|&e| v[e * r..(e + 1) * r].to_vec()).collect::<Vec<f32>>();
    out.predicate_probs = rows(&s.predicate_probs);
    out.predicate_targets = rows(&s.predicate_targets);
    out.gt_triplets = s.gt_triplets.iter().rev().map(|&[a, b, q]| [p(a), p(b), q]).collect();
    out
}

fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// `a ≤ b`, or both NaN (no support: a scene set without ground-truth pairs or candidate edges).
fn ordered(a: f64, b: f64) -> bool {
    a <= b || (a.is_nan() && b.is_nan())
}

fn run(scenes: &[ScenePrediction], cfg: &EvalConfig) -> Metrics {
    evaluate(scenes, labels(), cfg).expect("generated scenes are valid")
}

/// The 3DSSG recalls of the module doc, computed the slow way.
#[derive(Default)]
struct Reference {
    obj_ranks: Vec<usize>,
    pred_all: Vec<usize>,
    pred_gt: Vec<usize>,
    trip_all: Vec<usize>,
    trip_gt: Vec<usize>,
    trip_all_gt: Vec<usize>,
}

impl Reference {
    fn of(scenes: &[ScenePrediction], cfg: &EvalConfig) -> Reference {
        let k = cfg.triplet_top_k;
        let mut out = Reference::default();
        for s in scenes {
            let (c, r) = (s.n_classes, s.n_predicates);
            let p = |i: u32| &s.object_probs[i as usize * c..(i as usize + 1) * c];
            let label = |i: u32| s.object_labels[i as usize] as usize;
            for i in 0..s.object_labels.len() as u32 {
                let row = p(i);
                out.obj_ranks.push(1 + row.iter().filter(|&&x| x > row[label(i)]).count());
            }
            // Ground truth per ordered pair of distinct objects.
            let mut gt: BTreeMap<(u32, u32), BTreeSet<usize>> = BTreeMap::new();
            for &[a, b, q] in &s.gt_triplets {
                if a != b {
                    gt.entry((a, b)).or_default().insert(q as usize);
                }
            }
            let candidates: BTreeSet<(u32, u32)> = s.edges.iter().map(|&[a, b]| (a, b)).collect();
            for (&pair, set) in &gt {
                if !candidates.contains(&pair) {
                    out.trip_all_gt.extend(std::iter::repeat_n(k + 1, set.len()));
                }
            }
            for (e, &[a, b]) in s.edges.iter().enumerate() {
                let q = &s.predicate_probs[e * r..(e + 1) * r];
                // Every triplet score of the edge, as the doc writes it: (p_s[x]·p_o[y])·q[z].
                let mut scores = Vec::with_capacity(c * c * r);
                for x in 0..c {
                    for y in 0..c {
                        for z in 0..r {
                            scores.push((p(a)[x] * p(b)[y]) * q[z]);
                        }
                    }
                }
                let cut = |rank: usize| if rank > k { k + 1 } else { rank };
                match gt.get(&(a, b)) {
                    // The no-relation rule: one "none" entry, ranked by what passes the threshold.
                    None => {
                        out.pred_all.push(1 + q.iter().filter(|&&x| x >= cfg.none_threshold).count());
                        out.trip_all.push(cut(1 + scores.iter().filter(|&&t| t >= cfg.none_threshold).count()));
                    }
                    Some(set) => {
                        for &g in set {
                            let pred = 1 + q.iter().filter(|&&x| x > q[g]).count();
                            out.pred_all.push(pred);
                            out.pred_gt.push(pred);
                            let v = (p(a)[label(a)] * p(b)[label(b)]) * q[g];
                            let trip = cut(1 + scores.iter().filter(|&&t| t > v).count());
                            out.trip_all.push(trip);
                            out.trip_gt.push(trip);
                            out.trip_all_gt.push(trip);
                        }
                    }
                }
            }
        }
        out
    }
}

fn recall(ranks: &[usize], k: usize) -> f64 {
    if ranks.is_empty() {
        f64::NAN
    } else {
        ranks.iter().filter(|&&r| r <= k).count() as f64 / ranks.len() as f64
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn metrics_do_not_depend_on_the_order_of_objects_or_edges(
        scenes in scenes(),
        seeds in prop::collection::vec(any::<u64>(), 3),
    ) {
        let cfg = EvalConfig::default();
        let shuffled: Vec<ScenePrediction> = scenes
            .iter()
            .zip(&seeds)
            .map(|(s, &seed)| {
                // A permutation drawn from the seed (a Fisher-Yates shuffle with an LCG).
                let shuffle = |len: usize, mut x: u64| {
                    let mut v: Vec<usize> = (0..len).collect();
                    for i in (1..len).rev() {
                        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                        v.swap(i, (x >> 33) as usize % (i + 1));
                    }
                    v
                };
                permuted(s, &shuffle(s.object_labels.len(), seed), &shuffle(s.edges.len(), seed ^ 0x9e37))
            })
            .collect();
        let (a, b) = (run(&scenes, &cfg), run(&shuffled, &cfg));
        for ((name, x), (_, y)) in a.scalars().into_iter().zip(b.scalars()) {
            prop_assert!(same(x, y), "{name}: {x} before, {y} after permuting");
        }
        for (x, y) in a.per_group.iter().zip(&b.per_group) {
            prop_assert!(x.hits == y.hits && x.gt_pairs == y.gt_pairs, "{:?}", x.group);
        }
        prop_assert!(same(a.triplet_recall, b.triplet_recall));
    }

    #[test]
    fn metrics_are_ordered_and_within_zero_and_one(scenes in scenes()) {
        let m = run(&scenes, &EvalConfig::default());
        prop_assert!(ordered(m.re, m.re_single), "RE {} > RE_single {}", m.re, m.re_single);
        prop_assert!(m.obj_at_1 <= m.obj_at_5, "Obj@1 {} > Obj@5 {}", m.obj_at_1, m.obj_at_5);
        prop_assert!(m.obj_r5 <= m.obj_r10);
        prop_assert!(ordered(m.pred_r1, m.pred_r3) && ordered(m.pred_r3, m.pred_r5));
        prop_assert!(ordered(m.triplet_r50, m.triplet_r100));
        for (name, v) in m.scalars() {
            if !name.starts_with("count_") {
                prop_assert!(v.is_nan() || (0.0..=1.0).contains(&v), "{name} = {v}");
            }
        }
        for c in m.per_class_objects.iter().chain(&m.per_class_predicates) {
            prop_assert!(c.hits <= c.support && (c.support == 0 || (0.0..=1.0).contains(&c.recall)), "{}", c.name);
        }
        for g in &m.per_group {
            prop_assert!(g.hits <= g.gt_pairs, "{:?}", g.group);
        }
    }

    #[test]
    fn the_3dssg_protocol_matches_a_slow_reference(
        scenes in scenes(),
        k in prop::sample::select(vec![1usize, 3, 50, 100]),
        none_threshold in prop::sample::select(vec![0.25f32, 0.5, 0.9]),
    ) {
        let cfg = EvalConfig { triplet_top_k: k, none_threshold, ..EvalConfig::default() };
        let m = run(&scenes, &cfg);
        let r = Reference::of(&scenes, &cfg);
        let expected = [
            ("obj_r1", m.obj_r1, recall(&r.obj_ranks, 1)),
            ("obj_r5", m.obj_r5, recall(&r.obj_ranks, 5)),
            ("obj_r10", m.obj_r10, recall(&r.obj_ranks, 10)),
            ("pred_r1", m.pred_r1, recall(&r.pred_all, 1)),
            ("pred_r3", m.pred_r3, recall(&r.pred_all, 3)),
            ("pred_r5", m.pred_r5, recall(&r.pred_all, 5)),
            ("pred_r1_no_none", m.pred_r1_no_none, recall(&r.pred_gt, 1)),
            ("pred_r3_no_none", m.pred_r3_no_none, recall(&r.pred_gt, 3)),
            ("pred_r5_no_none", m.pred_r5_no_none, recall(&r.pred_gt, 5)),
            ("triplet_r50", m.triplet_r50, recall(&r.trip_all, 50)),
            ("triplet_r100", m.triplet_r100, recall(&r.trip_all, 100)),
            ("triplet_r50_no_none", m.triplet_r50_no_none, recall(&r.trip_gt, 50)),
            ("triplet_r100_no_none", m.triplet_r100_no_none, recall(&r.trip_gt, 100)),
            ("triplet_r50_all_gt", m.triplet_r50_all_gt, recall(&r.trip_all_gt, 50)),
            ("triplet_r100_all_gt", m.triplet_r100_all_gt, recall(&r.trip_all_gt, 100)),
        ];
        for (name, got, want) in expected {
            prop_assert!(same(got, want), "{name}: evaluate gives {got}, the reference {want} (k = {k})");
        }
        prop_assert_eq!(m.counts.none_edges as usize, r.pred_all.len() - r.pred_gt.len());
    }
}
