//! One scan → one [`SceneSample`] (docs/reference-implementations.md §2): the [`SampleBuilder`],
//! which every sample of the workspace comes from (`ksgn prep`, one-shot and online `ksgn
//! predict`).
//!
//! Per scan ([`SampleBuilder::build`]):
//! 1. Optionally cap the scan's vertices ([`PrepConfig::max_points_per_scan`], random subset).
//! 2. Nodes = instances (`objectId` ≠ 0) whose semseg label maps into the setting and that have at
//!    least [`PrepConfig::min_object_points`] vertices, **in increasing object id order**. Without
//!    labels (prediction on a bare scan) every instance is a node with label −1.
//! 3. Per object P points, uniformly without replacement, with replacement only when the object has
//!    fewer than P (§2.4); the 11-d context of the raw sampled xyz (§2.5); then centred and scaled
//!    to the unit sphere; rgb (optional) mapped to [−1, 1].
//! 4. Candidate edges, both directions, by [`EdgeRule`](crate::config::EdgeRule), over all vertices of each object.
//! 5. Per edge the union cloud: every scan vertex inside the union of the two objects' AABBs
//!    (inclusive, no padding, as [M]), mask 1 = subject, 2 = object, 0 = other; Pu points sampled
//!    with replacement (§2.7); xyz zero-mean, not scaled; 11-d context of the raw sampled points.
//! 6. Edge descriptor subject − object (§2.6); multi-hot targets from the filtered tuples (§2.8).
//!
//! Objects and edges are sampled by [`crate::parts`], each from its own generator seeded by the
//! object (or subject and object) id; the two scan-level choices (the vertex and edge caps) come
//! from a generator seeded by `(seed, scan id)`. A scan's sample never depends on thread
//! scheduling or on which other scans are in the dataset; with the part cache
//! ([`SampleBuilder::with_part_cache`], [`crate::part_cache`]) it is the same sample, bit for bit.
//!
//! [`ResourceLimits`](crate::config::ResourceLimits) refuse (with the scan and the count) a scan that is too large to prepare
//! within bounded memory, instead of letting it exhaust the machine.

use crate::config::PrepConfig;
use crate::drops::{DropKind, LeftOut, LeftOutKind, RelationshipDrop, ScanDrops};
use crate::part_cache::{PartCache, ReuseStats, ScanParts};
use crate::parts::{assemble, edge_part, object_part, CanonicalCloud, EdgePart, ObjectGeometry, PairTest};
use crate::ply::{read_labeled_ply, PlyError, PlyReadOptions};
use crate::readers::read_semseg;
use crate::{PointCloud, PrepError};
use ksgn_vocab::formats::{RelationshipTuple, ScanRelationships, PLY_FILE, SEMSEG_FILE};
use ksgn_vocab::{predicate_name, LabelSet, SceneSample, Setting};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::cell::OnceCell;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::Path;
use std::sync::Arc;

/// What to do with an instance that has fewer than [`PrepConfig::min_object_points`] points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TooFewPoints {
    /// Leave it out, counted in [`ScanSkips::objects_too_few_points`] (training; the online mode,
    /// where an object has barely been seen yet).
    #[default]
    Skip,
    /// Refuse the scan with [`PrepError::TooFewPoints`] (one-shot prediction: the input is wrong).
    Error,
}

/// What is known of a scan beyond its points.
#[derive(Debug, Clone, Copy, Default)]
pub struct GroundTruth<'a> {
    /// objectId → 3RScan label (from semseg.v2.json). `None` (prediction): every instance with
    /// enough points is a node and its `object_labels` entry is −1.
    pub labels: Option<&'a HashMap<u32, String>>,
    /// The scan's 3DSSG tuples (empty at prediction time: all targets zero).
    pub relationships: &'a [RelationshipTuple],
}

impl GroundTruth<'static> {
    /// Nothing known (prediction).
    pub const NONE: GroundTruth<'static> = GroundTruth { labels: None, relationships: &[] };
}

/// A scan prepared for the model.
#[derive(Debug, Clone)]
pub struct PreparedScan {
    pub sample: SceneSample,
    /// `[N]` in node order: centroid, box and point count from all of each object's points (what
    /// a prediction reports; the sample holds only the sampled points).
    pub geometry: Vec<ObjectGeometry>,
    pub skips: ScanSkips,
    /// The relationship tuples left out as defects, by index in [`GroundTruth::relationships`].
    pub dropped: Vec<RelationshipDrop>,
    /// What the setting left out (each counted in `skips`), objects first, then relationships.
    pub left_out: Vec<LeftOut>,
    /// How many parts came from the part cache (none without one).
    pub reuse: ReuseStats,
    /// Wall seconds of the candidate-edge search (step 4 of [`SampleBuilder::build`]), for the
    /// online mode's per-frame profile.
    pub candidate_edges_s: f64,
}

/// Builds the [`SceneSample`]s of one [`PrepConfig`], one scan at a time.
///
/// ```no_run
/// # use ksgn_pointcloud::{config::PrepConfig, prep::{GroundTruth, SampleBuilder}, PointCloud};
/// # fn f(cloud: PointCloud) -> Result<(), ksgn_pointcloud::PrepError> {
/// let mut builder = SampleBuilder::new(&PrepConfig::default())?;
/// let prepared = builder.build("scan", &cloud, &GroundTruth::NONE)?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct SampleBuilder {
    cfg: PrepConfig,
    too_few: TooFewPoints,
    /// `Some` when parts are reused from the previous scan.
    cache: Option<PartCache>,
}

impl SampleBuilder {
    /// A builder under `cfg` (checked here) that leaves out objects with too few points
    /// ([`TooFewPoints::Skip`]) and caches nothing.
    pub fn new(cfg: &PrepConfig) -> Result<SampleBuilder, PrepError> {
        cfg.validate()?;
        Ok(SampleBuilder { cfg: cfg.clone(), too_few: TooFewPoints::Skip, cache: None })
    }

    /// What to do with objects that have too few points.
    pub fn too_few_points(self, too_few: TooFewPoints) -> SampleBuilder {
        SampleBuilder { too_few, ..self }
    }

    /// Reuses, from one scan to the next, every object part, pair decision and edge part whose
    /// points did not change ([`crate::part_cache`]): the online mode, where each frame adds
    /// points to a few objects. Same samples, bit for bit.
    pub fn with_part_cache(self) -> SampleBuilder {
        SampleBuilder { cache: Some(PartCache::default()), ..self }
    }

    pub fn config(&self) -> &PrepConfig {
        &self.cfg
    }

    /// One scan's sample (see the module docs), the geometry of its nodes and its counted skips.
    pub fn build(&mut self, scan_id: &str, cloud: &PointCloud, truth: &GroundTruth) -> Result<PreparedScan, PrepError> {
        let cfg = &self.cfg;
        let input_err = |msg: String| PrepError::Input { scan: scan_id.to_string(), msg };
        cloud.check_lengths().map_err(input_err)?;
        if cfg.use_rgb && cloud.colors.is_none() {
            return Err(input_err("use_rgb is set but the scan has no red/green/blue".to_string()));
        }
        if let Some(bad) = cloud.positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(input_err(format!("point {bad} has a non-finite coordinate")));
        }
        let ls = cfg.setting.labels();
        let mut rng = ChaCha8Rng::seed_from_u64(scan_seed(cfg.seed, scan_id));
        let mut skips = ScanSkips::default();
        let mut left_out = Vec::new();

        // 1. optional vertex cap
        let capped;
        let cloud = match cfg.max_points_per_scan {
            Some(max) if cloud.len() > max => {
                let mut keep = rand::seq::index::sample(&mut rng, cloud.len(), max).into_vec();
                keep.sort_unstable();
                skips.vertices_over_cap = cloud.len() - max;
                left_out.push(LeftOut::scan(LeftOutKind::VerticesOverCap { count: skips.vertices_over_cap }));
                capped = cloud.subset(&keep);
                &capped
            }
            _ => cloud,
        };

        // 2. nodes. The canonical order costs a sort of the whole scan: with the part cache it is
        // made only when some part is not cached, and the groups come in file order.
        let canonical = OnceCell::new();
        let canonical = || canonical.get_or_init(|| CanonicalCloud::new(cloud));
        let canonical_groups = OnceCell::new();
        let canonical_groups = || canonical_groups.get_or_init(|| canonical().groups());
        let file_groups = self.cache.is_some().then(|| groups_in_file_order(cloud));
        let groups = file_groups.as_ref().unwrap_or_else(|| canonical_groups());
        let mut parts_of = ScanParts::new(self.cache.as_mut(), cloud, groups);
        if let Some(l) = truth.labels {
            let mut absent: Vec<(u32, &String)> =
                l.iter().filter(|(id, _)| **id != 0 && !groups.contains_key(id)).map(|(id, n)| (*id, n)).collect();
            absent.sort_unstable();
            skips.semseg_objects_without_points = absent.len();
            left_out.extend(absent.into_iter().map(|(id, label)| {
                LeftOut::object(LeftOutKind::SemsegObjectWithoutPoints { label: label.clone() }, id)
            }));
        }
        let nodes = select_nodes(scan_id, groups, truth, cfg, self.too_few, &mut skips, &mut left_out)?;
        cfg.limits.check_objects(scan_id, nodes.len())?;
        let node_of: HashMap<u32, usize> = nodes.iter().enumerate().map(|(i, nd)| (nd.0, i)).collect();

        // 3. per-object sampling
        let parts: Vec<_> = nodes
            .iter()
            .map(|&(id, _)| parts_of.object(id, || object_part(cloud, id, &canonical_groups()[&id], cfg)))
            .collect();

        // ground truth on nodes
        // "In the scan" = it has vertices or a semseg entry: naming anything else is a defect.
        let in_scan =
            |id: u32| id != 0 && (groups.contains_key(&id) || truth.labels.is_some_and(|l| l.contains_key(&id)));
        let (gt_triplets, rel_skips, dropped, rel_left_out) =
            filter_relationships(truth.relationships, |id| node_of.get(&id).copied(), in_scan, ls);
        skips.add(&rel_skips);
        left_out.extend(rel_left_out);
        let gt_pairs: HashSet<(u32, u32)> = gt_triplets.iter().map(|t| (t[0].min(t[1]), t[0].max(t[1]))).collect();

        // 4. candidate pairs
        let candidates_start = std::time::Instant::now();
        let n = nodes.len();
        let mut test = PairTest::new(
            cfg.edge_rule,
            cloud,
            parts.iter().map(|p| (p.geometry.aabb(), groups[&p.geometry.id].as_slice())).collect(),
        );
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (parts[i].geometry.id, parts[j].geometry.id);
                if parts_of.is_candidate(a, b, || test.is_candidate(i, j)) {
                    pairs.push((i as u32, j as u32));
                }
            }
        }
        drop(test);
        let candidate_edges_s = candidates_start.elapsed().as_secs_f64();
        if let Some(max) = cfg.max_edges_per_scan {
            pairs = cap_pairs(pairs, max / 2, &gt_pairs, &mut rng, &mut skips, &mut left_out);
        }
        let mut edges: Vec<[u32; 2]> = pairs.iter().flat_map(|&(i, j)| [[i, j], [j, i]]).collect();
        edges.sort_unstable();
        cfg.limits.check_edges(scan_id, edges.len())?;

        // 5. union clouds: both directions of a pair share the box query, and its vertex list is
        // dropped right after (a scan's lists together can be far larger than the scan).
        let mut by_edge: HashMap<[u32; 2], Arc<EdgePart>> = HashMap::with_capacity(edges.len());
        for &(i, j) in &pairs {
            let (gi, gj) = (&parts[i as usize].geometry, &parts[j as usize].geometry);
            let union = gi.aabb().union(&gj.aabb());
            let inside = OnceCell::new();
            let inside = || inside.get_or_init(|| canonical().inside(&union));
            by_edge.insert([i, j], parts_of.edge(gi, gj, &union, || edge_part(cloud, gi, gj, inside(), cfg)));
            by_edge.insert([j, i], parts_of.edge(gj, gi, &union, || edge_part(cloud, gj, gi, inside(), cfg)));
        }
        let edge_parts: Vec<_> = edges.iter().map(|e| by_edge.remove(e).expect("a part per edge")).collect();

        // 6. targets
        let r = ls.n_predicates();
        let predicate_targets = predicate_targets(&edges, &gt_triplets, &nodes, ls, &mut skips, &mut left_out);
        let labels = nodes.iter().map(|nd| nd.1).collect();
        let sample = assemble(scan_id, cfg, &parts, edges, &edge_parts, labels, predicate_targets, r, gt_triplets)
            .map_err(input_err)?;
        let reuse = parts_of.finish();
        let geometry = parts.iter().map(|p| p.geometry).collect();
        Ok(PreparedScan { geometry, sample, skips, dropped, left_out, reuse, candidate_edges_s })
    }
}

/// The nodes of a scan, `(instance id, class)` in id order (class −1 without labels): every
/// instance but 0 that has a label of the setting and enough points; each one left out is
/// counted and recorded.
fn select_nodes(
    scan_id: &str,
    groups: &BTreeMap<u32, Vec<u32>>,
    truth: &GroundTruth,
    cfg: &PrepConfig,
    too_few: TooFewPoints,
    skips: &mut ScanSkips,
    left_out: &mut Vec<LeftOut>,
) -> Result<Vec<(u32, i64)>, PrepError> {
    let ls = cfg.setting.labels();
    let mut nodes = Vec::new();
    for (&id, verts) in groups.iter().filter(|(&id, _)| id != 0) {
        let class = match truth.labels {
            None => -1,
            Some(l) => match l.get(&id) {
                None => {
                    skips.objects_without_semseg += 1;
                    left_out.push(LeftOut::object(LeftOutKind::ObjectWithoutSemseg, id));
                    continue;
                }
                Some(label) => match ls.class_of_label(label) {
                    None => {
                        skips.objects_unmapped_label += 1;
                        let kind = LeftOutKind::ObjectLabelOutsideSetting { label: label.clone() };
                        left_out.push(LeftOut::object(kind, id));
                        continue;
                    }
                    Some(c) => c as i64,
                },
            },
        };
        if verts.len() < cfg.min_object_points {
            match too_few {
                TooFewPoints::Skip => {
                    skips.objects_too_few_points += 1;
                    let kind =
                        LeftOutKind::ObjectTooFewPoints { points: verts.len(), min_points: cfg.min_object_points };
                    left_out.push(LeftOut::object(kind, id));
                    continue;
                }
                TooFewPoints::Error => {
                    return Err(PrepError::TooFewPoints {
                        scan: scan_id.to_string(),
                        object_id: id,
                        n_points: verts.len(),
                        min_points: cfg.min_object_points,
                    })
                }
            }
        }
        nodes.push((id, class));
    }
    Ok(nodes)
}

/// At most `max_pairs` of the candidate `pairs` (sorted): the annotated ones first, then a random
/// draw of the rest (or of the annotated ones when they alone are too many).
fn cap_pairs(
    pairs: Vec<(u32, u32)>,
    max_pairs: usize,
    gt_pairs: &HashSet<(u32, u32)>,
    rng: &mut ChaCha8Rng,
    skips: &mut ScanSkips,
    left_out: &mut Vec<LeftOut>,
) -> Vec<(u32, u32)> {
    if pairs.len() <= max_pairs {
        return pairs;
    }
    let (mut keep, rest): (Vec<_>, Vec<_>) = pairs.iter().partition(|pr| gt_pairs.contains(pr));
    if keep.len() > max_pairs {
        let idx = rand::seq::index::sample(rng, keep.len(), max_pairs).into_vec();
        keep = idx.into_iter().map(|i| keep[i]).collect();
    } else {
        let need = max_pairs - keep.len();
        let idx = rand::seq::index::sample(rng, rest.len(), need).into_vec();
        keep.extend(idx.into_iter().map(|i| rest[i]));
    }
    keep.sort_unstable();
    skips.edges_over_cap = 2 * (pairs.len() - keep.len());
    left_out.push(LeftOut::scan(LeftOutKind::EdgesOverCap { count: skips.edges_over_cap }));
    keep
}

/// `[E × R]` multi-hot targets of `edges` from the node-index triplets; a triplet whose pair is
/// not a candidate edge is counted and recorded.
fn predicate_targets(
    edges: &[[u32; 2]],
    gt_triplets: &[[u32; 3]],
    nodes: &[(u32, i64)],
    ls: &LabelSet,
    skips: &mut ScanSkips,
    left_out: &mut Vec<LeftOut>,
) -> Vec<f32> {
    let r = ls.n_predicates();
    let edge_index: HashMap<(u32, u32), usize> = edges.iter().enumerate().map(|(k, e)| ((e[0], e[1]), k)).collect();
    let mut targets = vec![0f32; edges.len() * r];
    for t in gt_triplets {
        match edge_index.get(&(t[0], t[1])) {
            Some(&k) => targets[k * r + t[2] as usize] = 1.0,
            None => {
                skips.triplets_not_candidate += 1;
                let (subject, object) = (nodes[t[0] as usize].0, nodes[t[1] as usize].0);
                let predicate = ls.predicate_name(t[2] as usize).to_string();
                left_out
                    .push(LeftOut::object(LeftOutKind::TripletNotCandidate { subject, object, predicate }, subject));
            }
        }
    }
    targets
}

/// The vertices of every instance id (0 included), each list in file order.
fn groups_in_file_order(cloud: &PointCloud) -> BTreeMap<u32, Vec<u32>> {
    let mut groups: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (i, &id) in cloud.instances.iter().enumerate() {
        groups.entry(id).or_default().push(i as u32);
    }
    groups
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
    /// Tuples naming an object the scan does not have (no vertex, no semseg entry): a defect.
    pub relationships_dangling: usize,
    /// Tuples naming an object of the scan that is not a node (label outside the setting, too few
    /// points): the setting's choice, not a defect.
    #[serde(default)]
    pub relationships_object_not_node: usize,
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
    pub fn entries(&self) -> [(&'static str, usize); 15] {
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
            ("relationships naming an object that is not a node", self.relationships_object_not_node),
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
        self.relationships_object_not_node += o.relationships_object_not_node;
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
/// `(subject node, object node, predicate output)` triplets, the counted skips, the defects and
/// what the setting left out (by tuple index). Checks, in order: id agrees with name, predicate
/// in the setting, no self-pair, both ends are in the scan (`in_scan`), both ends are nodes
/// (`node_of`).
pub fn filter_relationships(
    tuples: &[RelationshipTuple],
    node_of: impl Fn(u32) -> Option<usize>,
    in_scan: impl Fn(u32) -> bool,
    labels: &LabelSet,
) -> (Vec<[u32; 3]>, ScanSkips, Vec<RelationshipDrop>, Vec<LeftOut>) {
    let mut skips = ScanSkips::default();
    let mut dropped = Vec::new();
    let mut left_out = Vec::new();
    let mut out: Vec<([u32; 3], usize)> = Vec::with_capacity(tuples.len());
    for (index, t) in tuples.iter().enumerate() {
        let id_names = predicate_name(t.predicate_id());
        if id_names != Some(t.predicate_name()) {
            skips.relationships_name_mismatch += 1;
            dropped.push(RelationshipDrop {
                index,
                kind: DropKind::PredicateIdMismatch { id_names: id_names.map(str::to_string) },
            });
            continue;
        }
        let Some(k) = labels.predicate_index(t.predicate_id()) else {
            skips.relationships_not_in_setting += 1;
            left_out.push(LeftOut::relationship(LeftOutKind::PredicateOutsideSetting, t.subject(), index));
            continue;
        };
        if t.subject() == t.object() {
            skips.relationships_self += 1;
            dropped.push(RelationshipDrop { index, kind: DropKind::SelfRelationship });
            continue;
        }
        if let Some(object_id) = [t.subject(), t.object()].into_iter().find(|&id| !in_scan(id)) {
            skips.relationships_dangling += 1;
            dropped.push(RelationshipDrop { index, kind: DropKind::MissingObject { object_id } });
            continue;
        }
        match (node_of(t.subject()), node_of(t.object())) {
            (Some(s), Some(o)) => out.push(([s as u32, o as u32, k as u32], index)),
            (s, _) => {
                skips.relationships_object_not_node += 1;
                let not_node = if s.is_none() { t.subject() } else { t.object() };
                left_out.push(LeftOut::relationship(LeftOutKind::ObjectNotNode, not_node, index));
            }
        }
    }
    // Sorted by triplet, then tuple: the first tuple of each triplet stays, later ones repeat it.
    out.sort_unstable();
    let mut triplets: Vec<[u32; 3]> = Vec::with_capacity(out.len());
    for (triplet, index) in out {
        if triplets.last() == Some(&triplet) {
            skips.relationships_duplicate += 1;
            left_out.push(LeftOut::relationship(LeftOutKind::DuplicateRelationship, tuples[index].subject(), index));
        } else {
            triplets.push(triplet);
        }
    }
    left_out.sort_by_key(|l| l.tuple);
    (triplets, skips, dropped, left_out)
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
        let objects: HashMap<u32, &str> = entry
            .objects
            .iter()
            .flatten()
            .filter_map(|(id, label)| Some((id.trim().parse::<u32>().ok()?, label.as_str())))
            .collect();
        let kept = |id: u32| objects.get(&id).and_then(|l| ls.class_of_label(l));
        // Node index = the object id itself here: only membership matters for counting.
        let (triplets, s, _, _) = filter_relationships(
            &entry.relationships,
            |id| kept(id).map(|_| id as usize),
            |id| objects.contains_key(&id),
            ls,
        );
        for t in triplets {
            counts[t[2] as usize] += 1;
        }
        skips.add(&s);
    }
    (counts, skips)
}

/// One scan folder (`<scan_dir>/labels.instances.annotated.v2.ply` and, when present,
/// `semseg.v2.json`) → a sample. Without semseg.v2.json (prediction on a bare scan) every instance
/// is a node labelled −1. `scan_relationships` may be `None` (no ground truth).
pub fn sample_scan(
    scan_dir: &Path,
    scan_relationships: Option<&ScanRelationships>,
    cfg: &PrepConfig,
) -> Result<(SceneSample, ScanSkips), PrepError> {
    sample_scan_with_drops(scan_dir, scan_relationships, cfg, None).map(|(sample, skips, _)| (sample, skips))
}

/// A rescan's vertices into its reference scan's frame with `3RScan.json`'s transform, as the
/// 3DSSG scripts do (`transform_ply.py`, docs/reference-implementations.md §2.1): `M` is the 16
/// floats read row-major and each vertex the row vector `[x y z 1] · M` (no mm → m scaling, as in
/// their code).
pub fn align_to_reference(positions: &mut [[f32; 3]], m: &[f64; 16]) {
    for p in positions {
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        *p = [0, 1, 2].map(|j| (x * m[j] + y * m[4 + j] + z * m[8 + j] + m[12 + j]) as f32);
    }
}

/// [`sample_scan`] and the scan's defects: its non-finite vertices and the relationship tuples
/// left out (indices into `scan_relationships`). `alignment`: a rescan's transform into its
/// reference frame ([`align_to_reference`]), applied before sampling.
pub fn sample_scan_with_drops(
    scan_dir: &Path,
    scan_relationships: Option<&ScanRelationships>,
    cfg: &PrepConfig,
    alignment: Option<&[f64; 16]>,
) -> Result<(SceneSample, ScanSkips, ScanDrops), PrepError> {
    let scan_id = scan_dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ply = scan_dir.join(PLY_FILE);
    let mut read = read_labeled_ply(
        &ply,
        &PlyReadOptions {
            instance_property: cfg.instance_property.clone(),
            max_vertices: Some(cfg.limits.max_vertices),
        },
    )?;
    if read.cloud.is_empty() {
        // Nothing to sample: an error of the file, reported at its vertex count.
        return Err(PrepError::Ply(PlyError::Format {
            file: ply,
            pos: crate::ply::PlyPosition::Line(read.vertex_line),
            msg: match read.nonfinite_skipped {
                0 => "no vertex: the scan has no object".to_string(),
                n => format!("no usable vertex: all {n} have a NaN / infinite coordinate"),
            },
        }));
    }
    if let Some(m) = alignment {
        align_to_reference(&mut read.cloud.positions, m);
    }
    let semseg_path = scan_dir.join(SEMSEG_FILE);
    let labels: Option<HashMap<u32, String>> = if semseg_path.exists() {
        let s = read_semseg(&semseg_path)?;
        Some(s.seg_groups.into_iter().map(|g| (g.object_id, g.label)).collect())
    } else {
        None
    };
    let truth = GroundTruth {
        labels: labels.as_ref(),
        relationships: scan_relationships.map(|r| r.relationships.as_slice()).unwrap_or(&[]),
    };
    let PreparedScan { sample, mut skips, dropped, mut left_out, .. } =
        SampleBuilder::new(cfg)?.build(&scan_id, &read.cloud, &truth)?;
    skips.nonfinite_vertices += read.nonfinite_skipped;
    if scan_relationships.is_none() {
        skips.scans_without_relationships += 1;
        left_out.push(LeftOut::scan(LeftOutKind::NoRelationshipsEntry));
    }
    let drops = ScanDrops { nonfinite_vertices: read.nonfinite_vertices, relationships: dropped, left_out };
    Ok((sample, skips, drops))
}
