//! Preprocessing of a segmented point cloud into a [`SceneSample`] for prediction, from the
//! per-object and per-edge parts of `ksgn_pointcloud::parts` (the very functions the training
//! preprocessing uses, with the same [`PrepConfig`]), with those parts cached across the frames
//! of an online sweep.
//!
//! Nodes are the instances ≠ 0 in increasing id order; node labels are −1 (unknown). Each part
//! depends only on the point sets involved (see `ksgn_pointcloud::parts`), so it is keyed by
//! them: an object part by the object id and an order-independent hash of its points, an edge
//! part by the subject, the object and the hashes of every point group whose box meets the union
//! box. A cached part is bit-identical to a fresh one, so an online sweep ends with exactly the
//! sample of a one-shot run on the full scan, and a one-shot run on a dataset scan gives the
//! sample of `ksgn prep` without labels.

use crate::error::{PredictError, Result};
use ksgn_pointcloud::geometry::Aabb;
use ksgn_pointcloud::parts::{assemble, edge_part, mix_seed, object_part, CanonicalCloud, Cloud, PairTest};
pub use ksgn_pointcloud::parts::{EdgePart, ObjectGeometry, ObjectPart};
pub use ksgn_pointcloud::prep::{EdgeRule, PrepConfig};
use ksgn_vocab::SceneSample;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// What to do with an object that has fewer than `min_object_points` points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TooFewPoints {
    /// Fail with [`PredictError::TooFewPoints`] (one-shot prediction: the input is wrong).
    Error,
    /// Leave the object out (online mode: the object has barely been seen yet).
    Skip,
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

impl ScanPoints {
    pub fn cloud(&self) -> Cloud<'_> {
        Cloud { positions: &self.positions, colors: self.colors.as_deref(), instances: &self.instances }
    }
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

/// Order-independent hash of a point multiset: two independent 64-bit sums of per-point hashes
/// and the count (O(M), no sort, so unchanged objects cost one pass per frame).
fn hash_points(idx: &[u32], scan: &ScanPoints) -> ObjHash {
    let (mut a, mut b) = (0u64, 0u64);
    for &i in idx {
        let p = scan.positions[i as usize];
        let c = scan.colors.as_ref().map_or(0, |c| {
            let c = c[i as usize];
            u32::from_le_bytes([c[0], c[1], c[2], 0])
        });
        let h = mix_seed(&[
            p[0].to_bits() as u64 | (p[1].to_bits() as u64) << 32,
            p[2].to_bits() as u64 | (c as u64) << 32,
        ]);
        a = a.wrapping_add(h);
        b = b.wrapping_add(mix_seed(&[h, 0xA5A5]));
    }
    [a, b, idx.len() as u64]
}

/// Preprocesses a scan into a [`SceneSample`] of `cfg.setting` (labels −1 and targets zero:
/// nothing is known), reusing and refilling `cache` when given.
pub fn prepare(
    scan: &ScanPoints,
    cfg: &PrepConfig,
    too_few: TooFewPoints,
    cache: Option<&mut PrepCache>,
) -> Result<Prepared> {
    let sample_err = |msg: String| PredictError::Sample { scan: scan.scan_id.clone(), msg };
    let m = scan.positions.len();
    if scan.instances.len() != m || scan.colors.as_ref().is_some_and(|c| c.len() != m) {
        return Err(sample_err(format!("{m} positions but {} instance ids / colours", scan.instances.len())));
    }
    cfg.validate().map_err(|e| sample_err(e.to_string()))?;
    if cfg.use_rgb && scan.colors.is_none() {
        return Err(sample_err("the model uses rgb (6 point channels) but the scan has no red/green/blue".into()));
    }
    let cloud = scan.cloud();
    let mut local = PrepCache::default();
    let cache = cache.unwrap_or(&mut local);
    let shape = (cfg.channels(), cfg.points_per_object, cfg.points_per_union);
    if cache.shape != Some(shape) {
        *cache = PrepCache { shape: Some(shape), ..Default::default() };
    }
    // The canonical order costs a sort of the whole frame: only made when a part is not cached.
    let canonical = std::cell::OnceCell::new();
    let canonical = || canonical.get_or_init(|| CanonicalCloud::new(cloud));
    let canonical_groups = std::cell::OnceCell::new();
    let canonical_groups = || canonical_groups.get_or_init(|| canonical().groups());
    // Point groups by instance (ascending id; instance 0 = unlabelled scene points).
    let mut groups: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (i, &id) in scan.instances.iter().enumerate() {
        groups.entry(id).or_default().push(i as u32);
    }
    let hashes: HashMap<u32, ObjHash> = groups.iter().map(|(&id, idx)| (id, hash_points(idx, scan))).collect();
    let mut stats = ReuseStats::default();
    let mut parts: Vec<Arc<ObjectPart>> = Vec::new();
    let mut new_objects = HashMap::new();
    for (&id, idx) in groups.iter().filter(|(&id, _)| id != 0) {
        if idx.len() < cfg.min_object_points {
            match too_few {
                TooFewPoints::Error => {
                    return Err(PredictError::TooFewPoints {
                        scan: scan.scan_id.clone(),
                        object_id: id,
                        n_points: idx.len(),
                        min_points: cfg.min_object_points,
                    })
                }
                TooFewPoints::Skip => {
                    stats.objects_skipped += 1;
                    continue;
                }
            }
        }
        let key = (id, hashes[&id]);
        let part = match cache.objects.get(&key) {
            Some(p) => {
                stats.objects_reused += 1;
                p.clone()
            }
            None => Arc::new(object_part(&cloud, id, &canonical_groups()[&id], cfg)),
        };
        new_objects.insert(key, part.clone());
        parts.push(part);
    }
    stats.objects_total = parts.len();
    if parts.is_empty() {
        return Err(PredictError::NoObjects { scan: scan.scan_id.clone() });
    }
    cfg.limits.check_objects(&scan.scan_id, parts.len())?;
    let n = parts.len();
    // Candidate pairs (a < b) by the edge rule; the decision is cached per pair of point sets.
    let mut test = PairTest::new(
        cfg.edge_rule,
        cloud,
        parts.iter().map(|p| (p.geometry.aabb(), groups[&p.geometry.id].as_slice())).collect(),
    );
    let mut pair_ok = vec![false; n * n];
    let mut new_pairs = HashMap::new();
    for a in 0..n {
        for b in a + 1..n {
            let (ia, ib) = (parts[a].geometry.id, parts[b].geometry.id);
            let key = (ia, hashes[&ia], ib, hashes[&ib]);
            let ok = match cache.pairs.get(&key) {
                Some(&ok) => ok,
                None => test.is_candidate(a, b),
            };
            new_pairs.insert(key, ok);
            pair_ok[a * n + b] = ok;
            pair_ok[b * n + a] = ok;
        }
    }
    drop(test);
    let edges: Vec<[u32; 2]> = (0..n * n).filter(|&k| pair_ok[k]).map(|k| [(k / n) as u32, (k % n) as u32]).collect();
    cfg.limits.check_edges(&scan.scan_id, edges.len())?;
    // Boxes of every group (unlabelled points and skipped objects too: they are scene points of
    // the unions).
    let group_boxes: Vec<(u32, Aabb)> =
        groups.iter().map(|(&id, idx)| (id, Aabb::of(idx.iter().map(|&i| scan.positions[i as usize])))).collect();
    let mut edge_parts = Vec::with_capacity(edges.len());
    let mut new_edges = HashMap::new();
    for &[a, b] in &edges {
        let (ga, gb) = (&parts[a as usize].geometry, &parts[b as usize].geometry);
        let ub = ga.aabb().union(&gb.aabb());
        let nearby = group_boxes.iter().filter(|g| g.1.gap(&ub) <= 0.0);
        let mut key = Sha256::new();
        key.update(ga.id.to_le_bytes());
        key.update(gb.id.to_le_bytes());
        for (id, _) in nearby {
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
            None => Arc::new(edge_part(&cloud, ga, gb, &canonical().inside(&ub), cfg)),
        };
        new_edges.insert(key, part.clone());
        edge_parts.push(part);
    }
    stats.edges_total = edges.len();
    cache.objects = new_objects;
    cache.edges = new_edges;
    cache.pairs = new_pairs;
    let r = cfg.setting.labels().n_predicates();
    let targets = vec![0.0; edges.len() * r];
    let sample = assemble(&scan.scan_id, cfg, &parts, edges, &edge_parts, vec![-1; n], targets, r, Vec::new())
        .map_err(sample_err)?;
    Ok(Prepared { geometry: parts.iter().map(|p| p.geometry).collect(), sample, stats })
}
