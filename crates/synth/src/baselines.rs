//! Baselines that say how hard a prepared dataset is, computed on its test
//! split after "training" on its train split, scored with the metrics of `ksgn-eval`:
//!
//! * **Box-size 1-NN** (objects): each object is the 4 numbers `[sorted ln box extents (3),
//!   bottom height]` of its observed points; the classes are ranked by the Euclidean distance of
//!   their nearest training object (distinct classes), so Obj@k counts the true class among the
//!   k nearest distinct classes. A dataset whose classes this separates tests box sizes, not
//!   recognition.
//! * **Class prior** (predicates): given the ground-truth classes of a candidate edge, the
//!   predicate set most often annotated on related training pairs of those two classes
//!   (unseen class pair: the most frequent set over all training pairs). It is told that the
//!   pair is related, so it is the ceiling of what knowing the classes alone gives.
//! * **Geometry only** (predicates): the class-free rules of [`crate::rules`] on the observed
//!   boxes: `standing on` where a box rests on another's top (its bottom within
//!   [`ON_TOP_TOL`] of the other's top, footprints overlapping; such pairs get nothing else, as
//!   supported pairs carry no spatial labels), else left/right/front/behind/close by. The
//!   comparatives, `same as` and `same symmetry as` need classes or shapes and are never
//!   predicted.
//!
//! Both predicate baselines predict the ground-truth classes for every object, so their RE,
//! RE_single and triplet recall measure the predicates alone (their Obj@k is 100 % by
//! construction and not reported).
//!
//! "Observed box": the axis-aligned box of an object's sampled points as the prep cache holds
//! them (the P points of `object_points`, un-normalised with the context's mean and box size):
//! what a network sees, noise, holes and occlusion included.

use crate::rules::{self, RuleObject};
use crate::shapes::ShapeKind;
use crate::SynthError;
use ksgn_eval::{evaluate, EvalConfig, ScenePrediction};
use ksgn_vocab::{LabelSet, SceneSample};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

/// Tolerance (metres) of "rests on the other's top" on observed boxes: the sampled points are a
/// noisy subset, so the top of a table's observed box sits a few millimetres to centimetres
/// below the true top.
pub const ON_TOP_TOL: f64 = 0.05;

/// `(min, max)` of object `i`'s observed points (module doc).
pub fn observed_box(sample: &SceneSample, i: usize) -> ([f64; 3], [f64; 3]) {
    let (c, p) = (sample.channels, sample.points_per_object);
    let ctx = &sample.object_context[i * ksgn_vocab::CONTEXT_DIM..(i + 1) * ksgn_vocab::CONTEXT_DIM];
    let pts = &sample.object_points[i * c * p..(i + 1) * c * p];
    let mut min = [0.0; 3];
    let mut max = [0.0; 3];
    for k in 0..3 {
        let row = &pts[k * p..(k + 1) * p];
        let lo = row.iter().copied().fold(f32::INFINITY, f32::min) as f64;
        let hi = row.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        let (mean, size) = (ctx[k] as f64, ctx[6 + k] as f64);
        // Normalised = (raw − mean) · s with one scale s for all axes: s = (hi − lo) / size.
        let lo_raw = if hi > lo && size > 0.0 { mean + lo * size / (hi - lo) } else { mean };
        min[k] = lo_raw;
        max[k] = lo_raw + size;
    }
    (min, max)
}

/// The 1-NN features of a box: sorted `ln` extents (each at least 1 mm) and the bottom height.
pub fn box_features(min: [f64; 3], max: [f64; 3]) -> [f64; 4] {
    let mut e = [0, 1, 2].map(|k| (max[k] - min[k]).max(1e-3).ln());
    e.sort_by(f64::total_cmp);
    [e[0], e[1], e[2], min[2]]
}

/// A 1-nearest-neighbour classifier over labelled feature vectors.
#[derive(Debug, Clone, Default)]
pub struct NearestNeighbour<const D: usize> {
    points: Vec<([f64; D], usize)>,
}

impl<const D: usize> NearestNeighbour<D> {
    pub fn new(points: Vec<([f64; D], usize)>) -> Self {
        Self { points }
    }

    /// Distinct classes ordered by the distance of their nearest training point (ties: lower
    /// class index first); classes without training points are absent.
    pub fn ranked_classes(&self, query: &[f64; D]) -> Vec<usize> {
        let mut best: HashMap<usize, f64> = HashMap::new();
        for (x, c) in &self.points {
            let d: f64 = (0..D).map(|k| (x[k] - query[k]).powi(2)).sum();
            let e = best.entry(*c).or_insert(f64::INFINITY);
            *e = e.min(d);
        }
        let mut r: Vec<(usize, f64)> = best.into_iter().collect();
        r.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        r.into_iter().map(|(c, _)| c).collect()
    }
}

/// One row of the baselines table; `None` = not applicable.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BaselineRow {
    pub name: &'static str,
    pub uses: &'static str,
    pub obj_at_1: Option<f64>,
    pub obj_at_5: Option<f64>,
    pub re: Option<f64>,
    pub re_single: Option<f64>,
    pub triplet_recall: Option<f64>,
}

/// The baselines of one dataset.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Baselines {
    pub train_scans: usize,
    pub test_scans: usize,
    pub test_objects: usize,
    /// Directed test pairs with at least one ground-truth predicate.
    pub test_gt_pairs: u64,
    /// Share of those whose class pair was seen related in training (the class prior's cover).
    pub class_pairs_seen: f64,
    pub rows: Vec<BaselineRow>,
    /// The box-size 1-NN per test class, most frequent first: where box sizes alone decide.
    pub box_nn_per_class: Vec<ClassHits>,
}

/// One class of the box-size 1-NN's test objects.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassHits {
    pub class: String,
    pub objects: usize,
    /// Objects whose nearest training box is of their own class.
    pub hits: usize,
    /// The class most often named instead, with its count (ties: the lower class index).
    pub confused_with: Option<(String, usize)>,
}

/// Per-class hits of (ground truth, first-ranked class) pairs, most frequent class first (ties:
/// the lower class index).
fn class_hits(pairs: &[(usize, usize)], labels: &LabelSet) -> Vec<ClassHits> {
    let c = labels.n_classes();
    let mut counts = vec![vec![0usize; c]; c];
    for &(gt, pred) in pairs {
        counts[gt][pred] += 1;
    }
    let mut rows: Vec<(usize, ClassHits)> = (0..c)
        .filter_map(|gt| {
            let objects: usize = counts[gt].iter().sum();
            let confused_with = (0..c)
                .filter(|&k| k != gt && counts[gt][k] > 0)
                .max_by(|&a, &b| counts[gt][a].cmp(&counts[gt][b]).then(b.cmp(&a)))
                .map(|k| (labels.classes[k].clone(), counts[gt][k]));
            (objects > 0).then(|| {
                (gt, ClassHits { class: labels.classes[gt].clone(), objects, hits: counts[gt][gt], confused_with })
            })
        })
        .collect();
    rows.sort_by(|a, b| b.1.objects.cmp(&a.1.objects).then(a.0.cmp(&b.0)));
    rows.into_iter().map(|(_, r)| r).collect()
}

/// Ground-truth predicate set (a bit mask over the setting's outputs) of every related directed pair of a sample (self-pairs left out).
fn gt_sets(s: &SceneSample) -> HashMap<(u32, u32), u64> {
    let mut m: HashMap<(u32, u32), u64> = HashMap::new();
    for &[a, b, p] in &s.gt_triplets {
        if a != b {
            *m.entry((a, b)).or_default() |= 1u64 << p;
        }
    }
    m
}

fn one_hot_objects(s: &SceneSample, n_classes: usize) -> Vec<f32> {
    let mut probs = vec![0f32; s.n_objects() * n_classes];
    for (i, &l) in s.object_labels.iter().enumerate() {
        if l >= 0 {
            probs[i * n_classes + l as usize] = 1.0;
        }
    }
    probs
}

fn scene(s: &SceneSample, labels: &LabelSet, object_probs: Vec<f32>, predicate_probs: Vec<f32>) -> ScenePrediction {
    ScenePrediction {
        scan_id: s.scan_id.clone(),
        n_classes: labels.n_classes(),
        n_predicates: s.n_predicates,
        object_probs,
        object_labels: s.object_labels.clone(),
        edges: s.edges.clone(),
        predicate_probs,
        predicate_targets: s.predicate_targets.clone(),
        gt_triplets: s.gt_triplets.clone(),
    }
}

fn edge_probs(s: &SceneSample, mut predict: impl FnMut(usize, usize) -> u64) -> Vec<f32> {
    let r = s.n_predicates;
    let mut q = vec![0f32; s.n_edges() * r];
    for (e, &[a, b]) in s.edges.iter().enumerate() {
        let m = predict(a as usize, b as usize);
        for k in 0..r {
            if m >> k & 1 == 1 {
                q[e * r + k] = 1.0;
            }
        }
    }
    q
}

/// A rule object of the class-free geometry baseline: every object its own "class" (so no
/// same-class comparative fires) and a plain axis-aligned box (no shape or turn is known: the
/// box of the observed points).
fn class_free(id: usize, (min, max): ([f64; 3], [f64; 3])) -> RuleObject {
    RuleObject {
        id: id as u32,
        label: format!("object {id}"),
        shape: ShapeKind::Box,
        size: [0, 1, 2].map(|k| max[k] - min[k]),
        yaw: 0.0,
        min,
        max,
    }
}

/// Whether `a` rests on `b`'s top (module doc).
fn rests_on(a: &RuleObject, b: &RuleObject) -> bool {
    // overlap = [footprint overlap in the plane, z overlap]: the footprints must overlap.
    rules::overlap(a, b)[0] > 0.0 && (a.min[2] - b.max[2]).abs() <= ON_TOP_TOL
}

/// The geometry-only predicate set of the ordered pair, as output indices of `labels`.
fn geometry_set(a: &RuleObject, b: &RuleObject, labels: &LabelSet) -> u64 {
    let out = |id: u8| labels.predicate_index(id).map_or(0, |k| 1u64 << k);
    if rests_on(a, b) {
        return out(15);
    }
    if rests_on(b, a) {
        return 0;
    }
    rules::pair_predicates(a, b, false, true).map_or(0, |ps| ps.into_iter().fold(0, |m, p| m | out(p)))
}

/// Computes the three baselines (module doc) of `test` against `train`, in the setting `labels`.
pub fn dataset_baselines(
    train: &[SceneSample],
    test: &[SceneSample],
    labels: &LabelSet,
) -> Result<Baselines, SynthError> {
    let c = labels.n_classes();
    let cfg = EvalConfig::default();
    if let Some(s) = train.iter().chain(test).find(|s| s.n_predicates > 64) {
        return Err(SynthError::Config(format!(
            "scan {}: {} predicate outputs (the baselines hold a predicate set in 64 bits)",
            s.scan_id, s.n_predicates
        )));
    }
    // (a) box-size 1-NN.
    let mut points = Vec::new();
    for s in train {
        for (i, &l) in s.object_labels.iter().enumerate() {
            if l >= 0 {
                let (min, max) = observed_box(s, i);
                points.push((box_features(min, max), l as usize));
            }
        }
    }
    let nn = NearestNeighbour::new(points);
    let mut first_ranked: Vec<(usize, usize)> = Vec::new();
    let knn_scenes: Vec<ScenePrediction> = test
        .iter()
        .map(|s| {
            let mut probs = vec![0f32; s.n_objects() * c];
            for i in 0..s.n_objects() {
                let (min, max) = observed_box(s, i);
                let ranked = nn.ranked_classes(&box_features(min, max));
                if let (Ok(gt), Some(&top)) = (usize::try_from(s.object_labels[i]), ranked.first()) {
                    first_ranked.push((gt, top));
                }
                // Strictly decreasing scores in rank order: the eval rank is the position.
                let norm = (ranked.len() * (ranked.len() + 1) / 2).max(1) as f32;
                for (pos, &k) in ranked.iter().enumerate() {
                    probs[i * c + k] = (ranked.len() - pos) as f32 / norm;
                }
            }
            scene(s, labels, probs, vec![0.0; s.n_edges() * s.n_predicates])
        })
        .collect();
    let knn = evaluate(&knn_scenes, labels, &cfg)?;
    // (b) class prior over related training pairs.
    let mut by_pair: HashMap<(i64, i64), HashMap<u64, u64>> = HashMap::new();
    let mut overall: HashMap<u64, u64> = HashMap::new();
    for s in train {
        for ((a, b), m) in gt_sets(s) {
            let key = (s.object_labels[a as usize], s.object_labels[b as usize]);
            *by_pair.entry(key).or_default().entry(m).or_default() += 1;
            *overall.entry(m).or_default() += 1;
        }
    }
    // Most frequent set; ties: the smaller mask, so the choice does not depend on hash order.
    let mode = |h: &HashMap<u64, u64>| h.iter().max_by(|x, y| x.1.cmp(y.1).then(y.0.cmp(x.0))).map_or(0, |(m, _)| *m);
    let fallback = mode(&overall);
    let prior: HashMap<(i64, i64), u64> = by_pair.iter().map(|(k, h)| (*k, mode(h))).collect();
    let (mut gt_pairs, mut seen) = (0u64, 0u64);
    for s in test {
        for (a, b) in gt_sets(s).into_keys() {
            gt_pairs += 1;
            seen += u64::from(prior.contains_key(&(s.object_labels[a as usize], s.object_labels[b as usize])));
        }
    }
    let prior_scenes: Vec<ScenePrediction> = test
        .iter()
        .map(|s| {
            let q = edge_probs(s, |a, b| *prior.get(&(s.object_labels[a], s.object_labels[b])).unwrap_or(&fallback));
            scene(s, labels, one_hot_objects(s, c), q)
        })
        .collect();
    let class_prior = evaluate(&prior_scenes, labels, &cfg)?;
    // (c) geometry only.
    let geo_scenes: Vec<ScenePrediction> = test
        .iter()
        .map(|s| {
            let boxes: Vec<RuleObject> = (0..s.n_objects()).map(|i| class_free(i, observed_box(s, i))).collect();
            let q = edge_probs(s, |a, b| geometry_set(&boxes[a], &boxes[b], labels));
            scene(s, labels, one_hot_objects(s, c), q)
        })
        .collect();
    let geometry = evaluate(&geo_scenes, labels, &cfg)?;
    let pred_row = |name, uses, m: &ksgn_eval::Metrics| BaselineRow {
        name,
        uses,
        obj_at_1: None,
        obj_at_5: None,
        re: Some(m.re),
        re_single: Some(m.re_single),
        triplet_recall: Some(m.triplet_recall),
    };
    Ok(Baselines {
        train_scans: train.len(),
        test_scans: test.len(),
        test_objects: test.iter().map(|s| s.n_objects()).sum(),
        test_gt_pairs: gt_pairs,
        class_pairs_seen: if gt_pairs == 0 { f64::NAN } else { seen as f64 / gt_pairs as f64 },
        rows: vec![
            BaselineRow {
                name: "box-size 1-NN",
                uses: "sorted ln box extents + bottom height of the observed points",
                obj_at_1: Some(knn.obj_at_1),
                obj_at_5: Some(knn.obj_at_5),
                re: None,
                re_single: None,
                triplet_recall: None,
            },
            pred_row("class prior", "GT classes of the pair: most frequent training predicate set", &class_prior),
            pred_row("geometry only", "rules.rs on the observed boxes, no classes", &geometry),
        ],
        box_nn_per_class: class_hits(&first_ranked, labels),
    })
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{:.1}", 100.0 * v))
}

impl Baselines {
    /// The table in Markdown, with the dataset sizes it was computed on.
    pub fn markdown(&self, dataset: &str) -> String {
        let mut s = format!(
            "# Baselines of {dataset}\n\nTrained on {} train scans, scored on {} test scans ({} objects, {} related pairs; \
             {:.1} % of those have a class pair seen related in training). Percentages; predicate baselines are given \
             the ground-truth classes (see `ksgn_synth::baselines`).\n\n\
             | baseline | uses | Obj@1 | Obj@5 | RE | RE_single | triplet recall |\n|---|---|---|---|---|---|---|\n",
            self.train_scans,
            self.test_scans,
            self.test_objects,
            self.test_gt_pairs,
            100.0 * self.class_pairs_seen
        );
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} |",
                r.name,
                r.uses,
                pct(r.obj_at_1),
                pct(r.obj_at_5),
                pct(r.re),
                pct(r.re_single),
                pct(r.triplet_recall)
            );
        }
        s
    }

    /// The table as CSV (fractions; empty = not applicable).
    pub fn csv(&self) -> String {
        let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
        let mut s = String::from("baseline,obj_at_1,obj_at_5,re,re_single,triplet_recall\n");
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                r.name,
                f(r.obj_at_1),
                f(r.obj_at_5),
                f(r.re),
                f(r.re_single),
                f(r.triplet_recall)
            );
        }
        s
    }

    /// The box-size 1-NN per test class as CSV (`class,objects,hits,obj_at_1,confused_with,confused_count`).
    pub fn per_class_csv(&self) -> String {
        let mut s = String::from("class,objects,hits,obj_at_1,confused_with,confused_count\n");
        for r in &self.box_nn_per_class {
            let (with, n) =
                r.confused_with.as_ref().map_or((String::new(), String::new()), |(c, n)| (c.clone(), n.to_string()));
            let _ =
                writeln!(s, "{},{},{},{:.6},{with},{n}", r.class, r.objects, r.hits, r.hits as f64 / r.objects as f64);
        }
        s
    }

    /// Writes `baselines.md`, `baselines.csv` and `box_nn_per_class.csv` into `dir` (atomically).
    pub fn write(&self, dir: &Path, dataset: &str) -> Result<(), SynthError> {
        ksgn_plumbing::write_atomic(&dir.join("baselines.md"), self.markdown(dataset).as_bytes())?;
        ksgn_plumbing::write_atomic(&dir.join("baselines.csv"), self.csv().as_bytes())?;
        ksgn_plumbing::write_atomic(&dir.join("box_nn_per_class.csv"), self.per_class_csv().as_bytes())?;
        Ok(())
    }
}

/// The baselines of a prep cache folder (`ksgn prep`'s output, with `manifest.json`).
pub fn prepared_baselines(cache: &Path) -> Result<Baselines, SynthError> {
    let ds = ksgn_pointcloud::cache::PreparedDataset::open(cache)?;
    let labels = ds.config.setting.labels();
    let train = ds.load_split(ksgn_vocab::formats::Split::Train)?;
    let test = ds.load_split(ksgn_vocab::formats::Split::Test)?;
    dataset_baselines(&train, &test, labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_neighbour_ranks_distinct_classes_by_their_nearest_point() {
        // Class 2 has the single nearest point; class 0 has many points, all farther; class 1
        // is farthest. Distinct classes, so class 0's second point does not take rank 3.
        let nn = NearestNeighbour::new(vec![
            ([0.0, 0.0], 0),
            ([0.5, 0.0], 0),
            ([3.0, 0.0], 1),
            ([1.1, 0.0], 2),
            ([0.4, 0.0], 0),
        ]);
        assert_eq!(nn.ranked_classes(&[1.0, 0.0]), vec![2, 0, 1]);
        assert_eq!(nn.ranked_classes(&[2.9, 0.0]), vec![1, 2, 0]);
        assert!(NearestNeighbour::<2>::default().ranked_classes(&[0.0, 0.0]).is_empty());
    }

    #[test]
    fn class_hits_count_each_class_and_its_most_frequent_confusion() {
        let labels = ksgn_vocab::Setting::O27R7.labels();
        // Class 3: 4 objects, 1 right, 2 named 5, 1 named 1; class 0: 1 object, named 3.
        let pairs = [(3, 3), (3, 5), (0, 3), (3, 1), (3, 5)];
        let rows = class_hits(&pairs, labels);
        let name = |k: usize| labels.classes[k].clone();
        assert_eq!(
            rows,
            vec![
                ClassHits { class: name(3), objects: 4, hits: 1, confused_with: Some((name(5), 2)) },
                ClassHits { class: name(0), objects: 1, hits: 0, confused_with: Some((name(3), 1)) },
            ]
        );
    }

    #[test]
    fn box_features_are_rotation_free_and_keep_the_bottom() {
        let a = box_features([0.0, 0.0, 0.4], [0.5, 2.0, 1.4]);
        let b = box_features([1.0, 3.0, 0.4], [3.0, 3.5, 1.4]);
        assert_eq!(a, b);
        assert!((a[0] - 0.5f64.ln()).abs() < 1e-12 && (a[2] - 2.0f64.ln()).abs() < 1e-12 && a[3] == 0.4);
    }

    /// A hand-made sample: objects given by raw points, normalised as the prep cache does.
    fn sample(objects: &[(i64, Vec<[f32; 3]>)], edges: Vec<[u32; 2]>, gt: Vec<[u32; 3]>) -> SceneSample {
        let p = objects[0].1.len();
        let r = 26;
        let mut object_points = Vec::new();
        let mut object_context = Vec::new();
        for (_, pts) in objects {
            assert_eq!(pts.len(), p);
            let ctx = ksgn_pointcloud::geometry::context_vector(pts.iter().copied());
            let mean = [ctx[0], ctx[1], ctx[2]];
            let radius =
                pts.iter().map(|q| (0..3).map(|k| (q[k] - mean[k]).powi(2)).sum::<f32>().sqrt()).fold(0f32, f32::max);
            for k in 0..3 {
                object_points.extend(pts.iter().map(|q| (q[k] - mean[k]) / radius));
            }
            object_context.extend_from_slice(&ctx);
        }
        let mut predicate_targets = vec![0f32; edges.len() * r];
        for &[a, b, k] in &gt {
            if let Some(e) = edges.iter().position(|&x| x == [a, b]) {
                predicate_targets[e * r + k as usize] = 1.0;
            }
        }
        SceneSample {
            scan_id: "hand-made".into(),
            object_ids: (1..=objects.len() as u32).collect(),
            channels: 3,
            points_per_object: p,
            points_per_union: 0,
            object_points,
            object_context,
            union_points: Vec::new(),
            union_context: vec![0.0; edges.len() * ksgn_vocab::CONTEXT_DIM],
            edge_descriptor: vec![0.0; edges.len() * ksgn_vocab::CONTEXT_DIM],
            object_labels: objects.iter().map(|o| o.0).collect(),
            predicate_targets,
            n_predicates: r,
            edges,
            gt_triplets: gt,
        }
    }

    /// The 8 corners of a box.
    fn corners(min: [f32; 3], max: [f32; 3]) -> Vec<[f32; 3]> {
        (0..8).map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { max[k] } else { min[k] })).collect()
    }

    #[test]
    fn observed_box_undoes_the_prep_normalisation() {
        let s = sample(&[(0, corners([1.0, 2.0, 0.5], [1.5, 4.0, 0.75]))], vec![], vec![]);
        let (min, max) = observed_box(&s, 0);
        for (got, want) in min.iter().chain(&max).zip([1.0, 2.0, 0.5, 1.5, 4.0, 0.75]) {
            assert!((got - want).abs() < 1e-5, "{min:?} {max:?}");
        }
    }

    #[test]
    fn hand_made_baselines() {
        let labels = ksgn_vocab::Setting::O160R26.labels();
        let (chair, table, lamp) = (
            labels.class_of_label("chair").unwrap() as i64,
            labels.class_of_label("table").unwrap() as i64,
            labels.class_of_label("lamp").unwrap() as i64,
        );
        let (left, standing_on) =
            (labels.predicate_index(2).unwrap() as u32, labels.predicate_index(15).unwrap() as u32);
        // Train: a chair left of a table, a lamp standing on the table.
        let train = sample(
            &[
                (chair, corners([0.0, 0.0, 0.0], [0.5, 0.5, 0.9])),
                (table, corners([0.7, 0.0, 0.0], [1.9, 0.8, 0.75])),
                (lamp, corners([1.0, 0.2, 0.75], [1.3, 0.5, 1.2])),
            ],
            vec![[0, 1], [2, 1]],
            vec![[0, 1, left], [2, 1, standing_on]],
        );
        // Test: the same classes with slightly other sizes, the chair now 0.10 m left of the table
        // (left and close by under the rules), and a lamp that stands on the table.
        let test = sample(
            &[
                (chair, corners([0.0, 0.0, 0.0], [0.48, 0.52, 0.92])),
                (table, corners([0.58, 0.0, 0.0], [1.78, 0.9, 0.74])),
                (lamp, corners([0.9, 0.3, 0.74], [1.2, 0.6, 1.15])),
            ],
            vec![[0, 1], [1, 0], [2, 1], [1, 2]],
            vec![[0, 1, left], [2, 1, standing_on]],
        );
        let b = dataset_baselines(std::slice::from_ref(&train), std::slice::from_ref(&test), labels).unwrap();
        assert_eq!((b.train_scans, b.test_scans, b.test_objects, b.test_gt_pairs), (1, 1, 3, 2));
        assert_eq!(b.class_pairs_seen, 1.0);
        let row = |n: &str| b.rows.iter().find(|r| r.name == n).unwrap().clone();
        // Every test object's nearest training object is its own class: Obj@1 = 1.
        assert_eq!(row("box-size 1-NN").obj_at_1, Some(1.0));
        assert_eq!(b.box_nn_per_class.len(), 3);
        assert!(b.box_nn_per_class.iter().all(|r| r.objects == 1 && r.hits == 1 && r.confused_with.is_none()));
        // The class prior reproduces both training sets.
        assert_eq!(row("class prior").re, Some(1.0));
        // Geometry: the lamp rests on the table top (standing on, exact), the chair is left of
        // the table but also within 0.15 m, so `close by` makes its set wrong for RE while
        // RE_single and triplet recall count it.
        let g = row("geometry only");
        assert_eq!((g.re, g.re_single, g.triplet_recall), (Some(0.5), Some(1.0), Some(1.0)));
        let md = b.markdown("hand-made");
        assert!(md.contains("| box-size 1-NN |") && md.contains("| 100.0 | 100.0 | – | – | – |"), "{md}");
        assert_eq!(b.csv().lines().count(), 4);
    }

    /// The whole path on the `small` preset: generate, prepare, compute, write.
    #[test]
    fn small_preset_baselines_are_consistent() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let cfg = crate::SynthConfig::preset("small").unwrap();
        crate::generate(&data, &crate::SceneStatistics::embedded(), &cfg, false).unwrap();
        let ds = ksgn_pointcloud::cache::prepare(
            &data,
            &ksgn_pointcloud::config::PrepConfig::default(),
            &dir.path().join("cache"),
            false,
        )
        .unwrap();
        let b = prepared_baselines(&ds.dir).unwrap();
        assert!(b.train_scans > 0 && b.test_scans > 0 && b.test_gt_pairs > 0);
        let [knn, prior, geo] = [0, 1, 2].map(|i| b.rows[i].clone());
        let (o1, o5) = (knn.obj_at_1.unwrap(), knn.obj_at_5.unwrap());
        assert!(0.0 < o1 && o1 <= o5 && o5 <= 1.0, "{knn:?}");
        for r in [&prior, &geo] {
            let (re, single, triplets) = (r.re.unwrap(), r.re_single.unwrap(), r.triplet_recall.unwrap());
            assert!(0.0 < re && re <= single && single <= 1.0 && triplets <= 1.0, "{r:?}");
        }
        let out = dir.path().join("out");
        b.write(&out, "small").unwrap();
        let csv = std::fs::read_to_string(out.join("baselines.csv")).unwrap();
        assert_eq!(csv, b.csv());
        assert!(std::fs::read_to_string(out.join("baselines.md")).unwrap().contains("| geometry only |"));
        // Deterministic: the same cache gives the same table.
        assert_eq!(prepared_baselines(&ds.dir).unwrap(), b);
    }
}
