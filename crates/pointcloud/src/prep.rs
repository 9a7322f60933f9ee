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
//! Objects and edges are sampled by [`crate::parts`], each from its own generator seeded by the
//! object (or subject and object) id; the two scan-level choices (the vertex and edge caps) come
//! from a generator seeded by `(seed, scan id)`. A scan's sample never depends on thread
//! scheduling or on which other scans are in the dataset.
//!
//! [`ResourceLimits`] refuse (with the scan and the count) a scan that is too large to prepare
//! within bounded memory, instead of letting it exhaust the machine.

use crate::parts::{assemble, edge_part, object_part, CanonicalCloud, Cloud, EdgePart, PairTest};
use crate::ply::{read_labeled_ply, PlyError, PlyReadOptions};
use crate::readers::{read_semseg, ReadError};
use ksgn_vocab::formats::{RelationshipTuple, ScanRelationships, PLY_FILE, SEMSEG_FILE};
use ksgn_vocab::{predicate_name, LabelSet, SceneSample, Setting};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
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

/// Caps that bound the memory of preparing one scan (and of predicting on it). A scan over a cap
/// is refused with [`PrepError::Limit`], naming the scan, the count and the flag that raises the
/// cap. They are properties of the machine, not of the experiment: never saved in a config nor
/// part of the cache key. The defaults admit every 3RScan scan with a wide margin (the largest
/// has well under 1.5 M vertices and 200 objects); BENCHMARKS.md gives the peak memory of a 1 M
/// vertex, 300 object, 5,310 edge scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResourceLimits {
    /// Vertices of a scan's PLY (checked on its header, before the body is parsed).
    pub max_vertices: usize,
    /// Objects (nodes) of a scan.
    pub max_objects: usize,
    /// Directed candidate edges of a scan (after `max_edges_per_scan` subsampling).
    pub max_edges: usize,
}

impl Default for ResourceLimits {
    fn default() -> Self {
        ResourceLimits { max_vertices: 20_000_000, max_objects: 2_000, max_edges: 50_000 }
    }
}

impl ResourceLimits {
    /// Refuses `n` objects over the cap.
    pub fn check_objects(&self, scan: &str, n: usize) -> Result<(), PrepError> {
        over_cap(scan, "objects", n, self.max_objects, "--max-objects")
    }

    /// Refuses `n` directed candidate edges over the cap.
    pub fn check_edges(&self, scan: &str, n: usize) -> Result<(), PrepError> {
        over_cap(scan, "directed candidate edges", n, self.max_edges, "--max-edges")
    }
}

fn over_cap(scan: &str, what: &'static str, count: usize, cap: usize, flag: &'static str) -> Result<(), PrepError> {
    if count > cap {
        return Err(PrepError::Limit { scan: scan.to_string(), what, count, cap, flag });
    }
    Ok(())
}

/// Settings of the preprocessing; every field but `limits` is part of the cache key
/// ([`PrepConfig::hash`]).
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
    /// Not part of the experiment (see [`ResourceLimits`]).
    #[serde(skip)]
    pub limits: ResourceLimits,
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
            limits: ResourceLimits::default(),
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
    Io { path: PathBuf, source: std::io::Error },
    #[error("scan {scan}: {msg}")]
    Input { scan: String, msg: String },
    #[error("dataset {}: {msg}", root.display())]
    Dataset { root: PathBuf, msg: String },
    #[error("cache {}: {msg}", path.display())]
    Cache { path: PathBuf, msg: String },
    #[error("invalid preprocessing config: {0}")]
    Config(String),
    #[error(
        "scan {scan}: {count} {what} exceed the cap of {cap} (raise it with {flag} if the machine has the memory)"
    )]
    Limit { scan: String, what: &'static str, count: usize, cap: usize, flag: &'static str },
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
            ("objects without a semseg entry", self.objects_without_semseg),
            ("objects with a label outside the setting", self.objects_unmapped_label),
            ("objects with too few points", self.objects_too_few_points),
            ("semseg objects without points", self.semseg_objects_without_points),
            ("relationships whose id disagrees with the name", self.relationships_name_mismatch),
            ("relationships with a predicate outside the setting", self.relationships_not_in_setting),
            ("relationships from an object to itself", self.relationships_self),
            ("relationships naming a missing object", self.relationships_dangling),
            ("duplicate relationships", self.relationships_duplicate),
            ("ground-truth triplets on non-candidate pairs", self.triplets_not_candidate),
            ("edges over the per-scan cap", self.edges_over_cap),
            ("scans without a relationships entry", self.scans_without_relationships),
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
    let h = Sha256::new().chain_update(seed.to_le_bytes()).chain_update(scan_id.as_bytes()).finalize();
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
            .filter_map(|(id, label)| Some((id.trim().parse::<u32>().ok()?, ls.class_of_label(label)?)))
            .collect();
        // Node index = the object id itself here: only membership matters for counting.
        let (triplets, s) = filter_relationships(&entry.relationships, |id| kept.get(&id).map(|_| id as usize), ls);
        for t in triplets {
            counts[t[2] as usize] += 1;
        }
        skips.add(&s);
    }
    (counts, skips)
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
    let input_err = |msg: String| PrepError::Input { scan: scan_id.to_string(), msg };
    if instance.len() != points.len() {
        return Err(input_err(format!("{} instance ids for {} points", instance.len(), points.len())));
    }
    if let Some(c) = colors {
        if c.len() != points.len() {
            return Err(input_err(format!("{} colours for {} points", c.len(), points.len())));
        }
    }
    if cfg.use_rgb && colors.is_none() {
        return Err(input_err("use_rgb is set but the scan has no red/green/blue".to_string()));
    }
    if let Some(bad) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(input_err(format!("point {bad} has a non-finite coordinate")));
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
            _ => (Cow::Borrowed(points), colors.map(Cow::Borrowed), Cow::Borrowed(instance)),
        };

    // 2. nodes
    let canonical = CanonicalCloud::new(Cloud { positions: &points, colors: colors.as_deref(), instances: &instance });
    let cloud = canonical.cloud;
    let mut by_instance = canonical.groups();
    by_instance.remove(&0);
    if let Some(l) = labels {
        skips.semseg_objects_without_points = l.keys().filter(|id| **id != 0 && !by_instance.contains_key(id)).count();
    }
    let mut nodes: Vec<(u32, i64, Vec<u32>)> = Vec::new();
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
        nodes.push((id, class, verts));
    }
    cfg.limits.check_objects(scan_id, nodes.len())?;
    let node_of: HashMap<u32, usize> = nodes.iter().enumerate().map(|(i, nd)| (nd.0, i)).collect();

    // 3. per-object sampling
    let parts: Vec<_> = nodes.iter().map(|(id, _, verts)| object_part(&cloud, *id, verts, cfg)).collect();

    // ground truth on nodes
    let (gt_triplets, rel_skips) = filter_relationships(relationships, |id| node_of.get(&id).copied(), ls);
    skips.add(&rel_skips);
    let gt_pairs: HashSet<(u32, u32)> = gt_triplets.iter().map(|t| (t[0].min(t[1]), t[0].max(t[1]))).collect();

    // 4. candidate pairs
    let n = nodes.len();
    let mut test = PairTest::new(
        cfg.edge_rule,
        cloud,
        parts.iter().zip(&nodes).map(|(p, nd)| (p.geometry.aabb(), nd.2.as_slice())).collect(),
    );
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if test.is_candidate(i, j) {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    drop(test);
    if let Some(max) = cfg.max_edges_per_scan {
        let max_pairs = max / 2;
        if pairs.len() > max_pairs {
            let (mut keep, mut rest): (Vec<_>, Vec<_>) = pairs.iter().partition(|pr| gt_pairs.contains(pr));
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
    cfg.limits.check_edges(scan_id, edges.len())?;

    // 5. union clouds: both directions of a pair share the box query, and its vertex list is
    // dropped right after (a scan's lists together can be far larger than the scan).
    let mut by_edge: HashMap<[u32; 2], EdgePart> = HashMap::with_capacity(edges.len());
    for &(i, j) in &pairs {
        let (gi, gj) = (&parts[i as usize].geometry, &parts[j as usize].geometry);
        let inside = canonical.inside(&gi.aabb().union(&gj.aabb()));
        by_edge.insert([i, j], edge_part(&cloud, gi, gj, &inside, cfg));
        by_edge.insert([j, i], edge_part(&cloud, gj, gi, &inside, cfg));
    }
    let edge_parts: Vec<EdgePart> = edges.iter().map(|e| by_edge.remove(e).expect("a part per edge")).collect();

    // 6. targets
    let r = ls.n_predicates();
    let edge_index: HashMap<(u32, u32), usize> = edges.iter().enumerate().map(|(k, e)| ((e[0], e[1]), k)).collect();
    let mut predicate_targets = vec![0f32; edges.len() * r];
    for t in &gt_triplets {
        match edge_index.get(&(t[0], t[1])) {
            Some(&k) => predicate_targets[k * r + t[2] as usize] = 1.0,
            None => skips.triplets_not_candidate += 1,
        }
    }
    let labels = nodes.iter().map(|nd| nd.1).collect();
    let sample = assemble(scan_id, cfg, &parts, edges, &edge_parts, labels, predicate_targets, r, gt_triplets)
        .map_err(input_err)?;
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
    let scan_id = scan_dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ply = scan_dir.join(PLY_FILE);
    let cloud = read_labeled_ply(
        &ply,
        &PlyReadOptions {
            instance_property: cfg.instance_property.clone(),
            max_vertices: Some(cfg.limits.max_vertices),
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
        Some(s.seg_groups.into_iter().map(|g| (g.object_id, g.label)).collect())
    } else {
        None
    };
    let rels = scan_relationships.map(|r| r.relationships.as_slice()).unwrap_or(&[]);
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
