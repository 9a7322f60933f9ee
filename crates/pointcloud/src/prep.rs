//! One scan → one [`SceneSample`] (reference §2.4–2.10), and the whole dataset → a cache.
//!
//! Per scan ([`sample_from_points`]):
//! 1. Optionally cap the scan's vertices ([`PrepConfig::max_points_per_scan`], random subset).
//! 2. Nodes = instances (`objectId` ≠ 0) whose semseg label maps into the setting and that have at
//!    least [`PrepConfig::min_object_points`] vertices, **in increasing object id order**. Without
//!    labels (prediction on a bare scan) every instance is a node with label −1.
//! 3. Per object P points, uniformly without replacement, with replacement only when the object has
//!    fewer than P (§2.6); the 11-d context of the raw sampled xyz (§2.7); then centred and scaled
//!    to the unit sphere; rgb (optional) mapped to [−1, 1].
//! 4. Candidate edges, both directions, by [`EdgeRule`], over all vertices of each object.
//! 5. Per edge the union cloud: every scan vertex inside the union of the two objects' AABBs
//!    (inclusive, no padding, as [M]), mask 1 = subject, 2 = object, 0 = other; Pu points sampled
//!    with replacement (§2.9); xyz zero-mean, not scaled; 11-d context of the raw sampled points.
//! 6. Edge descriptor subject − object (§2.8); multi-hot targets from the filtered tuples (§2.10).
//!
//! Every random choice comes from a `ChaCha8Rng` seeded by `(seed, scan id)`, so a scan's sample
//! does not depend on thread scheduling or on which other scans are in the dataset.

use crate::geometry::{context_vector, edge_descriptor, Aabb, PointGrid};
use crate::ply::{read_labeled_ply, PlyError, PlyReadOptions};
use crate::readers::{read_semseg, ReadError};
use ksgn_vocab::formats::{RelationshipTuple, ScanRelationships, PLY_FILE, SEMSEG_FILE};
use ksgn_vocab::{predicate_name, LabelSet, SceneSample, Setting, CONTEXT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

pub use crate::cache::{prepare, prepare_with_threads, PrepSummary, PreparedDataset, SplitSummary};

/// Candidate-edge rule between two objects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum EdgeRule {
    /// The paper's rule: minimum point-to-point distance between the objects below `max_m` metres.
    Distance { max_m: f32 },
    /// 3DSSG's rule (§2.4): the objects' AABBs, each grown by `margin_m` on every side, overlap.
    BBoxOverlap { margin_m: f32 },
}

impl Default for EdgeRule {
    fn default() -> Self {
        EdgeRule::Distance { max_m: 0.5 }
    }
}

/// Settings of the preprocessing; every field is part of the cache key ([`PrepConfig::hash`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrepConfig {
    pub setting: Setting,
    /// P, points sampled per object.
    pub points_per_object: usize,
    /// Pu, points sampled per union cloud.
    pub points_per_union: usize,
    pub edge_rule: EdgeRule,
    /// Adds rgb channels (C = 6 instead of 3).
    pub use_rgb: bool,
    /// Objects with fewer vertices are not nodes (counted skip).
    pub min_object_points: usize,
    /// PLY vertex property holding the instance id (fallback `label`).
    pub instance_property: String,
    pub seed: u64,
    /// Random subset of a scan's vertices kept before anything else (speed), `None` = all.
    pub max_points_per_scan: Option<usize>,
    /// Cap on directed candidate edges per scan: pairs with ground truth are kept first, the rest
    /// is a random subset; both directions of a pair are kept or dropped together.
    pub max_edges_per_scan: Option<usize>,
}

impl Default for PrepConfig {
    fn default() -> Self {
        PrepConfig {
            setting: Setting::O160R26,
            points_per_object: 128,
            points_per_union: 256,
            edge_rule: EdgeRule::default(),
            use_rgb: false,
            min_object_points: 8,
            instance_property: "objectId".to_string(),
            seed: 0,
            max_points_per_scan: None,
            max_edges_per_scan: None,
        }
    }
}

impl PrepConfig {
    /// Stable hex SHA-256 of the configuration (its JSON, fields in declaration order).
    pub fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("PrepConfig serialises");
        hex::encode(Sha256::digest(&json))
    }

    /// Point channels C of object points (3 = xyz, 6 = xyz + rgb).
    pub fn channels(&self) -> usize {
        if self.use_rgb {
            6
        } else {
            3
        }
    }

    pub fn validate(&self) -> Result<(), PrepError> {
        let bad = |msg: &str| Err(PrepError::Config(msg.to_string()));
        if self.points_per_object == 0 || self.points_per_union == 0 {
            return bad("points per object and per union must be at least 1");
        }
        match self.edge_rule {
            EdgeRule::Distance { max_m } if !(max_m > 0.0 && max_m.is_finite()) => {
                return bad("edge distance must be a positive finite number of metres")
            }
            EdgeRule::BBoxOverlap { margin_m } if !(margin_m >= 0.0 && margin_m.is_finite()) => {
                return bad("box margin must be a non-negative finite number of metres")
            }
            _ => {}
        }
        if self.min_object_points == 0 {
            return bad("min_object_points must be at least 1");
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PrepError {
    #[error(transparent)]
    Ply(#[from] PlyError),
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("scan {scan}: {msg}")]
    Input { scan: String, msg: String },
    #[error("dataset {}: {msg}", root.display())]
    Dataset { root: PathBuf, msg: String },
    #[error("cache {}: {msg}", path.display())]
    Cache { path: PathBuf, msg: String },
    #[error("invalid preprocessing config: {0}")]
    Config(String),
}

/// Counted skips and notes of one scan (documented, never silent); added up in the summary.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScanSkips {
    /// Vertices with a NaN / Inf coordinate (dropped by the PLY reader).
    pub nonfinite_vertices: usize,
    /// Vertices removed by `max_points_per_scan`.
    pub vertices_over_cap: usize,
    /// PLY instances without a semseg.v2.json entry (not nodes).
    pub objects_without_semseg: usize,
    /// Instances whose label is not in the setting (not nodes).
    pub objects_unmapped_label: usize,
    /// Instances with fewer than `min_object_points` vertices (not nodes).
    pub objects_too_few_points: usize,
    /// semseg entries with no vertex in the PLY.
    pub semseg_objects_without_points: usize,
    /// Tuples whose predicate id does not name their predicate (checked first).
    pub relationships_name_mismatch: usize,
    /// Tuples whose predicate is not an output of the setting.
    pub relationships_not_in_setting: usize,
    /// Tuples with subject = object.
    pub relationships_self: usize,
    /// Tuples naming an object that is not a node (absent, unmapped or too small).
    pub relationships_dangling: usize,
    /// Repeated tuples (counted once).
    pub relationships_duplicate: usize,
    /// Ground-truth triplets whose pair is not a candidate edge (kept in `gt_triplets`).
    pub triplets_not_candidate: usize,
    /// Directed candidate edges removed by `max_edges_per_scan`.
    pub edges_over_cap: usize,
    /// Scans used without any relationships entry (no ground-truth predicates).
    pub scans_without_relationships: usize,
}

impl ScanSkips {
    /// `(name, count)` of every counter, in declaration order.
    pub fn entries(&self) -> [(&'static str, usize); 14] {
        [
            ("non-finite vertices dropped", self.nonfinite_vertices),
            ("vertices over the per-scan cap", self.vertices_over_cap),
            (
                "objects without a semseg entry",
                self.objects_without_semseg,
            ),
            (
                "objects with a label outside the setting",
                self.objects_unmapped_label,
            ),
            ("objects with too few points", self.objects_too_few_points),
            (
                "semseg objects without points",
                self.semseg_objects_without_points,
            ),
            (
                "relationships whose id disagrees with the name",
                self.relationships_name_mismatch,
            ),
            (
                "relationships with a predicate outside the setting",
                self.relationships_not_in_setting,
            ),
            (
                "relationships from an object to itself",
                self.relationships_self,
            ),
            (
                "relationships naming a missing object",
                self.relationships_dangling,
            ),
            ("duplicate relationships", self.relationships_duplicate),
            (
                "ground-truth triplets on non-candidate pairs",
                self.triplets_not_candidate,
            ),
            ("edges over the per-scan cap", self.edges_over_cap),
            (
                "scans without a relationships entry",
                self.scans_without_relationships,
            ),
        ]
    }

    pub fn add(&mut self, o: &ScanSkips) {
        self.nonfinite_vertices += o.nonfinite_vertices;
        self.vertices_over_cap += o.vertices_over_cap;
        self.objects_without_semseg += o.objects_without_semseg;
        self.objects_unmapped_label += o.objects_unmapped_label;
        self.objects_too_few_points += o.objects_too_few_points;
        self.semseg_objects_without_points += o.semseg_objects_without_points;
        self.relationships_name_mismatch += o.relationships_name_mismatch;
        self.relationships_not_in_setting += o.relationships_not_in_setting;
        self.relationships_self += o.relationships_self;
        self.relationships_dangling += o.relationships_dangling;
        self.relationships_duplicate += o.relationships_duplicate;
        self.triplets_not_candidate += o.triplets_not_candidate;
        self.edges_over_cap += o.edges_over_cap;
        self.scans_without_relationships += o.scans_without_relationships;
    }
}

impl fmt::Display for ScanSkips {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, n) in self.entries() {
            if n > 0 {
                writeln!(f, "  {name}: {n}")?;
            }
        }
        Ok(())
    }
}

/// Seed of one scan's generator: independent of scan order and thread scheduling.
pub fn scan_seed(seed: u64, scan_id: &str) -> u64 {
    let h = Sha256::new()
        .chain_update(seed.to_le_bytes())
        .chain_update(scan_id.as_bytes())
        .finalize();
    u64::from_le_bytes(h[..8].try_into().unwrap())
}

/// Filters relationship tuples onto nodes: returns the sorted, deduplicated ground-truth
/// `(subject node, object node, predicate output)` triplets and the counted skips. Checks, in
/// order: id agrees with name, predicate in the setting, no self-pair, both ends are nodes.
pub fn filter_relationships(
    tuples: &[RelationshipTuple],
    node_of: impl Fn(u32) -> Option<usize>,
    labels: &LabelSet,
) -> (Vec<[u32; 3]>, ScanSkips) {
    let mut skips = ScanSkips::default();
    let mut out = Vec::with_capacity(tuples.len());
    for t in tuples {
        if predicate_name(t.predicate_id()) != Some(t.predicate_name()) {
            skips.relationships_name_mismatch += 1;
            continue;
        }
        let Some(k) = labels.predicate_index(t.predicate_id()) else {
            skips.relationships_not_in_setting += 1;
            continue;
        };
        if t.subject() == t.object() {
            skips.relationships_self += 1;
            continue;
        }
        match (node_of(t.subject()), node_of(t.object())) {
            (Some(s), Some(o)) => out.push([s as u32, o as u32, k as u32]),
            _ => skips.relationships_dangling += 1,
        }
    }
    out.sort_unstable();
    let before = out.len();
    out.dedup();
    skips.relationships_duplicate = before - out.len();
    (out, skips)
}

/// Per-predicate counts (indexed by output of the setting) of the label side of a 3DSSG_subset
/// file (`relationships_{train,validation}.json`): each sub-graph's objects are mapped through
/// the setting's labels, tuples filtered by [`filter_relationships`]. Entries without an
/// `objects` map count all their tuples as dangling.
pub fn subset_predicate_counts(
    file: &ksgn_vocab::formats::RelationshipsFile,
    setting: Setting,
) -> (Vec<usize>, ScanSkips) {
    let ls = setting.labels();
    let mut counts = vec![0usize; ls.n_predicates()];
    let mut skips = ScanSkips::default();
    for entry in &file.scans {
        let kept: HashMap<u32, usize> = entry
            .objects
            .iter()
            .flatten()
            .filter_map(|(id, label)| {
                Some((id.trim().parse::<u32>().ok()?, ls.class_of_label(label)?))
            })
            .collect();
        // Node index = the object id itself here: only membership matters for counting.
        let (triplets, s) = filter_relationships(
            &entry.relationships,
            |id| kept.get(&id).map(|_| id as usize),
            ls,
        );
        for t in triplets {
            counts[t[2] as usize] += 1;
        }
        skips.add(&s);
    }
    (counts, skips)
}

struct Node {
    object_id: u32,
    class: i64,
    /// Indices into the scan's vertices.
    vertices: Vec<u32>,
    aabb: Aabb,
}

/// Sampled indices into `0..n`: `k` without replacement when `n ≥ k`, else with replacement.
fn sample_indices(rng: &mut ChaCha8Rng, n: usize, k: usize) -> Vec<usize> {
    if n >= k {
        rand::seq::index::sample(rng, n, k).into_vec()
    } else {
        (0..k).map(|_| rng.gen_range(0..n)).collect()
    }
}

#[inline]
fn rgb_channel(c: u8) -> f32 {
    c as f32 / 255.0 * 2.0 - 1.0
}

/// The core of the preprocessing: one scan's vertices (`points`, optional `colors`, `instance`
/// ids, all `[V]`) → a [`SceneSample`] and its counted skips.
///
/// `labels`: objectId → 3RScan label (from semseg.v2.json). `None` at prediction time: then every
/// instance with enough points is a node and its `object_labels` entry is −1.
/// `relationships`: the scan's 3DSSG tuples (empty at prediction time).
pub fn sample_from_points(
    scan_id: &str,
    points: &[[f32; 3]],
    colors: Option<&[[u8; 3]]>,
    instance: &[u32],
    labels: Option<&HashMap<u32, String>>,
    relationships: &[RelationshipTuple],
    cfg: &PrepConfig,
) -> Result<(SceneSample, ScanSkips), PrepError> {
    cfg.validate()?;
    let input_err = |msg: String| PrepError::Input {
        scan: scan_id.to_string(),
        msg,
    };
    if instance.len() != points.len() {
        return Err(input_err(format!(
            "{} instance ids for {} points",
            instance.len(),
            points.len()
        )));
    }
    if let Some(c) = colors {
        if c.len() != points.len() {
            return Err(input_err(format!(
                "{} colours for {} points",
                c.len(),
                points.len()
            )));
        }
    }
    if cfg.use_rgb && colors.is_none() {
        return Err(input_err(
            "use_rgb is set but the scan has no red/green/blue".to_string(),
        ));
    }
    if let Some(bad) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(input_err(format!(
            "point {bad} has a non-finite coordinate"
        )));
    }
    let ls = cfg.setting.labels();
    let mut rng = ChaCha8Rng::seed_from_u64(scan_seed(cfg.seed, scan_id));
    let mut skips = ScanSkips::default();

    // 1. optional vertex cap
    let (points, colors, instance): (Cow<[[f32; 3]]>, Option<Cow<[[u8; 3]]>>, Cow<[u32]>) =
        match cfg.max_points_per_scan {
            Some(max) if points.len() > max => {
                let mut keep = rand::seq::index::sample(&mut rng, points.len(), max).into_vec();
                keep.sort_unstable();
                skips.vertices_over_cap = points.len() - max;
                (
                    Cow::Owned(keep.iter().map(|&i| points[i]).collect()),
                    colors.map(|c| Cow::Owned(keep.iter().map(|&i| c[i]).collect())),
                    Cow::Owned(keep.iter().map(|&i| instance[i]).collect()),
                )
            }
            _ => (
                Cow::Borrowed(points),
                colors.map(Cow::Borrowed),
                Cow::Borrowed(instance),
            ),
        };

    // 2. nodes
    let mut by_instance: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (i, &id) in instance.iter().enumerate() {
        if id != 0 {
            by_instance.entry(id).or_default().push(i as u32);
        }
    }
    if let Some(l) = labels {
        skips.semseg_objects_without_points = l
            .keys()
            .filter(|id| **id != 0 && !by_instance.contains_key(id))
            .count();
    }
    let mut nodes = Vec::new();
    for (id, verts) in by_instance {
        let class = match labels {
            None => -1,
            Some(l) => match l.get(&id) {
                None => {
                    skips.objects_without_semseg += 1;
                    continue;
                }
                Some(label) => match ls.class_of_label(label) {
                    None => {
                        skips.objects_unmapped_label += 1;
                        continue;
                    }
                    Some(c) => c as i64,
                },
            },
        };
        if verts.len() < cfg.min_object_points {
            skips.objects_too_few_points += 1;
            continue;
        }
        let aabb = Aabb::of(verts.iter().map(|&i| points[i as usize]));
        nodes.push(Node {
            object_id: id,
            class,
            vertices: verts,
            aabb,
        });
    }
    let n = nodes.len();
    let node_of: HashMap<u32, usize> = nodes
        .iter()
        .enumerate()
        .map(|(i, nd)| (nd.object_id, i))
        .collect();

    // 3. per-object sampling
    let c = cfg.channels();
    let p = cfg.points_per_object;
    let mut object_points = vec![0f32; n * c * p];
    let mut object_context = Vec::with_capacity(n * CONTEXT_DIM);
    for (k, node) in nodes.iter().enumerate() {
        let pick: Vec<u32> = sample_indices(&mut rng, node.vertices.len(), p)
            .into_iter()
            .map(|i| node.vertices[i])
            .collect();
        let raw = pick.iter().map(|&i| points[i as usize]);
        let ctx = context_vector(raw.clone());
        object_context.extend_from_slice(&ctx);
        let mean = [ctx[0], ctx[1], ctx[2]];
        let radius = raw
            .clone()
            .map(|q| {
                ((q[0] - mean[0]).powi(2) + (q[1] - mean[1]).powi(2) + (q[2] - mean[2]).powi(2))
                    .sqrt()
            })
            .fold(0f32, f32::max);
        let scale = if radius > 0.0 { 1.0 / radius } else { 1.0 };
        let out = &mut object_points[k * c * p..(k + 1) * c * p];
        for (j, &vi) in pick.iter().enumerate() {
            let q = points[vi as usize];
            for a in 0..3 {
                out[a * p + j] = (q[a] - mean[a]) * scale;
            }
            if cfg.use_rgb {
                let col = colors.as_ref().expect("checked above")[vi as usize];
                for a in 0..3 {
                    out[(3 + a) * p + j] = rgb_channel(col[a]);
                }
            }
        }
    }

    // ground truth on nodes
    let (gt_triplets, rel_skips) =
        filter_relationships(relationships, |id| node_of.get(&id).copied(), ls);
    skips.add(&rel_skips);
    let gt_pairs: HashSet<(u32, u32)> = gt_triplets
        .iter()
        .map(|t| (t[0].min(t[1]), t[0].max(t[1])))
        .collect();

    // 4. candidate pairs
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    match cfg.edge_rule {
        EdgeRule::BBoxOverlap { margin_m } => {
            for i in 0..n {
                for j in i + 1..n {
                    if nodes[i].aabb.grown_overlap(&nodes[j].aabb, margin_m) {
                        pairs.push((i as u32, j as u32));
                    }
                }
            }
        }
        EdgeRule::Distance { max_m } => {
            let mut grids: Vec<Option<PointGrid>> = (0..n).map(|_| None).collect();
            let mut pts_of: Vec<Option<Vec<[f32; 3]>>> = (0..n).map(|_| None).collect();
            for i in 0..n {
                for j in i + 1..n {
                    // The largest per-axis gap is a lower bound of the point distance.
                    if nodes[i].aabb.gap(&nodes[j].aabb) >= max_m {
                        continue;
                    }
                    let (small, big) = if nodes[i].vertices.len() <= nodes[j].vertices.len() {
                        (i, j)
                    } else {
                        (j, i)
                    };
                    let grid = grids[big].get_or_insert_with(|| {
                        PointGrid::new(
                            nodes[big].vertices.iter().map(|&v| points[v as usize]),
                            max_m,
                        )
                    });
                    let q = pts_of[small].get_or_insert_with(|| {
                        nodes[small]
                            .vertices
                            .iter()
                            .map(|&v| points[v as usize])
                            .collect()
                    });
                    if grid.any_closer_than_cell(q) {
                        pairs.push((i as u32, j as u32));
                    }
                }
            }
        }
    }
    if let Some(max) = cfg.max_edges_per_scan {
        let max_pairs = max / 2;
        if pairs.len() > max_pairs {
            let (mut keep, mut rest): (Vec<_>, Vec<_>) =
                pairs.iter().partition(|pr| gt_pairs.contains(pr));
            if keep.len() > max_pairs {
                let idx = rand::seq::index::sample(&mut rng, keep.len(), max_pairs).into_vec();
                keep = idx.into_iter().map(|i| keep[i]).collect();
            } else {
                let need = max_pairs - keep.len();
                let idx = rand::seq::index::sample(&mut rng, rest.len(), need).into_vec();
                keep.extend(idx.into_iter().map(|i| rest[i]));
                rest.clear();
            }
            keep.sort_unstable();
            skips.edges_over_cap = 2 * (pairs.len() - keep.len());
            pairs = keep;
        }
    }
    let mut edges: Vec<[u32; 2]> = pairs.iter().flat_map(|&(i, j)| [[i, j], [j, i]]).collect();
    edges.sort_unstable();
    let e = edges.len();

    // 5. union clouds: vertices sorted by x for a range query per pair.
    let pu = cfg.points_per_union;
    let cu = c + 1;
    let mut by_x: Vec<u32> = (0..points.len() as u32).collect();
    by_x.sort_unstable_by(|&a, &b| points[a as usize][0].total_cmp(&points[b as usize][0]));
    let xs: Vec<f32> = by_x.iter().map(|&i| points[i as usize][0]).collect();
    let mut union_cache: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    let mut union_points = vec![0f32; e * cu * pu];
    let mut union_context = Vec::with_capacity(e * CONTEXT_DIM);
    let mut edge_desc = Vec::with_capacity(e * CONTEXT_DIM);
    for (k, &[s, o]) in edges.iter().enumerate() {
        let key = (s.min(o), s.max(o));
        let inside = union_cache.entry(key).or_insert_with(|| {
            let b = nodes[s as usize].aabb.union(&nodes[o as usize].aabb);
            let lo = xs.partition_point(|&x| x < b.min[0]);
            let hi = xs.partition_point(|&x| x <= b.max[0]);
            by_x[lo..hi]
                .iter()
                .copied()
                .filter(|&i| b.contains(points[i as usize]))
                .collect()
        });
        let pick: Vec<u32> = (0..pu)
            .map(|_| inside[rng.gen_range(0..inside.len())])
            .collect();
        let ctx = context_vector(pick.iter().map(|&i| points[i as usize]));
        union_context.extend_from_slice(&ctx);
        let (sid, oid) = (nodes[s as usize].object_id, nodes[o as usize].object_id);
        let out = &mut union_points[k * cu * pu..(k + 1) * cu * pu];
        for (j, &vi) in pick.iter().enumerate() {
            let q = points[vi as usize];
            for a in 0..3 {
                out[a * pu + j] = q[a] - ctx[a];
            }
            if cfg.use_rgb {
                let col = colors.as_ref().expect("checked above")[vi as usize];
                for a in 0..3 {
                    out[(3 + a) * pu + j] = rgb_channel(col[a]);
                }
            }
            let id = instance[vi as usize];
            out[c * pu + j] = if id == sid {
                1.0
            } else if id == oid {
                2.0
            } else {
                0.0
            };
        }
        let ds = &object_context[s as usize * CONTEXT_DIM..(s as usize + 1) * CONTEXT_DIM];
        let dob = &object_context[o as usize * CONTEXT_DIM..(o as usize + 1) * CONTEXT_DIM];
        edge_desc.extend_from_slice(&edge_descriptor(ds, dob));
    }

    // 6. targets
    let r = ls.n_predicates();
    let edge_index: HashMap<(u32, u32), usize> = edges
        .iter()
        .enumerate()
        .map(|(k, e)| ((e[0], e[1]), k))
        .collect();
    let mut predicate_targets = vec![0f32; e * r];
    for t in &gt_triplets {
        match edge_index.get(&(t[0], t[1])) {
            Some(&k) => predicate_targets[k * r + t[2] as usize] = 1.0,
            None => skips.triplets_not_candidate += 1,
        }
    }
    let sample = SceneSample {
        scan_id: scan_id.to_string(),
        object_ids: nodes.iter().map(|nd| nd.object_id).collect(),
        channels: c,
        points_per_object: p,
        points_per_union: pu,
        object_points,
        object_context,
        edges,
        union_points,
        union_context,
        edge_descriptor: edge_desc,
        object_labels: nodes.iter().map(|nd| nd.class).collect(),
        predicate_targets,
        n_predicates: r,
        gt_triplets,
    };
    sample.check_shapes().map_err(input_err)?;
    Ok((sample, skips))
}

/// One scan folder (`<scan_dir>/labels.instances.annotated.v2.ply` and, when present,
/// `semseg.v2.json`) → a sample. Without semseg.v2.json (prediction on a bare scan) every instance
/// is a node labelled −1. `scan_relationships` may be `None` (no ground truth).
pub fn sample_scan(
    scan_dir: &Path,
    scan_relationships: Option<&ScanRelationships>,
    cfg: &PrepConfig,
) -> Result<(SceneSample, ScanSkips), PrepError> {
    let scan_id = scan_dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ply = scan_dir.join(PLY_FILE);
    let cloud = read_labeled_ply(
        &ply,
        &PlyReadOptions {
            instance_property: cfg.instance_property.clone(),
        },
    )?;
    if cloud.is_empty() {
        // Nothing to sample: an error of the file, reported at its vertex count.
        return Err(PrepError::Ply(PlyError::Format {
            file: ply,
            pos: crate::ply::PlyPosition::Line(cloud.vertex_line),
            msg: match cloud.nonfinite_skipped {
                0 => "no vertex: the scan has no object".to_string(),
                n => format!("no usable vertex: all {n} have a NaN / infinite coordinate"),
            },
        }));
    }
    let semseg_path = scan_dir.join(SEMSEG_FILE);
    let labels: Option<HashMap<u32, String>> = if semseg_path.exists() {
        let s = read_semseg(&semseg_path)?;
        Some(
            s.seg_groups
                .into_iter()
                .map(|g| (g.object_id, g.label))
                .collect(),
        )
    } else {
        None
    };
    let rels = scan_relationships
        .map(|r| r.relationships.as_slice())
        .unwrap_or(&[]);
    let (sample, mut skips) = sample_from_points(
        &scan_id,
        &cloud.positions,
        cloud.colors.as_deref(),
        &cloud.instance,
        labels.as_ref(),
        rels,
        cfg,
    )?;
    skips.nonfinite_vertices += cloud.nonfinite_skipped;
    if scan_relationships.is_none() {
        skips.scans_without_relationships += 1;
    }
    Ok((sample, skips))
}
