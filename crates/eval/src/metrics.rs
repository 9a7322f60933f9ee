//! Scene-graph metrics over whole test scans.
//!
//! Definitions (N objects, E candidate edges, C classes, R predicate outputs of the setting):
//!
//! * **Object rank** of an object with true class `g` and softmax row `p` (`[C]`):
//!   `rank = 1 + #{c : p_c > p_g}` (strictly larger, so tied classes share the better rank, as the
//!   3DSSG code, docs/reference-implementations.md §4.1). **Obj@k** = fraction of objects with
//!   `rank ≤ k`. The 3DSSG object R@1/5/10 use the same rank, so `obj_r1 == obj_at_1` and `obj_r5
//!   == obj_at_5`.
//! * **Argmax** (predicted class, top-1 predicate) = the lowest index among the maximal values.
//! * **RE**: over every directed pair `(s, o)`, `s ≠ o`, with at least one ground-truth predicate
//!   in `gt_triplets`: a hit when `argmax p_s = gt_s`, `argmax p_o = gt_o` and the predicted set
//!   `{r : q_r ≥ threshold}` equals the ground-truth set. A pair that is not a candidate edge is a
//!   miss. **RE_single**: the same, but the predicted set only has to intersect the ground truth.
//!   Self-pairs `(s, s)` in `gt_triplets` (3DSSG has a few) are not object pairs: they are left
//!   out and counted in [`Counts::self_pair_triplets_ignored`].
//! * **RE per predicate group** ([`crate::groups`]): RE with both the ground truth and the
//!   predicted set restricted to the group's predicates, over the pairs with at least one
//!   ground-truth predicate of the group ([`crate::GROUP_RE_DEFINITION`]).
//! * **Triplet recall**: over every ground-truth triplet `(s, o, p)` (`s ≠ o`), a hit when
//!   `(s, o)` is a candidate edge, `q_p ≥ threshold` on it and both objects' argmax classes are
//!   right (recall-style: other predicted predicates on the edge do not matter, unlike RE).
//! * **Per-scene statistics** ([`SceneCounts`]): the hits and totals of each ratio metric
//!   ([`RatioMetric`]) per scene. The corpus values are ratios of their sums (not means of
//!   per-scene ratios), so any multiset of scenes (a bootstrap resample) can be re-evaluated.
//! * **3DSSG protocol** (docs/reference-implementations.md §4.1, on the candidate edges): predicate
//!   and triplet ranks per entry; an edge with `m` ground-truth predicates gives `m` entries, an
//!   edge with none gives one "none" entry. Predicate rank of GT predicate `g`: `1 + #{r : q_r >
//!   q_g}`; of a none edge: `1 + #{r : q_r ≥ none_threshold}`. Triplet scores are `T[a, b, r] =
//!   (p_s[a]·p_o[b])·q[r]` (`[C, C, R]`), sorted descending and cut to the top `k`; the rank of GT
//!   predicate `g` is `1 + #{T > T[gt_s, gt_o, g]}` if that is `≤ k`, else `k + 1`; the rank of a
//!   none edge is `1 + #{T ≥ none_threshold}` if `≤ k`, else `k + 1`. "No none" variants use only
//!   the ground-truth entries; the "all GT" triplet variant also counts every ground-truth triplet
//!   on a pair that is not a candidate edge as rank `k + 1` (like the MonoSSG branch's "New
//!   Recall", docs/reference-implementations.md §4.2). Pitfall kept on purpose (discussed in
//!   <https://github.com/ShunChengWu/3DSSG/issues/35>): the none rule ignores object correctness
//!   and is usually rank 1, which inflates the "with none" recalls.
//! * **Per-class recall**: objects: top-1 recall per true class. Predicates: per ground-truth
//!   `(pair, predicate)` annotation, a hit when `q_g ≥ threshold` (pairs that are not candidate
//!   edges are misses). **Mean recall** = mean over classes with at least one ground-truth item.
//! * **Confusions**: objects: `(true, argmax)` pairs with `true ≠ argmax`. Predicates (candidate
//!   edges): the top-1 predicate (or `none` when its probability is below `threshold`) when it is
//!   not in the ground-truth set, for each ground-truth predicate of the edge; for a none edge,
//!   `(none, top-1)` when the top-1 passes the threshold. Sorted by count, ties by index.

use crate::groups::PredicateGroup;
use crate::{EvalError, Result};
use ksgn_plumbing::write_atomic;
use ksgn_vocab::{LabelSet, Setting};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Predictions and ground truth of one evaluated scene (whole test scan).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenePrediction {
    pub scan_id: String,
    /// C, the number of object classes of the setting.
    pub n_classes: usize,
    /// R, the number of predicate outputs of the setting (without `none`).
    pub n_predicates: usize,
    /// `[N, C]` softmax probabilities.
    pub object_probs: Vec<f32>,
    /// `[N]` ground-truth class indices.
    pub object_labels: Vec<i64>,
    /// `[E]` candidate edges `(subject, object)` (node indices).
    pub edges: Vec<[u32; 2]>,
    /// `[E, R]` sigmoid probabilities.
    pub predicate_probs: Vec<f32>,
    /// `[E, R]` multi-hot ground truth of the candidate edges (≥ 0.5 = positive).
    pub predicate_targets: Vec<f32>,
    /// Every ground-truth `(subject, object, predicate output index)` among the N objects,
    /// including pairs that are not candidate edges.
    pub gt_triplets: Vec<[u32; 3]>,
}

/// Evaluation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// A predicate is predicted when its sigmoid is `≥ threshold` (RE, RE_single, per-class
    /// recall, confusions). Default 0.5.
    pub threshold: f32,
    /// k of the 3DSSG triplet ranking (the top-k triplet scores are kept). Default 100.
    pub triplet_top_k: usize,
    /// Threshold of the 3DSSG none-edge rule (0.5 in the reference). Default 0.5.
    pub none_threshold: f32,
    /// How many object / predicate confusions to report. Default 5.
    pub top_confusions: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig { threshold: 0.5, triplet_top_k: 100, none_threshold: 0.5, top_confusions: 5 }
    }
}

/// Recall of one object class or predicate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassRecall {
    /// Class index / predicate output index of the setting.
    pub index: usize,
    pub name: String,
    /// Ground-truth items (objects / `(pair, predicate)` annotations).
    pub support: u64,
    pub hits: u64,
    /// `hits / support`; NaN (`null` in JSON) when `support == 0`.
    #[serde(with = "crate::serde_nan")]
    pub recall: f64,
}

/// One entry of the error analysis: how often `gt` was predicted as `predicted`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confusion {
    pub gt: String,
    pub predicted: String,
    pub count: u64,
    /// `count` / number of ground-truth items of `gt` (objects, predicate entries or none edges).
    pub fraction: f64,
}

/// Sizes of what was evaluated.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub scenes: u64,
    pub objects: u64,
    pub candidate_edges: u64,
    /// Candidate edges without any ground-truth predicate.
    pub none_edges: u64,
    /// Directed pairs with ≥ 1 ground-truth predicate (the RE denominator).
    pub gt_pairs: u64,
    /// Of `gt_pairs`, those that are not candidate edges (misses by definition).
    pub gt_pairs_missing: u64,
    /// Distinct ground-truth triplets (self-pairs excluded).
    pub gt_triplets: u64,
    /// Of `gt_triplets`, those on candidate edges (the 3DSSG "no none" entries).
    pub gt_triplets_on_candidates: u64,
    pub self_pair_triplets_ignored: u64,
}

/// RE of one predicate group (module doc, [`crate::GROUP_RE_DEFINITION`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupRe {
    pub group: PredicateGroup,
    /// Names of the group's predicates in this setting.
    pub predicates: Vec<String>,
    /// Ground-truth pairs with at least one predicate of the group.
    pub gt_pairs: u64,
    pub hits: u64,
    /// `hits / gt_pairs`; NaN (`null` in JSON) when `gt_pairs == 0`.
    #[serde(with = "crate::serde_nan")]
    pub re: f64,
}

/// Hits and total of one ratio metric.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HitCount {
    pub hits: u64,
    pub total: u64,
}

impl HitCount {
    fn add(&mut self, hit: bool) {
        self.total += 1;
        self.hits += u64::from(hit);
    }

    /// `hits / total`; NaN when `total == 0`.
    pub fn ratio(self) -> f64 {
        ratio(self.hits, self.total)
    }
}

impl std::iter::Sum for HitCount {
    fn sum<I: Iterator<Item = HitCount>>(iter: I) -> HitCount {
        iter.fold(HitCount::default(), |a, c| HitCount { hits: a.hits + c.hits, total: a.total + c.total })
    }
}

/// The sufficient statistics of one scene: for each [`RatioMetric`], its hits and total there.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SceneCounts {
    pub scan_id: String,
    /// Objects with rank 1 / rank ≤ 5 (Obj@1, Obj@5), out of the scene's objects.
    pub obj_at_1: HitCount,
    pub obj_at_5: HitCount,
    /// RE / RE_single hits out of the ground-truth pairs.
    pub re: HitCount,
    pub re_single: HitCount,
    /// Triplet-recall hits out of the ground-truth triplets.
    pub triplet_recall: HitCount,
    /// RE per group, for the groups of [`Metrics::per_group`] (same order).
    pub groups: Vec<(PredicateGroup, HitCount)>,
    /// Obj@1 / Obj@5 per ground-truth class of the scene's objects, ascending class index (what
    /// [`SceneCounts::restricted_to_classes`] sums). Empty in files written before it existed.
    #[serde(default)]
    pub objects_by_class: Vec<ClassObjectCounts>,
}

/// Obj@1 and Obj@5 over one scene's objects of one ground-truth class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassObjectCounts {
    /// Class index in the setting.
    pub class: u32,
    pub obj_at_1: HitCount,
    pub obj_at_5: HitCount,
}

impl SceneCounts {
    /// This scene with Obj@1 and Obj@5 counted over the objects of `classes` only (every other
    /// metric unchanged): a class subset's Obj@k, ready for [`crate::paired_bootstrap`].
    pub fn restricted_to_classes(&self, classes: &[usize]) -> SceneCounts {
        let kept = || self.objects_by_class.iter().filter(|c| classes.contains(&(c.class as usize)));
        SceneCounts {
            obj_at_1: kept().map(|c| c.obj_at_1).sum(),
            obj_at_5: kept().map(|c| c.obj_at_5).sum(),
            ..self.clone()
        }
    }
}

/// A corpus-level metric that is a ratio of per-scene sums (hits / total).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RatioMetric {
    ObjAt1,
    ObjAt5,
    Re,
    ReSingle,
    TripletRecall,
    /// RE of one predicate group.
    GroupRe(PredicateGroup),
}

impl RatioMetric {
    /// Name for tables and logs: `obj_at_1`, `re`, `re_support`, ...
    pub fn name(self) -> String {
        match self {
            RatioMetric::ObjAt1 => "obj_at_1".into(),
            RatioMetric::ObjAt5 => "obj_at_5".into(),
            RatioMetric::Re => "re".into(),
            RatioMetric::ReSingle => "re_single".into(),
            RatioMetric::TripletRecall => "triplet_recall".into(),
            RatioMetric::GroupRe(g) => format!("re_{}", g.name()),
        }
    }

    /// Hits and total of this metric in one scene (zero for a group the scene's setting lacks).
    pub fn count(self, scene: &SceneCounts) -> HitCount {
        match self {
            RatioMetric::ObjAt1 => scene.obj_at_1,
            RatioMetric::ObjAt5 => scene.obj_at_5,
            RatioMetric::Re => scene.re,
            RatioMetric::ReSingle => scene.re_single,
            RatioMetric::TripletRecall => scene.triplet_recall,
            RatioMetric::GroupRe(g) => {
                scene.groups.iter().find(|(x, _)| *x == g).map_or_else(HitCount::default, |c| c.1)
            }
        }
    }

    /// Hits and total summed over `scenes` (a scene listed twice counts twice).
    pub fn total<'a>(self, scenes: impl IntoIterator<Item = &'a SceneCounts>) -> HitCount {
        scenes.into_iter().map(|s| self.count(s)).sum()
    }

    /// The corpus value over `scenes`: `Σ hits / Σ total` (a ratio of sums, not a mean of
    /// per-scene ratios), NaN when the total is 0. Over all scenes of an evaluation it equals
    /// the [`Metrics`] field.
    pub fn value<'a>(self, scenes: impl IntoIterator<Item = &'a SceneCounts>) -> f64 {
        self.total(scenes).ratio()
    }
}

/// Every metric of one evaluation. Fractions in `[0, 1]`; NaN (`null` in JSON) when undefined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub setting: Setting,
    pub config: EvalConfig,
    #[serde(with = "crate::serde_nan")]
    pub obj_at_1: f64,
    #[serde(with = "crate::serde_nan")]
    pub obj_at_5: f64,
    #[serde(with = "crate::serde_nan")]
    pub re: f64,
    #[serde(with = "crate::serde_nan")]
    pub re_single: f64,
    /// Triplet recall (module doc). Missing in files written before it existed: NaN.
    #[serde(with = "crate::serde_nan", default = "nan")]
    pub triplet_recall: f64,
    // 3DSSG protocol.
    #[serde(with = "crate::serde_nan")]
    pub obj_r1: f64,
    #[serde(with = "crate::serde_nan")]
    pub obj_r5: f64,
    #[serde(with = "crate::serde_nan")]
    pub obj_r10: f64,
    /// Predicate R@k over all entries (ground-truth predicates and none edges).
    #[serde(with = "crate::serde_nan")]
    pub pred_r1: f64,
    #[serde(with = "crate::serde_nan")]
    pub pred_r3: f64,
    #[serde(with = "crate::serde_nan")]
    pub pred_r5: f64,
    /// Predicate R@k over ground-truth predicates only.
    #[serde(with = "crate::serde_nan")]
    pub pred_r1_no_none: f64,
    #[serde(with = "crate::serde_nan")]
    pub pred_r3_no_none: f64,
    #[serde(with = "crate::serde_nan")]
    pub pred_r5_no_none: f64,
    /// Triplet R@k over all entries of the candidate edges.
    #[serde(with = "crate::serde_nan")]
    pub triplet_r50: f64,
    #[serde(with = "crate::serde_nan")]
    pub triplet_r100: f64,
    /// Triplet R@k over the ground-truth triplets of the candidate edges.
    #[serde(with = "crate::serde_nan")]
    pub triplet_r50_no_none: f64,
    #[serde(with = "crate::serde_nan")]
    pub triplet_r100_no_none: f64,
    /// Triplet R@k over every ground-truth triplet (off-candidate pairs count as misses).
    #[serde(with = "crate::serde_nan")]
    pub triplet_r50_all_gt: f64,
    #[serde(with = "crate::serde_nan")]
    pub triplet_r100_all_gt: f64,
    /// Mean over object classes (with support) of top-1 recall.
    #[serde(with = "crate::serde_nan")]
    pub mean_recall_objects: f64,
    /// Mean over predicates (with support) of thresholded recall.
    #[serde(with = "crate::serde_nan")]
    pub mean_recall_predicates: f64,
    pub per_class_objects: Vec<ClassRecall>,
    pub per_class_predicates: Vec<ClassRecall>,
    /// RE per predicate group of the setting, in [`PredicateGroup::ALL`] order.
    #[serde(default)]
    pub per_group: Vec<GroupRe>,
    pub object_confusions: Vec<Confusion>,
    pub predicate_confusions: Vec<Confusion>,
    pub counts: Counts,
    /// Sufficient statistics per scene, in input order (for bootstrap resampling, see
    /// [`crate::paired_bootstrap`]). Empty in files written before it existed.
    #[serde(default)]
    pub per_scene: Vec<SceneCounts>,
}

fn nan() -> f64 {
    f64::NAN
}

/// Running rank statistics: how many entries, and how many at rank ≤ each tracked k.
#[derive(Debug, Clone)]
struct RankHits {
    ks: Vec<usize>,
    hits: Vec<u64>,
    total: u64,
}

impl RankHits {
    fn new(ks: &[usize]) -> Self {
        RankHits { ks: ks.to_vec(), hits: vec![0; ks.len()], total: 0 }
    }
    fn add(&mut self, rank: usize) {
        self.total += 1;
        for (h, &k) in self.hits.iter_mut().zip(&self.ks) {
            if rank <= k {
                *h += 1;
            }
        }
    }
    fn recall(&self, k: usize) -> f64 {
        let i = self.ks.iter().position(|&x| x == k).expect("tracked k");
        ratio(self.hits[i], self.total)
    }
}

fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 {
        f64::NAN
    } else {
        num as f64 / den as f64
    }
}

/// Lowest index of the maximum (non-empty row).
fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}

/// Values sorted descending (rows are finite, checked by `validate`).
fn sorted_desc(row: &[f32]) -> Vec<f32> {
    let mut v = row.to_vec();
    v.sort_by(|a, b| b.total_cmp(a));
    v
}

/// Number of triplet scores `(ps[a]·po[b])·q[r]` that pass `pass`, counted up to `cap`
/// (the caller only needs to know whether it reaches k). `ps`, `po`, `q` sorted descending;
/// `pass` must be monotone (true for large scores). Rounded multiplication is monotone, so
/// for fixed `(a, r)` the passing `b` form a prefix found by binary search, and once a prefix is
/// empty every smaller `q[r]` (and, at `r = 0`, every smaller `ps[a]`) gives none either.
fn count_scores(ps: &[f32], po: &[f32], q: &[f32], cap: usize, pass: impl Fn(f32) -> bool) -> usize {
    let mut total = 0usize;
    for &pa in ps {
        let mut any_for_a = false;
        for &qr in q {
            let n = po.partition_point(|&pb| pass((pa * pb) * qr));
            if n == 0 {
                break;
            }
            any_for_a = true;
            total += n;
            if total >= cap {
                return total;
            }
        }
        if !any_for_a {
            break;
        }
    }
    total
}

/// Rank of a ground-truth predicate inside a row: `1 + #{r : q_r > q_g}`.
fn rank_strict(row: &[f32], value: f32) -> usize {
    1 + row.iter().filter(|&&x| x > value).count()
}

fn bad(scene: &ScenePrediction, msg: impl Into<String>) -> EvalError {
    EvalError::BadScene { scan_id: scene.scan_id.clone(), msg: msg.into() }
}

/// Ground-truth predicate sets of one scene, keyed by directed pair (self-pairs excluded).
type GtPairs = BTreeMap<(u32, u32), Vec<u32>>;
/// Candidate-edge index of each directed pair.
type EdgeIndex = HashMap<(u32, u32), usize>;

/// Checks every length, index and probability of a scene; returns the ground-truth pairs and
/// the candidate-edge index of each pair.
fn validate(scene: &ScenePrediction, labels: &LabelSet) -> Result<(GtPairs, EdgeIndex, u64)> {
    let mismatch = |msg: String| EvalError::LabelSetMismatch { scan_id: scene.scan_id.clone(), msg };
    if scene.n_classes != labels.n_classes() {
        return Err(mismatch(format!(
            "n_classes = {} but the {} label set has {} classes",
            scene.n_classes,
            labels.setting,
            labels.n_classes()
        )));
    }
    if scene.n_predicates != labels.n_predicates() {
        return Err(mismatch(format!(
            "n_predicates = {} but the {} label set has {} predicates",
            scene.n_predicates,
            labels.setting,
            labels.n_predicates()
        )));
    }
    let (c, r) = (scene.n_classes, scene.n_predicates);
    let n = scene.object_labels.len();
    let e = scene.edges.len();
    if c == 0 || r == 0 {
        return Err(bad(scene, "n_classes and n_predicates must be positive"));
    }
    for (name, got, want) in [
        ("object_probs", scene.object_probs.len(), n * c),
        ("predicate_probs", scene.predicate_probs.len(), e * r),
        ("predicate_targets", scene.predicate_targets.len(), e * r),
    ] {
        if got != want {
            return Err(bad(
                scene,
                format!("{name} has {got} values, expected {want} (N = {n}, E = {e}, C = {c}, R = {r})"),
            ));
        }
    }
    for (i, &l) in scene.object_labels.iter().enumerate() {
        if l < 0 || l as usize >= c {
            return Err(bad(scene, format!("object {i}: label {l} is outside 0..{c}")));
        }
    }
    if let Some(i) = scene.object_probs.iter().position(|p| !p.is_finite()) {
        return Err(bad(scene, format!("object {}: class {}: probability is not finite", i / c, i % c)));
    }
    if let Some(i) = scene.predicate_probs.iter().position(|p| !p.is_finite()) {
        return Err(bad(scene, format!("edge {}: predicate {}: probability is not finite", i / r, i % r)));
    }
    let mut edge_of = HashMap::with_capacity(e);
    for (k, &[s, o]) in scene.edges.iter().enumerate() {
        if s as usize >= n || o as usize >= n || s == o {
            return Err(bad(scene, format!("edge {k}: ({s}, {o}) is out of range or a self-loop (N = {n})")));
        }
        if let Some(prev) = edge_of.insert((s, o), k) {
            return Err(bad(scene, format!("edge {k}: ({s}, {o}) duplicates edge {prev}")));
        }
    }
    let mut pairs = GtPairs::new();
    let mut self_pairs = 0u64;
    for (k, &[s, o, p]) in scene.gt_triplets.iter().enumerate() {
        if s as usize >= n || o as usize >= n || p as usize >= r {
            return Err(bad(scene, format!("gt_triplets[{k}]: ({s}, {o}, {p}) is out of range (N = {n}, R = {r})")));
        }
        if s == o {
            self_pairs += 1;
            continue;
        }
        pairs.entry((s, o)).or_default().push(p);
    }
    for set in pairs.values_mut() {
        set.sort_unstable();
        set.dedup();
    }
    // The multi-hot targets of a candidate edge must say what gt_triplets says for that pair:
    // both come from the same annotation, and a disagreement would make RE and the 3DSSG
    // numbers describe different ground truths.
    for (k, &[s, o]) in scene.edges.iter().enumerate() {
        let from_targets: Vec<u32> =
            (0..r as u32).filter(|&j| scene.predicate_targets[k * r + j as usize] >= 0.5).collect();
        let from_triplets = pairs.get(&(s, o)).map(|v| v.as_slice()).unwrap_or(&[]);
        if from_targets != from_triplets {
            return Err(bad(
                scene,
                format!(
                "edge {k} ({s}, {o}): predicate_targets {from_targets:?} disagree with gt_triplets {from_triplets:?}"
            ),
            ));
        }
    }
    Ok((pairs, edge_of, self_pairs))
}

/// Accumulators over all scenes.
struct Acc {
    obj: RankHits,
    pred_all: RankHits,
    pred_gt: RankHits,
    trip_all: RankHits,
    trip_gt: RankHits,
    trip_all_gt: RankHits,
    obj_support: Vec<u64>,
    obj_hits: Vec<u64>,
    pred_support: Vec<u64>,
    pred_hits: Vec<u64>,
    obj_confusion: BTreeMap<(usize, usize), u64>,
    /// `(gt, predicted)` with `None` = none.
    pred_confusion: BTreeMap<(Option<usize>, Option<usize>), u64>,
    /// Ground-truth entries per predicate on candidate edges (confusion denominators).
    pred_support_candidates: Vec<u64>,
    counts: Counts,
    /// The setting's predicate groups with their output indices.
    groups: Vec<(PredicateGroup, Vec<u32>)>,
    per_scene: Vec<SceneCounts>,
}

impl Acc {
    /// Empty accumulators of a label set's metrics (its predicate groups), for `n_scenes` scenes.
    fn new(labels: &LabelSet, n_scenes: usize) -> Acc {
        let (c, r) = (labels.n_classes(), labels.n_predicates());
        Acc {
            obj: RankHits::new(&[1, 5, 10]),
            pred_all: RankHits::new(&[1, 3, 5]),
            pred_gt: RankHits::new(&[1, 3, 5]),
            trip_all: RankHits::new(&[50, 100]),
            trip_gt: RankHits::new(&[50, 100]),
            trip_all_gt: RankHits::new(&[50, 100]),
            obj_support: vec![0; c],
            obj_hits: vec![0; c],
            pred_support: vec![0; r],
            pred_hits: vec![0; r],
            obj_confusion: BTreeMap::new(),
            pred_confusion: BTreeMap::new(),
            pred_support_candidates: vec![0; r],
            counts: Counts::default(),
            groups: PredicateGroup::present(labels),
            per_scene: Vec::with_capacity(n_scenes),
        }
    }
}

/// Evaluates predictions of whole scans with the metrics described in the module docs.
///
/// Errors when a scene's arrays are inconsistent (lengths, indices, non-finite probabilities,
/// targets that disagree with `gt_triplets`) or do not match `labels`.
pub fn evaluate(scenes: &[ScenePrediction], labels: &LabelSet, cfg: &EvalConfig) -> Result<Metrics> {
    let k = cfg.triplet_top_k.max(1);
    let mut acc = Acc::new(labels, scenes.len());
    for scene in scenes {
        let (pairs, edge_of, self_pairs) = validate(scene, labels)?;
        accumulate_scene(scene, &pairs, &edge_of, cfg, k, &mut acc);
        acc.counts.self_pair_triplets_ignored += self_pairs;
    }
    Ok(finish(acc, labels, cfg))
}

fn accumulate_scene(
    scene: &ScenePrediction,
    pairs: &GtPairs,
    edge_of: &EdgeIndex,
    cfg: &EvalConfig,
    k: usize,
    acc: &mut Acc,
) {
    let (c, r) = (scene.n_classes, scene.n_predicates);
    let n = scene.object_labels.len();
    let obj_row = |i: usize| &scene.object_probs[i * c..(i + 1) * c];
    let pred_row = |e: usize| &scene.predicate_probs[e * r..(e + 1) * r];
    let gt = |i: usize| scene.object_labels[i] as usize;

    let mut sc = SceneCounts {
        scan_id: scene.scan_id.clone(),
        groups: acc.groups.iter().map(|(g, _)| (*g, HitCount::default())).collect(),
        ..SceneCounts::default()
    };

    // Objects.
    let mut predicted = Vec::with_capacity(n);
    let mut by_class: BTreeMap<usize, ClassObjectCounts> = BTreeMap::new();
    for i in 0..n {
        let row = obj_row(i);
        let g = gt(i);
        let rank = rank_strict(row, row[g]);
        acc.obj.add(rank);
        sc.obj_at_1.add(rank <= 1);
        sc.obj_at_5.add(rank <= 5);
        let class = by_class.entry(g).or_insert(ClassObjectCounts { class: g as u32, ..Default::default() });
        class.obj_at_1.add(rank <= 1);
        class.obj_at_5.add(rank <= 5);
        let a = argmax(row);
        predicted.push(a);
        acc.obj_support[g] += 1;
        if a == g {
            acc.obj_hits[g] += 1;
        } else {
            *acc.obj_confusion.entry((g, a)).or_default() += 1;
        }
    }
    sc.objects_by_class = by_class.into_values().collect();
    let sorted_obj: Vec<Vec<f32>> = (0..n).map(|i| sorted_desc(obj_row(i))).collect();

    // RE / RE_single, RE per group, triplet recall and per-predicate recall over ground-truth
    // pairs.
    for (&(s, o), set) in pairs {
        acc.counts.gt_pairs += 1;
        acc.counts.gt_triplets += set.len() as u64;
        for &g in set {
            acc.pred_support[g as usize] += 1;
        }
        let classes_ok = predicted[s as usize] == gt(s as usize) && predicted[o as usize] == gt(o as usize);
        // The predicted set of the pair's candidate edge; a missing edge predicts nothing and
        // misses every metric.
        let edge = edge_of.get(&(s, o)).map(|&e| {
            let q = pred_row(e);
            (q, (0..r as u32).filter(|&j| q[j as usize] >= cfg.threshold).collect::<Vec<u32>>())
        });
        for ((_, members), (_, count)) in acc.groups.iter().zip(sc.groups.iter_mut()) {
            let in_group = |p: &&u32| members.binary_search(p).is_ok();
            let gt_in: Vec<u32> = set.iter().filter(in_group).copied().collect();
            if gt_in.is_empty() {
                continue;
            }
            count.add(classes_ok && edge.as_ref().is_some_and(|(_, ps)| ps.iter().filter(in_group).eq(gt_in.iter())));
        }
        let Some((q, predicted_set)) = edge else {
            acc.counts.gt_pairs_missing += 1;
            for _ in set {
                acc.trip_all_gt.add(k + 1);
                sc.triplet_recall.add(false);
            }
            sc.re.add(false);
            sc.re_single.add(false);
            continue;
        };
        for &g in set {
            let passes = q[g as usize] >= cfg.threshold;
            if passes {
                acc.pred_hits[g as usize] += 1;
            }
            sc.triplet_recall.add(classes_ok && passes);
        }
        sc.re.add(classes_ok && predicted_set == *set);
        sc.re_single.add(classes_ok && predicted_set.iter().any(|p| set.binary_search(p).is_ok()));
    }

    // 3DSSG protocol over the candidate edges.
    for (e, &[s, o]) in scene.edges.iter().enumerate() {
        acc.counts.candidate_edges += 1;
        let q = pred_row(e);
        let q_sorted = sorted_desc(q);
        let (ps, po) = (&sorted_obj[s as usize], &sorted_obj[o as usize]);
        let top = argmax(q);
        let top_pred = (q[top] >= cfg.threshold).then_some(top);
        match pairs.get(&(s, o)) {
            None => {
                acc.counts.none_edges += 1;
                let pred_rank = 1 + q.iter().filter(|&&x| x >= cfg.none_threshold).count();
                acc.pred_all.add(pred_rank);
                let above = count_scores(ps, po, &q_sorted, k, |t| t >= cfg.none_threshold);
                acc.trip_all.add(if above >= k { k + 1 } else { above + 1 });
                if let Some(p) = top_pred {
                    *acc.pred_confusion.entry((None, Some(p))).or_default() += 1;
                }
            }
            Some(set) => {
                let (gs, go) = (gt(s as usize), gt(o as usize));
                let (vs, vo) = (obj_row(s as usize)[gs], obj_row(o as usize)[go]);
                for &g in set {
                    let g = g as usize;
                    acc.counts.gt_triplets_on_candidates += 1;
                    acc.pred_support_candidates[g] += 1;
                    let pred_rank = rank_strict(q, q[g]);
                    acc.pred_all.add(pred_rank);
                    acc.pred_gt.add(pred_rank);
                    // Same multiplication order as the scores, so the value is one of them.
                    let v = (vs * vo) * q[g];
                    let greater = count_scores(ps, po, &q_sorted, k, |t| t > v);
                    let trip_rank = if greater >= k { k + 1 } else { greater + 1 };
                    acc.trip_all.add(trip_rank);
                    acc.trip_gt.add(trip_rank);
                    acc.trip_all_gt.add(trip_rank);
                    let hit = top_pred.is_some_and(|p| set.binary_search(&(p as u32)).is_ok());
                    if !hit {
                        *acc.pred_confusion.entry((Some(g), top_pred)).or_default() += 1;
                    }
                }
            }
        }
    }
    acc.counts.scenes += 1;
    acc.counts.objects += n as u64;
    acc.per_scene.push(sc);
}

fn finish(acc: Acc, labels: &LabelSet, cfg: &EvalConfig) -> Metrics {
    let per_class = |support: &[u64], hits: &[u64], name: &dyn Fn(usize) -> String| -> Vec<ClassRecall> {
        support
            .iter()
            .zip(hits)
            .enumerate()
            .map(|(i, (&s, &h))| ClassRecall { index: i, name: name(i), support: s, hits: h, recall: ratio(h, s) })
            .collect()
    };
    let per_class_objects = per_class(&acc.obj_support, &acc.obj_hits, &|i| labels.classes[i].clone());
    let per_class_predicates = per_class(&acc.pred_support, &acc.pred_hits, &|i| labels.predicate_name(i).to_string());
    let mean_recall = |v: &[ClassRecall]| {
        let defined: Vec<f64> = v.iter().filter(|c| c.support > 0).map(|c| c.recall).collect();
        if defined.is_empty() {
            f64::NAN
        } else {
            defined.iter().sum::<f64>() / defined.len() as f64
        }
    };

    let mut object_confusions: Vec<(usize, usize, u64)> =
        acc.obj_confusion.iter().map(|(&(g, p), &n)| (g, p, n)).collect();
    // BTreeMap iteration is already in (gt, predicted) order; a stable sort by count keeps it.
    object_confusions.sort_by_key(|c| std::cmp::Reverse(c.2));
    let object_confusions = object_confusions
        .into_iter()
        .take(cfg.top_confusions)
        .map(|(g, p, n)| Confusion {
            gt: labels.classes[g].clone(),
            predicted: labels.classes[p].clone(),
            count: n,
            fraction: ratio(n, acc.obj_support[g]),
        })
        .collect();
    let pred_name = |p: Option<usize>| p.map_or("none".to_string(), |p| labels.predicate_name(p).to_string());
    let mut predicate_confusions: Vec<(Option<usize>, Option<usize>, u64)> =
        acc.pred_confusion.iter().map(|(&(g, p), &n)| (g, p, n)).collect();
    predicate_confusions.sort_by_key(|c| std::cmp::Reverse(c.2));
    let predicate_confusions = predicate_confusions
        .into_iter()
        .take(cfg.top_confusions)
        .map(|(g, p, n)| Confusion {
            gt: pred_name(g),
            predicted: pred_name(p),
            count: n,
            fraction: ratio(n, g.map_or(acc.counts.none_edges, |g| acc.pred_support_candidates[g])),
        })
        .collect();

    let per_group = acc
        .groups
        .iter()
        .map(|(group, members)| {
            let HitCount { hits, total } = RatioMetric::GroupRe(*group).total(&acc.per_scene);
            GroupRe {
                group: *group,
                predicates: members.iter().map(|&k| labels.predicate_name(k as usize).to_string()).collect(),
                gt_pairs: total,
                hits,
                re: ratio(hits, total),
            }
        })
        .collect();
    let obj_at_1 = acc.obj.recall(1);
    let obj_at_5 = acc.obj.recall(5);
    Metrics {
        setting: labels.setting,
        config: *cfg,
        obj_at_1,
        obj_at_5,
        re: RatioMetric::Re.value(&acc.per_scene),
        re_single: RatioMetric::ReSingle.value(&acc.per_scene),
        triplet_recall: RatioMetric::TripletRecall.value(&acc.per_scene),
        obj_r1: obj_at_1,
        obj_r5: obj_at_5,
        obj_r10: acc.obj.recall(10),
        pred_r1: acc.pred_all.recall(1),
        pred_r3: acc.pred_all.recall(3),
        pred_r5: acc.pred_all.recall(5),
        pred_r1_no_none: acc.pred_gt.recall(1),
        pred_r3_no_none: acc.pred_gt.recall(3),
        pred_r5_no_none: acc.pred_gt.recall(5),
        triplet_r50: acc.trip_all.recall(50),
        triplet_r100: acc.trip_all.recall(100),
        triplet_r50_no_none: acc.trip_gt.recall(50),
        triplet_r100_no_none: acc.trip_gt.recall(100),
        triplet_r50_all_gt: acc.trip_all_gt.recall(50),
        triplet_r100_all_gt: acc.trip_all_gt.recall(100),
        mean_recall_objects: mean_recall(&per_class_objects),
        mean_recall_predicates: mean_recall(&per_class_predicates),
        per_class_objects,
        per_class_predicates,
        per_group,
        object_confusions,
        predicate_confusions,
        counts: acc.counts,
        per_scene: acc.per_scene,
    }
}

impl Metrics {
    /// Every scalar metric as `(name, value)`, in a fixed order (the rows of [`Self::write_csv`];
    /// also handy as columns of a training log).
    pub fn scalars(&self) -> Vec<(&'static str, f64)> {
        let c = &self.counts;
        vec![
            ("obj_at_1", self.obj_at_1),
            ("obj_at_5", self.obj_at_5),
            ("re", self.re),
            ("re_single", self.re_single),
            ("obj_r1", self.obj_r1),
            ("obj_r5", self.obj_r5),
            ("obj_r10", self.obj_r10),
            ("pred_r1", self.pred_r1),
            ("pred_r3", self.pred_r3),
            ("pred_r5", self.pred_r5),
            ("pred_r1_no_none", self.pred_r1_no_none),
            ("pred_r3_no_none", self.pred_r3_no_none),
            ("pred_r5_no_none", self.pred_r5_no_none),
            ("triplet_r50", self.triplet_r50),
            ("triplet_r100", self.triplet_r100),
            ("triplet_r50_no_none", self.triplet_r50_no_none),
            ("triplet_r100_no_none", self.triplet_r100_no_none),
            ("triplet_r50_all_gt", self.triplet_r50_all_gt),
            ("triplet_r100_all_gt", self.triplet_r100_all_gt),
            ("mean_recall_objects", self.mean_recall_objects),
            ("mean_recall_predicates", self.mean_recall_predicates),
            ("count_scenes", c.scenes as f64),
            ("count_objects", c.objects as f64),
            ("count_candidate_edges", c.candidate_edges as f64),
            ("count_none_edges", c.none_edges as f64),
            ("count_gt_pairs", c.gt_pairs as f64),
            ("count_gt_pairs_missing", c.gt_pairs_missing as f64),
            ("count_gt_triplets", c.gt_triplets as f64),
            ("count_gt_triplets_on_candidates", c.gt_triplets_on_candidates as f64),
            ("count_self_pair_triplets_ignored", c.self_pair_triplets_ignored as f64),
        ]
    }

    /// Writes every field as pretty JSON (atomically).
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let text = serde_json::to_string_pretty(self)
            .map_err(|source| EvalError::Json { path: path.to_path_buf(), source })?;
        Ok(write_atomic(path, format!("{text}\n").as_bytes())?)
    }

    /// Reads a file written by [`Self::write_json`].
    pub fn read_json(path: impl AsRef<Path>) -> Result<Metrics> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| EvalError::Io { path: path.to_path_buf(), source })?;
        serde_json::from_str(&text).map_err(|source| EvalError::Json { path: path.to_path_buf(), source })
    }

    /// Writes `metric,value` rows of [`Self::scalars`] (undefined values as an empty field).
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut rows = vec![["metric".to_string(), "value".to_string()]];
        rows.extend(self.scalars().into_iter().map(|(k, v)| [k.to_string(), fmt_value(v)]));
        write_csv_rows(path, &rows)
    }

    /// Writes per-class recall: `kind,index,name,support,hits,recall` with kind `object` or
    /// `predicate`.
    pub fn write_per_class_csv(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut rows = vec![["kind", "index", "name", "support", "hits", "recall"].map(String::from)];
        for (kind, list) in [("object", &self.per_class_objects), ("predicate", &self.per_class_predicates)] {
            for cr in list {
                rows.push([
                    kind.to_string(),
                    cr.index.to_string(),
                    cr.name.clone(),
                    cr.support.to_string(),
                    cr.hits.to_string(),
                    fmt_value(cr.recall),
                ]);
            }
        }
        write_csv_rows(path, &rows)
    }
}

fn fmt_value(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

fn write_csv_rows<const W: usize>(path: &Path, rows: &[[String; W]]) -> Result<()> {
    let csv_err = |source| EvalError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_writer(Vec::new());
    for row in rows {
        w.write_record(row).map_err(csv_err)?;
    }
    let bytes = w.into_inner().map_err(|e| csv_err(e.into_error().into()))?;
    Ok(write_atomic(path, &bytes)?)
}

#[cfg(test)]
mod tests;
