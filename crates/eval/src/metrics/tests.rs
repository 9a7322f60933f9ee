//! Hand-made predictions with known answers, plus a brute-force check of the 3DSSG triplet ranks.

use super::*;
use ksgn_vocab::Setting;

const C: usize = 27; // O27R7 classes
const R: usize = 7; // O27R7 predicates

fn labels() -> &'static LabelSet {
    Setting::O27R7.labels()
}

/// A `[C]` row: zero except the given `(class, probability)` entries.
fn obj_row(entries: &[(usize, f32)]) -> Vec<f32> {
    let mut row = vec![0.0; C];
    for &(c, p) in entries {
        row[c] = p;
    }
    row
}

/// A `[R]` row of sigmoid probabilities: `low` except the given entries.
fn pred_row(low: f32, entries: &[(usize, f32)]) -> Vec<f32> {
    let mut row = vec![low; R];
    for &(r, q) in entries {
        row[r] = q;
    }
    row
}

/// A scene whose objects are predicted one-hot at their true class, with the given edges
/// (`(s, o, predicate probability row)`) and ground-truth triplets; targets follow the triplets.
fn scene(classes: &[usize], edges: &[(u32, u32, Vec<f32>)], gt: &[[u32; 3]]) -> ScenePrediction {
    let object_probs = classes.iter().flat_map(|&c| obj_row(&[(c, 1.0)])).collect();
    let mut targets = vec![0.0; edges.len() * R];
    for (e, (s, o, _)) in edges.iter().enumerate() {
        for t in gt.iter().filter(|t| t[0] == *s && t[1] == *o && t[0] != t[1]) {
            targets[e * R + t[2] as usize] = 1.0;
        }
    }
    ScenePrediction {
        scan_id: "test-scan".into(),
        n_classes: C,
        n_predicates: R,
        object_probs,
        object_labels: classes.iter().map(|&c| c as i64).collect(),
        edges: edges.iter().map(|(s, o, _)| [*s, *o]).collect(),
        predicate_probs: edges.iter().flat_map(|(_, _, q)| q.clone()).collect(),
        predicate_targets: targets,
        gt_triplets: gt.to_vec(),
    }
}

fn eval(scenes: &[ScenePrediction]) -> Metrics {
    evaluate(scenes, labels(), &EvalConfig::default()).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn object_top_k_with_ties_uses_strictly_larger_rule() {
    // object 0: true class 5 ties with class 3 at the top → rank 1 (Obj@1 hit, argmax = 3).
    // object 1: six classes strictly above the true class → rank 7 (miss @5, hit @10).
    // object 2: true class second → rank 2.
    // object 3: true class has probability 0, every other class 1/26 → rank 27.
    let mut s = scene(&[5, 0, 1, 2], &[], &[]);
    let mut probs = obj_row(&[(3, 0.4), (5, 0.4), (7, 0.2)]);
    probs.extend(obj_row(&[(1, 0.15), (2, 0.15), (3, 0.15), (4, 0.15), (5, 0.15), (6, 0.15), (0, 0.1)]));
    probs.extend(obj_row(&[(0, 0.6), (1, 0.4)]));
    probs.extend((0..C).map(|c| if c == 2 { 0.0 } else { 1.0 / 26.0 }));
    s.object_probs = probs;
    let m = eval(&[s]);
    assert!(close(m.obj_at_1, 1.0 / 4.0), "{}", m.obj_at_1);
    assert!(close(m.obj_at_5, 2.0 / 4.0));
    assert!(close(m.obj_r10, 3.0 / 4.0));
    assert_eq!(m.obj_r1, m.obj_at_1);
    // Top-1 recall per class uses argmax (lowest index among ties): object 0 is predicted 3.
    assert_eq!(m.per_class_objects[5].hits, 0);
    assert_eq!(m.per_class_objects[5].support, 1);
    assert_eq!(m.counts.objects, 4);
    // Confusions: 5→3, 0→1, 1→0, 2→0 (all once); sorted by count then (gt, predicted).
    let conf: Vec<(&str, &str)> = m.object_confusions.iter().map(|c| (c.gt.as_str(), c.predicted.as_str())).collect();
    let names = &labels().classes;
    assert_eq!(conf[0], (names[0].as_str(), names[1].as_str()));
    assert_eq!(conf.len(), 4);
    assert!(conf.contains(&(names[5].as_str(), names[3].as_str())));
}

/// Per-class object counts per scene: they sum to the scene's Obj@k, and restricting to a class
/// subset counts that subset's objects only.
#[test]
fn per_scene_object_counts_by_class_and_their_restriction() {
    // Objects of classes 5, 0, 5, 1: the first two right at top 1, the third at rank 2, the
    // fourth at rank 7.
    let mut s = scene(&[5, 0, 5, 1], &[], &[]);
    let mut probs = obj_row(&[(5, 1.0)]);
    probs.extend(obj_row(&[(0, 1.0)]));
    probs.extend(obj_row(&[(2, 0.6), (5, 0.4)]));
    probs.extend(obj_row(&[(0, 0.15), (2, 0.15), (3, 0.15), (4, 0.15), (5, 0.15), (6, 0.15), (1, 0.1)]));
    s.object_probs = probs;
    let m = eval(&[s]);
    let sc = &m.per_scene[0];
    let classes: Vec<u32> = sc.objects_by_class.iter().map(|c| c.class).collect();
    assert_eq!(classes, [0, 1, 5]);
    let five = sc.objects_by_class[2];
    assert_eq!((five.obj_at_1, five.obj_at_5), (HitCount { hits: 1, total: 2 }, HitCount { hits: 2, total: 2 }));
    assert_eq!(sc.objects_by_class.iter().map(|c| c.obj_at_1).sum::<HitCount>(), sc.obj_at_1);
    let r = sc.restricted_to_classes(&[5, 1]);
    assert_eq!(r.obj_at_1, HitCount { hits: 1, total: 3 });
    assert_eq!(r.obj_at_5, HitCount { hits: 2, total: 3 });
    assert_eq!((r.re, &r.scan_id), (sc.re, &sc.scan_id));
    assert_eq!(sc.restricted_to_classes(&[]).obj_at_1, HitCount::default());
}

#[test]
fn re_exact_versus_single_with_multi_label_sets_and_missing_edges() {
    let gt = [
        [0, 1, 0],
        [0, 1, 2], // pair (0,1): {0, 2}, predicted {0, 2} → exact and single
        [1, 2, 1], // pair (1,2): {1}, predicted {1, 3} → single only
        [2, 0, 4], // pair (2,0): not a candidate edge → miss
        [0, 2, 3], // pair (0,2): {3}, predicted {} → miss
    ];
    let edges = vec![
        (0, 1, pred_row(0.1, &[(0, 0.9), (2, 0.5)])), // 0.5 is ≥ threshold → predicted
        (1, 2, pred_row(0.1, &[(1, 0.8), (3, 0.7)])),
        (0, 2, pred_row(0.2, &[(3, 0.49)])),
        (2, 1, pred_row(0.1, &[])), // none edge
    ];
    let m = eval(&[scene(&[4, 7, 1], &edges, &gt)]);
    assert!(close(m.re, 1.0 / 4.0), "{}", m.re);
    assert!(close(m.re_single, 2.0 / 4.0), "{}", m.re_single);
    assert_eq!(m.counts.gt_pairs, 4);
    assert_eq!(m.counts.gt_pairs_missing, 1);
    assert_eq!(m.counts.gt_triplets, 5);
    assert_eq!(m.counts.gt_triplets_on_candidates, 4);
    assert_eq!(m.counts.candidate_edges, 4);
    assert_eq!(m.counts.none_edges, 1);
    // Per-predicate recall (threshold): 0 hit, 2 hit, 1 hit, 4 missing edge, 3 below threshold.
    let rec: Vec<(u64, u64)> = m.per_class_predicates.iter().map(|c| (c.support, c.hits)).collect();
    assert_eq!(rec, vec![(1, 1), (1, 1), (1, 1), (1, 0), (1, 0), (0, 0), (0, 0)]);
    assert!(close(m.mean_recall_predicates, 3.0 / 5.0));
    assert!(m.per_class_predicates[5].recall.is_nan());
    assert_eq!(m.per_class_predicates[0].name, "supported by");
}

#[test]
fn re_needs_both_object_classes_right() {
    let gt = [[0, 1, 2], [1, 0, 5]];
    let edges = vec![(0, 1, pred_row(0.0, &[(2, 0.9)])), (1, 0, pred_row(0.0, &[(5, 0.9)]))];
    let mut s = scene(&[3, 8, 0], &edges, &gt);
    // Object 1 (true class 8) is predicted as class 9: both pairs involve it.
    s.object_probs[C + 8] = 0.3;
    s.object_probs[C + 9] = 0.7;
    let m = eval(&[s.clone()]);
    assert_eq!(m.re, 0.0);
    assert_eq!(m.re_single, 0.0);
    // The 3DSSG predicate ranks do not look at object classes.
    assert_eq!(m.pred_r1_no_none, 1.0);
    // Fix the object: both pairs become exact hits.
    s.object_probs[C + 8] = 0.7;
    s.object_probs[C + 9] = 0.3;
    let m = eval(&[s]);
    assert_eq!((m.re, m.re_single), (1.0, 1.0));
}

#[test]
fn predicate_ranks_with_and_without_none_edges() {
    // Edge (0,1): GT {0, 2}; q0 = 0.9 has one larger value (0.95) → rank 2; q2 = 0.6 → rank 3.
    // Edge (1,0): GT {4}; q4 = 0.7 ties with q1 = 0.7 → rank 1 (strict rule).
    // Edge (1,2): none; two values ≥ 0.5 → rank 3.  Edge (2,1): none; nothing ≥ 0.5 → rank 1.
    let gt = [[0, 1, 0], [0, 1, 2], [1, 0, 4]];
    let edges = vec![
        (0, 1, pred_row(0.1, &[(0, 0.9), (1, 0.95), (2, 0.6)])),
        (1, 0, pred_row(0.1, &[(1, 0.7), (4, 0.7)])),
        (1, 2, pred_row(0.1, &[(3, 0.5), (6, 0.8)])),
        (2, 1, pred_row(0.49, &[])),
    ];
    let m = eval(&[scene(&[0, 1, 2], &edges, &gt)]);
    // ranks with none: [2, 3, 1, 3, 1]; without none: [2, 3, 1]
    assert!(close(m.pred_r1, 2.0 / 5.0));
    assert!(close(m.pred_r3, 1.0));
    assert!(close(m.pred_r1_no_none, 1.0 / 3.0));
    assert!(close(m.pred_r3_no_none, 1.0));
    assert!(close(m.pred_r5, 1.0));
    // One-hot objects: the only non-zero triplet scores are q itself, so triplet ranks equal the
    // predicate ranks here (all ≤ 50).
    assert_eq!(m.triplet_r50, 1.0);
    assert_eq!(m.triplet_r50_no_none, 1.0);
    // Predicate confusions: edge (0,1) top-1 is predicate 1 ∉ GT → (0→1) and (2→1);
    // edge (1,0) top-1 is 1 (lowest index of the tie) ∉ {4} → (4→1); edge (1,2): none→6.
    let conf: Vec<(String, String, u64)> =
        m.predicate_confusions.iter().map(|c| (c.gt.clone(), c.predicted.clone(), c.count)).collect();
    let n = |k: usize| labels().predicate_name(k).to_string();
    assert_eq!(conf.len(), 4);
    assert!(conf.contains(&(n(0), n(1), 1)));
    assert!(conf.contains(&(n(4), n(1), 1)));
    assert!(conf.contains(&("none".to_string(), n(6), 1)));
}

#[test]
fn triplet_ranks_are_capped_at_top_k() {
    // Subject: true class 0 at 0.05, 8 classes at 0.1, the rest share 0.1 → 8·7 = 56 scores
    // above the ground-truth score → rank 57: a hit at R@100, a miss at R@50.
    let mut subject = vec![0.1 / 18.0; C];
    subject[0] = 0.05;
    for p in subject.iter_mut().take(9).skip(1) {
        *p = 0.1;
    }
    let q = pred_row(0.4, &[]);
    let gt = [[0, 1, 3], [2, 1, 3]];
    let mut s = scene(&[0, 5, 0], &[(0, 1, q.clone()), (2, 1, q.clone())], &gt);
    s.object_probs[..C].copy_from_slice(&subject);
    // Object 2: true class 0 at 0.01, the rest share 0.99 → 26·7 = 182 ≥ 100 scores above → k+1.
    let mut weak = vec![0.99 / 26.0; C];
    weak[0] = 0.01;
    s.object_probs[2 * C..3 * C].copy_from_slice(&weak);
    let m = eval(&[s]);
    assert_eq!(m.triplet_r50, 0.0);
    assert!(close(m.triplet_r100, 0.5));
    assert!(close(m.triplet_r100_no_none, 0.5));
}

#[test]
fn none_edge_triplet_rule_counts_scores_at_or_above_threshold() {
    // One-hot objects and q with 3 values ≥ 0.5 → 3 triplet scores ≥ 0.5 → rank 4.
    let s1 = scene(&[0, 1], &[(0, 1, pred_row(0.1, &[(0, 0.5), (1, 0.9), (2, 0.7)]))], &[]);
    // Flat objects (1/27 each): every score < 0.5 → rank 1 whatever q is (the issue-#35 pitfall).
    let mut s2 = scene(&[0, 1], &[(0, 1, pred_row(0.99, &[]))], &[]);
    s2.object_probs = vec![1.0 / C as f32; 2 * C];
    let cfg = EvalConfig { triplet_top_k: 3, ..EvalConfig::default() };
    let m = evaluate(&[s1.clone(), s2.clone()], labels(), &cfg).unwrap();
    // With k = 3 the first scene's none edge has all top-3 ≥ 0.5 → rank k+1 = 4 (still ≤ 50).
    assert_eq!(m.counts.none_edges, 2);
    assert_eq!(m.triplet_r50, 1.0);
    assert!(m.triplet_r50_no_none.is_nan()); // no ground-truth triplet at all
    assert!(m.re.is_nan());
    // Predicate none rule: ranks 4 and 8 (all 7 ≥ 0.5 → R + 1).
    assert!(close(m.pred_r5, 0.5));
    assert!(close(m.pred_r1, 0.0));
}

/// Brute-force 3DSSG triplet rank (docs/reference-implementations.md §4.1 literally: sort all
/// scores, keep top k).
fn brute_triplet_ranks(s: &ScenePrediction, k: usize, thr: f32) -> Vec<usize> {
    let mut ranks = Vec::new();
    for (e, &[a, b]) in s.edges.iter().enumerate() {
        let ps = &s.object_probs[a as usize * C..(a as usize + 1) * C];
        let po = &s.object_probs[b as usize * C..(b as usize + 1) * C];
        let q = &s.predicate_probs[e * R..(e + 1) * R];
        let mut t: Vec<f32> = Vec::with_capacity(C * C * R);
        for &x in ps {
            for &y in po {
                for &z in q {
                    t.push((x * y) * z);
                }
            }
        }
        t.sort_by(|x, y| y.total_cmp(x));
        t.truncate(k);
        let gts: Vec<usize> = (0..R).filter(|&r| s.predicate_targets[e * R + r] >= 0.5).collect();
        if gts.is_empty() {
            ranks.push(t.iter().position(|&v| v < thr).map_or(k + 1, |p| p + 1));
        } else {
            let (gs, go) = (s.object_labels[a as usize] as usize, s.object_labels[b as usize] as usize);
            for g in gts {
                let v = (ps[gs] * po[go]) * q[g];
                ranks.push(t.iter().position(|&x| x == v).map_or(k + 1, |p| p + 1));
            }
        }
    }
    ranks
}

/// xorshift, enough for test data.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn random_scene(rng: &mut Rng, n: usize, quantised: bool) -> ScenePrediction {
    let mut probs = Vec::new();
    let mut classes = Vec::new();
    for _ in 0..n {
        // peaky rows so that some ground-truth scores land inside the top 100
        let mut row: Vec<f32> = (0..C).map(|_| rng.next().powi(6)).collect();
        if quantised {
            row.iter_mut().for_each(|x| *x = (*x * 4.0).round() / 4.0);
            row[0] += 0.25;
        }
        let sum: f32 = row.iter().sum();
        row.iter_mut().for_each(|x| *x /= sum);
        classes.push(if rng.next() < 0.5 { argmax(&row) } else { (rng.next() * C as f32) as usize % C });
        probs.extend(row);
    }
    let mut edges = Vec::new();
    let mut gt = Vec::new();
    for s in 0..n as u32 {
        for o in 0..n as u32 {
            if s == o || rng.next() < 0.3 {
                continue;
            }
            let mut q: Vec<f32> = (0..R).map(|_| rng.next()).collect();
            if quantised {
                q.iter_mut().for_each(|x| *x = (*x * 4.0).round() / 4.0);
            }
            for r in 0..R as u32 {
                if rng.next() < 0.2 {
                    gt.push([s, o, r]);
                }
            }
            edges.push((s, o, q));
        }
    }
    let mut sc = scene(&classes, &edges, &gt);
    sc.object_probs = probs;
    sc
}

#[test]
fn triplet_ranks_match_brute_force_sorting() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for (round, quantised) in [(0, false), (1, true), (2, false), (3, true)] {
        let s = random_scene(&mut rng, 5, quantised);
        for k in [100usize, 7] {
            let cfg = EvalConfig { triplet_top_k: k, ..EvalConfig::default() };
            let m = evaluate(std::slice::from_ref(&s), labels(), &cfg).unwrap();
            let ranks = brute_triplet_ranks(&s, k, 0.5);
            let r_at = |kk: usize| ranks.iter().filter(|&&x| x <= kk).count() as f64 / ranks.len() as f64;
            assert!(close(m.triplet_r50, r_at(50)), "round {round} k {k}: {} vs {}", m.triplet_r50, r_at(50));
            assert!(close(m.triplet_r100, r_at(100)), "round {round} k {k}");
            assert_eq!(m.counts.none_edges + m.counts.gt_triplets_on_candidates, ranks.len() as u64);
        }
        // the data must exercise both sides of the cut, or the comparison says little
        let ranks = brute_triplet_ranks(&s, 100, 0.5);
        assert!(ranks.iter().any(|&x| x <= 50) && ranks.iter().any(|&x| x > 50), "round {round}: {ranks:?}");
    }
}

#[test]
fn self_pairs_are_ignored_and_counted() {
    let gt = [[0, 0, 1], [0, 1, 2]];
    let m = eval(&[scene(&[0, 1], &[(0, 1, pred_row(0.0, &[(2, 0.9)]))], &gt)]);
    assert_eq!(m.counts.self_pair_triplets_ignored, 1);
    assert_eq!(m.counts.gt_pairs, 1);
    assert_eq!(m.re, 1.0);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let good = scene(&[0, 1], &[(0, 1, pred_row(0.0, &[(2, 0.9)]))], &[[0, 1, 2]]);
    assert!(evaluate(std::slice::from_ref(&good), labels(), &EvalConfig::default()).is_ok());
    let mut cases: Vec<(&str, ScenePrediction)> = Vec::new();
    let mut s = good.clone();
    s.object_probs.pop();
    cases.push(("object_probs", s));
    let mut s = good.clone();
    s.predicate_probs[3] = f32::NAN;
    cases.push(("not finite", s));
    let mut s = good.clone();
    s.object_labels[1] = 27;
    cases.push(("outside", s));
    let mut s = good.clone();
    s.object_labels[1] = -1;
    cases.push(("outside", s));
    let mut s = good.clone();
    s.edges[0] = [0, 5];
    cases.push(("out of range", s));
    let mut s = good.clone();
    s.gt_triplets.push([0, 1, 7]);
    cases.push(("gt_triplets[1]", s));
    let mut s = good.clone();
    s.predicate_targets[2] = 0.0;
    cases.push(("disagree", s));
    let mut s = good.clone();
    s.edges.push([0, 1]);
    s.predicate_probs.extend(pred_row(0.0, &[]));
    s.predicate_targets.extend(vec![0.0; R]);
    cases.push(("duplicates", s));
    let mut s = good.clone();
    s.n_classes = 160;
    cases.push(("label set", s));
    for (want, s) in cases {
        let err = evaluate(&[s], labels(), &EvalConfig::default()).unwrap_err().to_string();
        assert!(err.contains("test-scan") && err.contains(want), "{want}: {err}");
    }
}

#[test]
fn json_and_csv_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let gt = [[0, 1, 2]];
    let m = eval(&[scene(&[0, 1], &[(0, 1, pred_row(0.0, &[(2, 0.9)])), (1, 0, pred_row(0.0, &[]))], &gt)]);
    assert!(m.per_class_objects[3].recall.is_nan());
    let json = dir.path().join("metrics.json");
    m.write_json(&json).unwrap();
    let back = Metrics::read_json(&json).unwrap();
    // NaN != NaN, so compare the JSON forms.
    assert_eq!(serde_json::to_string(&back).unwrap(), serde_json::to_string(&m).unwrap());
    assert_eq!(back.re, 1.0);
    let csv_path = dir.path().join("metrics.csv");
    m.write_csv(&csv_path).unwrap();
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "metric,value");
    assert!(lines.contains(&"re,1"));
    assert!(lines.contains(&"count_none_edges,1"));
    assert_eq!(lines.len(), 1 + m.scalars().len());
    let pc = dir.path().join("per_class.csv");
    m.write_per_class_csv(&pc).unwrap();
    let text = std::fs::read_to_string(&pc).unwrap();
    assert_eq!(text.lines().count(), 1 + C + R);
    assert!(text.contains("object,0,wall,1,1,1\n"));
    assert!(text.contains("object,2,cabinet,0,0,\n"));
    assert!(text.contains("predicate,2,standing on,1,1,1\n"));
    // writing below a file (not a directory) is a typed error naming the path
    std::fs::write(dir.path().join("missing"), b"a file").unwrap();
    let err = m.write_json(dir.path().join("missing/metrics.json")).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
}

/// A hand-made O27R7 scene for triplet recall and RE per group. Outputs: 0 supported by,
/// 1 attached to, 2 standing on, 3 hanging on (support); 4 connected to, 5 part of, 6 build in
/// (semantic). Object 3 is misclassified.
fn grouped_scene() -> ScenePrediction {
    let gt = [
        [0, 1, 0],
        [0, 1, 2],
        [0, 1, 5], // predicted {0, 5, 6}: triplets 0, 5 hit (0.5 counts), 2 missed
        [1, 2, 4], // predicted {1, 4}: triplet hit; semantic {4} = {4} hit; not a support pair
        [2, 0, 1], // not a candidate edge: misses everything
        [0, 3, 3], // object 3 wrong: misses everything
        [2, 1, 2],
        [2, 1, 6], // predicted {2, 6}: every metric hits
    ];
    let edges = vec![
        (0, 1, pred_row(0.1, &[(0, 0.9), (2, 0.3), (5, 0.5), (6, 0.8)])),
        (1, 2, pred_row(0.1, &[(4, 0.7), (1, 0.6)])),
        (0, 3, pred_row(0.1, &[(3, 0.9)])),
        (2, 1, pred_row(0.1, &[(2, 0.95), (6, 0.6)])),
    ];
    let mut s = scene(&[4, 7, 1, 2], &edges, &gt);
    s.object_probs[3 * C + 2] = 0.2;
    s.object_probs[3 * C + 5] = 0.8;
    s
}

#[test]
fn triplet_recall_counts_each_gt_triplet_above_threshold_with_both_classes_right() {
    let m = eval(&[grouped_scene()]);
    // Hits: (0,1,0), (0,1,5), (1,2,4), (2,1,2), (2,1,6) = 5 of 8 ground-truth triplets.
    assert!(close(m.triplet_recall, 5.0 / 8.0), "{}", m.triplet_recall);
    assert!(close(m.re, 1.0 / 5.0) && close(m.re_single, 3.0 / 5.0), "{} {}", m.re, m.re_single);
    assert_eq!(m.counts.gt_triplets, 8);
}

#[test]
fn re_per_group_restricts_ground_truth_and_prediction_to_the_group() {
    let m = eval(&[grouped_scene()]);
    let groups: Vec<(PredicateGroup, u64, u64)> = m.per_group.iter().map(|g| (g.group, g.gt_pairs, g.hits)).collect();
    // Support pairs (0,1) {0,2}→{0} miss, (2,0) missing, (0,3) wrong class, (2,1) {2}→{2} hit.
    // Semantic pairs (0,1) {5}→{5,6} miss, (1,2) {4}→{4} hit, (2,1) {6}→{6} hit.
    assert_eq!(groups, vec![(PredicateGroup::Support, 4, 1), (PredicateGroup::Semantic, 3, 2)]);
    assert!(close(m.per_group[0].re, 0.25) && close(m.per_group[1].re, 2.0 / 3.0));
    assert_eq!(m.per_group[0].predicates, ["supported by", "attached to", "standing on", "hanging on"]);
    assert_eq!(m.per_group[1].predicates, ["connected to", "part of", "build in"]);
    // One group holding every predicate is RE itself.
    let all: Vec<u32> = (0..R as u32).collect();
    let mut acc_groups = PredicateGroup::present(labels());
    acc_groups.iter_mut().for_each(|g| g.1 = all.clone());
    let s = grouped_scene();
    let (pairs, edge_of, _) = validate(&s, labels()).unwrap();
    let mut acc = Acc::new(labels(), 1);
    acc.groups = acc_groups;
    accumulate_scene(&s, &pairs, &edge_of, &EvalConfig::default(), 100, &mut acc);
    let sc = &acc.per_scene[0];
    assert!(sc.groups.iter().all(|(_, c)| *c == sc.re), "{sc:?}");
}

#[test]
fn every_predicate_is_in_exactly_one_group() {
    let o160 = Setting::O160R26.labels();
    assert_eq!(o160.n_predicates(), 26);
    for k in 0..26 {
        let name = o160.predicate_name(k);
        let n = PredicateGroup::ALL.iter().filter(|g| g.predicates().contains(&name)).count();
        assert_eq!(n, 1, "{name}");
    }
    let listed: usize = PredicateGroup::ALL.iter().map(|g| g.predicates().len()).sum();
    assert_eq!(listed, 26, "a group lists a name outside the vocabulary");
    assert_eq!(PredicateGroup::present(o160).len(), 4);
    let o27: Vec<PredicateGroup> = PredicateGroup::present(labels()).into_iter().map(|g| g.0).collect();
    assert_eq!(o27, [PredicateGroup::Support, PredicateGroup::Semantic]);
    assert_eq!(PredicateGroup::Viewpoint.footnote(o160), "viewpoint = left, right, front, behind, close by");
    assert_eq!(PredicateGroup::of("none"), None);
}

#[test]
fn per_scene_counts_recompute_the_corpus_metrics_as_ratios_of_sums() {
    let mut second = scene(&[0, 1], &[(0, 1, pred_row(0.0, &[(2, 0.9)]))], &[[0, 1, 2]]);
    second.scan_id = "second".into();
    let m = eval(&[grouped_scene(), second]);
    assert_eq!(m.per_scene.len(), 2);
    assert_eq!(m.per_scene[1].scan_id, "second");
    assert_eq!(m.per_scene[0].re, HitCount { hits: 1, total: 5 });
    assert_eq!(m.per_scene[1].re, HitCount { hits: 1, total: 1 });
    // RE = (1 + 1) / (5 + 1), not the mean of 1/5 and 1/1.
    assert!(close(m.re, 2.0 / 6.0));
    for (metric, value) in [
        (RatioMetric::ObjAt1, m.obj_at_1),
        (RatioMetric::ObjAt5, m.obj_at_5),
        (RatioMetric::Re, m.re),
        (RatioMetric::ReSingle, m.re_single),
        (RatioMetric::TripletRecall, m.triplet_recall),
        (RatioMetric::GroupRe(PredicateGroup::Support), m.per_group[0].re),
        (RatioMetric::GroupRe(PredicateGroup::Semantic), m.per_group[1].re),
    ] {
        assert_eq!(metric.value(&m.per_scene), value, "{}", metric.name());
    }
    assert!(RatioMetric::GroupRe(PredicateGroup::Viewpoint).value(&m.per_scene).is_nan());
    assert_eq!(m.per_scene[0].obj_at_1, HitCount { hits: 3, total: 4 });
}

#[test]
fn metrics_written_before_the_new_fields_still_read() {
    let m = eval(&[grouped_scene()]);
    let mut v = serde_json::to_value(&m).unwrap();
    for key in ["triplet_recall", "per_group", "per_scene"] {
        v.as_object_mut().unwrap().remove(key).unwrap();
    }
    let old: Metrics = serde_json::from_value(v).unwrap();
    assert!(old.triplet_recall.is_nan() && old.per_group.is_empty() && old.per_scene.is_empty());
    assert_eq!(old.re, m.re);
}
