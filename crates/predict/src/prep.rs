//! Preprocessing of a segmented point cloud into a [`SceneSample`], assembled from per-object
//! and per-edge parts that can be cached across the frames of an online sweep.
//!
//! Same conventions as the training preprocessing `ksgn_pointcloud::prep::sample_from_points`
//! (and its geometry helpers are reused): nodes = instances ≠ 0 in increasing id order; P object
//! points uniformly without replacement (with replacement only below P), 11-d context of the raw
//! sampled xyz, then centred and scaled to the unit sphere, rgb in [−1, 1]; candidate edges by
//! the configured [`EdgeRule`] over all points of both objects, both directions; union cloud =
//! every scan point inside the union of the two AABBs (inclusive, no padding), mask 1 subject /
//! 2 object / 0 other, Pu points with replacement, xyz zero-mean; edge descriptor subject − object.
//! Node labels are −1 (unknown), as `sample_from_points` without semseg.
//!
//! **The one difference, and why.** `sample_from_points` draws every choice of a scan from one
//! generator seeded by `(seed, scan id)`, so adding an object changes the samples of every later
//! object. Here every random choice is seeded from `(seed, instance id)` for an object and
//! `(seed, subject id, object id)` for an edge, and points are put in a canonical order (sorted by
//! coordinates) before sampling. An object part then depends only on the object's point *set*
//! (cache key: an order-independent hash of its points), and an edge part only on the point sets
//! of the objects whose boxes meet the union box (its key: the subject, the object and the hashes
//! of those groups). So a cached part is bit-identical to a fresh one, and an online sweep ends
//! with exactly the sample of a one-shot run on the full scan. The sampled distributions are the
//! same as in training.

use crate::error::{PredictError, Result};
use ksgn_pointcloud::geometry::{context_vector, edge_descriptor, Aabb, PointGrid};
pub use ksgn_pointcloud::prep::EdgeRule;
use ksgn_vocab::{LabelSet, SceneSample, CONTEXT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::sync::Arc;

/// What to do with an object that has fewer than `min_points_per_object` points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TooFewPoints {
    /// Fail with [`PredictError::TooFewPoints`] (one-shot prediction: the input is wrong).
    Error,
    /// Leave the object out (online mode: the object has barely been seen yet).
    Skip,
}

/// Preprocessing settings; must match what the model was trained with.
#[derive(Debug, Clone, PartialEq)]
pub struct PrepConfig {
    /// P.
    pub points_per_object: usize,
    /// Pu.
    pub points_per_union: usize,
    /// Channels C = 6 (xyz + rgb in [−1, 1]) when true and the cloud has colours, else 3.
    pub use_rgb: bool,
    /// Candidate-edge rule (as in training; default: closest points within 0.5 m).
    pub edge_rule: EdgeRule,
    pub min_points_per_object: usize,
    pub too_few_points: TooFewPoints,
    /// Seeds every sampling choice (see the module docs).
    pub seed: u64,
}

impl Default for PrepConfig {
    fn default() -> Self {
        PrepConfig {
            points_per_object: 128,
            points_per_union: 256,
            use_rgb: false,
            edge_rule: EdgeRule::default(),
            min_points_per_object: 8,
            too_few_points: TooFewPoints::Error,
            seed: 0,
        }
    }
}

impl PrepConfig {
    /// The prediction-time counterpart of a training preprocessing config (same P, Pu, channels,
    /// edge rule, minimum object size and seed).
    pub fn from_training(pc: &ksgn_pointcloud::prep::PrepConfig) -> PrepConfig {
        PrepConfig {
            points_per_object: pc.points_per_object,
            points_per_union: pc.points_per_union,
            use_rgb: pc.use_rgb,
            edge_rule: pc.edge_rule,
            min_points_per_object: pc.min_object_points,
            too_few_points: TooFewPoints::Error,
            seed: pc.seed,
        }
    }
}

/// A segmented scan in memory: M points with an instance id each (0 = unlabelled, never a node).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScanPoints {
    pub scan_id: String,
    /// `[M]` xyz.
    pub positions: Vec<[f32; 3]>,
    /// `[M]` rgb, if known.
    pub colors: Option<Vec<[u8; 3]>>,
    /// `[M]` instance ids.
    pub instances: Vec<u32>,
}

/// Geometry of one object, from all of its points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectGeometry {
    pub id: u32,
    pub n_points: usize,
    pub centroid: [f32; 3],
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// The cached sample part of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPart {
    pub geometry: ObjectGeometry,
    /// `[C, P]` normalised sampled points.
    pub points: Vec<f32>,
    /// `[11]` context of the sampled raw points.
    pub context: [f32; CONTEXT_DIM],
}

/// The cached sample part of one candidate edge.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgePart {
    /// `[C + 1, Pu]`.
    pub union_points: Vec<f32>,
    /// `[11]`.
    pub union_context: [f32; CONTEXT_DIM],
}

type Hash = [u8; 32];
type ObjHash = [u64; 3];

/// Cache of object and edge parts between frames. Only the parts used by the latest frame are
/// kept, so memory stays bounded by one frame's worth.
#[derive(Debug, Default)]
pub struct PrepCache {
    objects: HashMap<(u32, ObjHash), Arc<ObjectPart>>,
    edges: HashMap<Hash, Arc<EdgePart>>,
    /// Edge-rule decision per unordered pair of point sets.
    pairs: HashMap<(u32, ObjHash, u32, ObjHash), bool>,
    /// Channels and sizes the cache was filled with (a change clears it).
    shape: Option<(usize, usize, usize)>,
}

/// How much of a frame's preprocessing came from the cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReuseStats {
    pub objects_total: usize,
    pub objects_reused: usize,
    pub edges_total: usize,
    pub edges_reused: usize,
    /// Objects left out for having too few points ([`TooFewPoints::Skip`]).
    pub objects_skipped: usize,
}

/// A prepared scene: the model input plus the geometry of its nodes.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub sample: SceneSample,
    /// `[N]` in node order.
    pub geometry: Vec<ObjectGeometry>,
    pub stats: ReuseStats,
}

fn mix_seed(parts: &[u64]) -> u64 {
    // SplitMix64 over the parts: well-spread seeds for neighbouring ids.
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &p in parts {
        let mut z = h ^ p.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h = z ^ (z >> 31);
    }
    h
}

fn rgb_channel(c: u8) -> f32 {
    c as f32 / 255.0 * 2.0 - 1.0
}

/// Indices of `k` samples of `0..n`: without replacement when `n ≥ k`, else with replacement.
fn sample_indices(n: usize, k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    if n >= k {
        rand::seq::index::sample(rng, n, k).into_vec()
    } else {
        (0..k).map(|_| rng.gen_range(0..n)).collect()
    }
}

/// Canonical sort key of a point, so that sampling depends on the point *set* of an object and
/// not on the order in which a scanner delivered the points.
fn point_key(scan: &ScanPoints, i: usize) -> (u32, u32, u32, [u8; 3]) {
    let p = scan.positions[i];
    (
        p[0].to_bits(),
        p[1].to_bits(),
        p[2].to_bits(),
        scan.colors.as_ref().map_or([0; 3], |c| c[i]),
    )
}

/// Order-independent hash of a point multiset: two independent 64-bit sums of per-point hashes
/// and the count (O(M), no sort, so unchanged objects cost one pass per frame).
fn hash_points(idx: &[usize], scan: &ScanPoints, with_rgb: bool) -> ObjHash {
    let (mut a, mut b) = (0u64, 0u64);
    for &i in idx {
        let (x, y, z, c) = point_key(scan, i);
        let c = if with_rgb {
            u32::from_le_bytes([c[0], c[1], c[2], 0])
        } else {
            0
        };
        let h = mix_seed(&[x as u64 | (y as u64) << 32, z as u64 | (c as u64) << 32]);
        a = a.wrapping_add(h);
        b = b.wrapping_add(mix_seed(&[h, 0xA5A5]));
    }
    [a, b, idx.len() as u64]
}

fn object_part(
    id: u32,
    idx: &[usize],
    scan: &ScanPoints,
    cfg: &PrepConfig,
    channels: usize,
) -> ObjectPart {
    let pts = |i: usize| scan.positions[i];
    let n = idx.len();
    let mut idx = idx.to_vec();
    idx.sort_by_key(|&i| point_key(scan, i));
    let (mut sum, mut lo, mut hi) = ([0f64; 3], [f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for &i in &idx {
        for k in 0..3 {
            sum[k] += pts(i)[k] as f64;
            lo[k] = lo[k].min(pts(i)[k]);
            hi[k] = hi[k].max(pts(i)[k]);
        }
    }
    let centroid = sum.map(|s| (s / n as f64) as f32);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[cfg.seed, 1, id as u64]));
    let p = cfg.points_per_object;
    let chosen: Vec<usize> = sample_indices(n, p, &mut rng)
        .into_iter()
        .map(|j| idx[j])
        .collect();
    let context = context_vector(chosen.iter().map(|&i| pts(i)));
    // Centre on the context mean and scale to the unit sphere, in f32 as the training prep.
    let mean = [context[0], context[1], context[2]];
    let radius = chosen
        .iter()
        .map(|&i| {
            ((pts(i)[0] - mean[0]).powi(2)
                + (pts(i)[1] - mean[1]).powi(2)
                + (pts(i)[2] - mean[2]).powi(2))
            .sqrt()
        })
        .fold(0f32, f32::max);
    let scale = if radius > 0.0 { 1.0 / radius } else { 1.0 };
    let mut points = vec![0f32; channels * p];
    for (j, &i) in chosen.iter().enumerate() {
        for k in 0..3 {
            points[k * p + j] = (pts(i)[k] - mean[k]) * scale;
        }
        if channels == 6 {
            let c = scan.colors.as_ref().expect("channels 6 only with colours")[i];
            for k in 0..3 {
                points[(3 + k) * p + j] = rgb_channel(c[k]);
            }
        }
    }
    ObjectPart {
        geometry: ObjectGeometry {
            id,
            n_points: n,
            centroid,
            min: lo,
            max: hi,
        },
        points,
        context,
    }
}

/// Union part of edge (s, o); `nearby` are (instance id, point indices) of every group whose box
/// meets the union box.
fn edge_part(
    s: &ObjectGeometry,
    o: &ObjectGeometry,
    nearby: &[(u32, &[usize])],
    scan: &ScanPoints,
    cfg: &PrepConfig,
    channels: usize,
) -> EdgePart {
    let b = Aabb {
        min: s.min,
        max: s.max,
    }
    .union(&Aabb {
        min: o.min,
        max: o.max,
    });
    let mut inside: Vec<(usize, f32)> = Vec::new();
    for &(id, idx) in nearby {
        let mask = if id == s.id {
            1.0
        } else if id == o.id {
            2.0
        } else {
            0.0
        };
        inside.extend(
            idx.iter()
                .filter(|&&i| b.contains(scan.positions[i]))
                .map(|&i| (i, mask)),
        );
    }
    // Canonical order (see the module docs); the subject's and object's own points are always
    // inside, so `inside` is never empty.
    inside.sort_by(|x, y| {
        point_key(scan, x.0)
            .cmp(&point_key(scan, y.0))
            .then(x.1.total_cmp(&y.1))
    });
    let pu = cfg.points_per_union;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[cfg.seed, 2, s.id as u64, o.id as u64]));
    let chosen: Vec<(usize, f32)> = (0..pu)
        .map(|_| inside[rng.gen_range(0..inside.len())])
        .collect();
    let union_context = context_vector(chosen.iter().map(|&(i, _)| scan.positions[i]));
    let mut union_points = vec![0f32; (channels + 1) * pu];
    for (j, &(i, mask)) in chosen.iter().enumerate() {
        for k in 0..3 {
            union_points[k * pu + j] = scan.positions[i][k] - union_context[k];
        }
        if channels == 6 {
            let c = scan.colors.as_ref().expect("channels 6 only with colours")[i];
            for k in 0..3 {
                union_points[(3 + k) * pu + j] = rgb_channel(c[k]);
            }
        }
        union_points[channels * pu + j] = mask;
    }
    EdgePart {
        union_points,
        union_context,
    }
}

fn boxes_meet(a_lo: &[f32; 3], a_hi: &[f32; 3], b_lo: &[f32; 3], b_hi: &[f32; 3]) -> bool {
    (0..3).all(|k| a_lo[k] <= b_hi[k] && b_lo[k] <= a_hi[k])
}

/// Preprocesses a scan into a [`SceneSample`] (labels −1 and targets zero: nothing is known), reusing
/// and refilling `cache` when given.
pub fn prepare(
    scan: &ScanPoints,
    cfg: &PrepConfig,
    labels: &LabelSet,
    cache: Option<&mut PrepCache>,
) -> Result<Prepared> {
    let sample_err = |msg: String| PredictError::Sample {
        scan: scan.scan_id.clone(),
        msg,
    };
    let m = scan.positions.len();
    if scan.instances.len() != m || scan.colors.as_ref().is_some_and(|c| c.len() != m) {
        return Err(sample_err(format!(
            "{m} positions but {} instance ids / colours",
            scan.instances.len()
        )));
    }
    if cfg.points_per_object == 0 || cfg.points_per_union == 0 || cfg.min_points_per_object == 0 {
        return Err(sample_err(
            "points_per_object, points_per_union and min_points_per_object must be > 0".into(),
        ));
    }
    if cfg.use_rgb && scan.colors.is_none() {
        return Err(sample_err(
            "the model uses rgb (6 point channels) but the scan has no red/green/blue".into(),
        ));
    }
    let channels = if cfg.use_rgb { 6 } else { 3 };
    let mut local = PrepCache::default();
    let cache = cache.unwrap_or(&mut local);
    let shape = (channels, cfg.points_per_object, cfg.points_per_union);
    if cache.shape != Some(shape) {
        *cache = PrepCache {
            shape: Some(shape),
            ..Default::default()
        };
    }
    // Group point indices by instance (ascending id; instance 0 = unlabelled scene points).
    let mut groups: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, &id) in scan.instances.iter().enumerate() {
        groups.entry(id).or_default().push(i);
    }
    let mut stats = ReuseStats::default();
    let mut hashes: HashMap<u32, ObjHash> = HashMap::new();
    let mut parts: Vec<Arc<ObjectPart>> = Vec::new();
    let mut new_objects = HashMap::new();
    for (&id, idx) in &groups {
        let h = hash_points(idx, scan, channels == 6);
        hashes.insert(id, h);
        if id == 0 {
            continue;
        }
        if idx.len() < cfg.min_points_per_object {
            match cfg.too_few_points {
                TooFewPoints::Error => {
                    return Err(PredictError::TooFewPoints {
                        scan: scan.scan_id.clone(),
                        object_id: id,
                        n_points: idx.len(),
                        min_points: cfg.min_points_per_object,
                    })
                }
                TooFewPoints::Skip => {
                    stats.objects_skipped += 1;
                    continue;
                }
            }
        }
        let part = match cache.objects.get(&(id, h)) {
            Some(p) => {
                stats.objects_reused += 1;
                p.clone()
            }
            None => Arc::new(object_part(id, idx, scan, cfg, channels)),
        };
        new_objects.insert((id, h), part.clone());
        parts.push(part);
    }
    stats.objects_total = parts.len();
    if parts.is_empty() {
        return Err(PredictError::NoObjects {
            scan: scan.scan_id.clone(),
        });
    }
    // Boxes of every group (including unlabelled points and skipped objects: they are scene
    // points of the unions).
    let group_boxes: Vec<(u32, [f32; 3], [f32; 3], &[usize])> = groups
        .iter()
        .map(|(&id, idx)| {
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for &i in idx {
                for k in 0..3 {
                    lo[k] = lo[k].min(scan.positions[i][k]);
                    hi[k] = hi[k].max(scan.positions[i][k]);
                }
            }
            (id, lo, hi, idx.as_slice())
        })
        .collect();
    let n = parts.len();
    // Candidate pairs (a < b) by the edge rule; the decision is cached per pair of point sets.
    let mut pair_ok = vec![false; n * n];
    let mut new_pairs = HashMap::new();
    let mut grids: Vec<Option<PointGrid>> = (0..n).map(|_| None).collect();
    for a in 0..n {
        for b in a + 1..n {
            let (ga, gb) = (&parts[a].geometry, &parts[b].geometry);
            let key = (ga.id, hashes[&ga.id], gb.id, hashes[&gb.id]);
            let ok = match cache.pairs.get(&key) {
                Some(&ok) => ok,
                None => {
                    let (ba, bb) = (
                        Aabb {
                            min: ga.min,
                            max: ga.max,
                        },
                        Aabb {
                            min: gb.min,
                            max: gb.max,
                        },
                    );
                    match cfg.edge_rule {
                        EdgeRule::BBoxOverlap { margin_m } => ba.grown_overlap(&bb, margin_m),
                        EdgeRule::Distance { max_m } => {
                            // The largest per-axis gap is a lower bound of the point distance.
                            ba.gap(&bb) < max_m && {
                                let (small, big) = if ga.n_points <= gb.n_points {
                                    (a, b)
                                } else {
                                    (b, a)
                                };
                                let pts = |k: usize| {
                                    groups[&parts[k].geometry.id]
                                        .iter()
                                        .map(|&i| scan.positions[i])
                                };
                                let grid = grids[big]
                                    .get_or_insert_with(|| PointGrid::new(pts(big), max_m));
                                grid.any_closer_than_cell(&pts(small).collect::<Vec<_>>())
                            }
                        }
                    }
                }
            };
            new_pairs.insert(key, ok);
            pair_ok[a * n + b] = ok;
            pair_ok[b * n + a] = ok;
        }
    }
    let mut edges = Vec::new();
    let mut edge_parts = Vec::new();
    let mut new_edges = HashMap::new();
    for a in 0..n {
        for b in 0..n {
            if a == b || !pair_ok[a * n + b] {
                continue;
            }
            let (ga, gb) = (&parts[a].geometry, &parts[b].geometry);
            let ub = Aabb {
                min: ga.min,
                max: ga.max,
            }
            .union(&Aabb {
                min: gb.min,
                max: gb.max,
            });
            let nearby: Vec<(u32, &[usize])> = group_boxes
                .iter()
                .filter(|g| boxes_meet(&g.1, &g.2, &ub.min, &ub.max))
                .map(|g| (g.0, g.3))
                .collect();
            let mut key = Sha256::new();
            key.update(ga.id.to_le_bytes());
            key.update(gb.id.to_le_bytes());
            for (id, _) in &nearby {
                key.update(id.to_le_bytes());
                for w in hashes[id] {
                    key.update(w.to_le_bytes());
                }
            }
            let key: Hash = key.finalize().into();
            let part = match cache.edges.get(&key) {
                Some(p) => {
                    stats.edges_reused += 1;
                    p.clone()
                }
                None => Arc::new(edge_part(ga, gb, &nearby, scan, cfg, channels)),
            };
            new_edges.insert(key, part.clone());
            edges.push([a as u32, b as u32]);
            edge_parts.push(part);
        }
    }
    stats.edges_total = edges.len();
    cache.objects = new_objects;
    cache.edges = new_edges;
    cache.pairs = new_pairs;
    let r_out = labels.n_predicates();
    let sample = SceneSample {
        scan_id: scan.scan_id.clone(),
        object_ids: parts.iter().map(|p| p.geometry.id).collect(),
        channels,
        points_per_object: cfg.points_per_object,
        points_per_union: cfg.points_per_union,
        object_points: parts
            .iter()
            .flat_map(|p| p.points.iter().copied())
            .collect(),
        object_context: parts.iter().flat_map(|p| p.context).collect(),
        union_points: edge_parts
            .iter()
            .flat_map(|e| e.union_points.iter().copied())
            .collect(),
        union_context: edge_parts.iter().flat_map(|e| e.union_context).collect(),
        edge_descriptor: edges
            .iter()
            .flat_map(|[a, b]| {
                edge_descriptor(&parts[*a as usize].context, &parts[*b as usize].context)
            })
            .collect(),
        edges,
        object_labels: vec![-1; n],
        predicate_targets: vec![0.0; stats.edges_total * r_out],
        n_predicates: r_out,
        gt_triplets: Vec::new(),
    };
    sample.check_shapes().map_err(sample_err)?;
    Ok(Prepared {
        geometry: parts.iter().map(|p| p.geometry).collect(),
        sample,
        stats,
    })
}
