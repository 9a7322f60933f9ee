//! Synthetic 3RScan/3DSSG-format scans, driven by the real 3DSSG label statistics.
//!
//! * [`fit_statistics`] fits a [`SceneStatistics`] to a 3DSSG `relationships*.json`; the file
//!   fitted to the real `relationships_train.json` is committed (`data/scene_statistics.json`,
//!   [`SceneStatistics::embedded`]).
//! * [`generate_scan`] samples one indoor room: objects (classes from the statistics, or a real
//!   graph with `blueprints`), metric sizes and shapes from `data/class_shapes.tsv`, placement
//!   without interpenetration so that each support tuple holds (objects turn freely about the
//!   vertical axis), the geometric predicates from the rules of [`rules`], then observes the
//!   room with a simulated handheld RGB-D scan ([`scanner`]: a walk through the room, a pinhole
//!   depth camera whose rays stop at the nearest surface, range-dependent Kinect noise after
//!   Nguyen et al. 2012, dropout at grazing angles, holes, voxel fusion to ~`target_vertices`
//!   vertices). Only what the scan saw is annotated, as in 3RScan: an object with fewer than
//!   [`scanner::MIN_ANNOTATED_VERTICES`] fused vertices is left out of the scan with its tuples.
//! * [`generate`] writes a whole dataset in the 3RScan + 3DSSG layout (see [`write`]).
//! * [`camera_sweep`] / [`write_sweep`]: the growing point sets of the scan's walk.
//! * [`baselines`]: how hard a prepared dataset is (box-size 1-NN, class-prior and
//!   geometry-only predicate baselines), `ksgn synth-stats --baselines`.

pub mod baselines;
pub mod probe;
pub mod rules;
pub mod sample;
pub mod scanner;
pub mod scene;
pub mod shapes;
pub mod stats;
pub mod sweep;
pub mod write;

pub use ksgn_pointcloud::ply::PlyFormat;
pub use scene::SynthObject;
pub use stats::{fit_statistics, SceneStatistics};
pub use sweep::{camera_sweep, write_sweep};

use ksgn_pointcloud::ply::LabeledVertex;
use ksgn_vocab::formats::{RelationshipTuple, Split};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors of the generator; each names the file and the entry.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{path}")]
    Io { path: String, source: std::io::Error },
    #[error(transparent)]
    File(#[from] ksgn_plumbing::IoError),
    #[error("{file}:{line}:{column}: malformed JSON: {msg}")]
    Json { file: String, line: usize, column: usize, msg: String },
    #[error("{file}: {entry}: {msg}")]
    Statistics { file: String, entry: String, msg: String },
    #[error("{file}: {entry}: {msg}")]
    Blueprint { file: String, entry: String, msg: String },
    #[error("{file}:{line}: {msg}")]
    ShapeTable { file: String, line: usize, msg: String },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Prep(#[from] ksgn_pointcloud::PrepError),
    #[error(transparent)]
    Eval(#[from] ksgn_eval::EvalError),
}

/// Generation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    /// Number of scans (with blueprints: at most the number of blueprint scans).
    pub scans: usize,
    /// Train / validation / test fractions. `full`: 0.795 / 0.088 / 0.117, 3DSSG's
    /// 1061 / 117 / 157 scans ([M] `files/cvpr/*_scans.txt`, docs/reference-implementations.md
    /// §1.4). `default`: [`STUDY_SPLIT_FRACTIONS`].
    pub split_fractions: [f32; 3],
    pub seed: u64,
    /// Ascii as in 3RScan v2 (default) or binary little-endian.
    pub ply_format: PlyFormat,
    /// Vertices per scan at full density (3RScan v2 scans have about 80k).
    pub target_vertices: usize,
    /// Real 3DSSG graphs (`relationships*.json` with objects) to synthesise geometry for.
    pub blueprints: Option<PathBuf>,
    /// Also write `frames` camera-sweep PLYs per scan (`<scan>/sweep/frame-000NNN.ply`).
    pub sweep_frames: Option<usize>,
    /// Clamp of the sampled objects per scan (source histogram: 2..113, mean 25.9).
    pub min_objects: usize,
    pub max_objects: usize,
    /// Write each room turned by a random angle about the vertical ([`ScanFrame`]), as a real
    /// capture's frame lies (on in every preset); off: walls on the axes.
    pub turn_rooms: bool,
}

/// 3DSSG's split fractions (1061 / 117 / 157 scans).
pub const THREE_DSSG_SPLIT_FRACTIONS: [f32; 3] = [0.795, 0.088, 0.117];

/// The study's default dataset: 480 scans cut 128 / 112 / 240. The training split keeps the size
/// it had at 3DSSG's fractions of 160 scans; validation and test are large enough that a
/// 2-point difference in RE is visible (scene-level bootstrap SE of one run's RE about 1 point
/// at ~50 ground-truth pairs per scan; with 3DSSG's fractions the test split had 19 scans and an
/// SE of 2.3–3.1 points).
pub const STUDY_SPLIT_FRACTIONS: [f32; 3] = [128.0 / 480.0, 112.0 / 480.0, 240.0 / 480.0];

impl SynthConfig {
    /// `small` (24 scans, 20k vertices, 3DSSG's fractions: tests and smoke runs), `default`
    /// (480 scans at [`STUDY_SPLIT_FRACTIONS`], 80k vertices: the study's dataset) or `full`
    /// (1335 scans as 3DSSG, its fractions).
    pub fn preset(name: &str) -> Result<Self, SynthError> {
        let base = SynthConfig {
            scans: 480,
            split_fractions: STUDY_SPLIT_FRACTIONS,
            seed: 0,
            ply_format: PlyFormat::Ascii,
            target_vertices: 80_000,
            blueprints: None,
            sweep_frames: None,
            min_objects: 8,
            max_objects: 45,
            turn_rooms: true,
        };
        match name {
            "default" => Ok(base),
            "small" => Ok(SynthConfig {
                scans: 24,
                target_vertices: 20_000,
                split_fractions: THREE_DSSG_SPLIT_FRACTIONS,
                ..base
            }),
            "full" => {
                Ok(SynthConfig { scans: 1335, max_objects: 80, split_fractions: THREE_DSSG_SPLIT_FRACTIONS, ..base })
            }
            _ => Err(SynthError::Config(format!("unknown preset '{name}' (expected small, default or full)"))),
        }
    }

    fn check(&self) -> Result<(), SynthError> {
        check_split_fractions(self.split_fractions)?;
        if self.min_objects < 2 || self.min_objects > self.max_objects {
            return Err(SynthError::Config(format!(
                "objects per scan range {}..={} is empty or below 2",
                self.min_objects, self.max_objects
            )));
        }
        if self.target_vertices < 1000 {
            return Err(SynthError::Config(format!("target_vertices {} is below 1000", self.target_vertices)));
        }
        if self.sweep_frames == Some(0) {
            return Err(SynthError::Config("sweep_frames must be at least 1".into()));
        }
        Ok(())
    }
}

/// One generated scan, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticScan {
    pub scan_id: String,
    pub split: Split,
    /// Room `[width x, depth y, height z]` in metres; the room spans [0, w] × [0, d] × [0, h].
    pub room: [f64; 3],
    pub objects: Vec<SynthObject>,
    /// Support tuples of the construction and geometric tuples of the rules, sorted.
    pub relationships: Vec<RelationshipTuple>,
    /// `[V]` labelled vertices, grouped by object.
    pub vertices: Vec<LabeledVertex>,
    /// `[V]` the frame of the scanner's walk that first measured each vertex (empty when the
    /// points did not come from the scanner: the knowledge probe).
    pub first_seen: Vec<u16>,
    /// From the room frame, where the room is built and scanned with its walls on the axes
    /// (`objects` are in it), to the scan frame that is written (`vertices`, the OBBs and the
    /// viewpoint predicates are in it).
    pub frame: ScanFrame,
}

impl SyntheticScan {
    /// A scan's layout, without points: the objects (room frame), the support tuples and the
    /// tuples the rules derive in `frame` ([`relationships_of`]).
    pub(crate) fn layout(
        scan_id: String,
        split: Split,
        room: [f64; 3],
        objects: Vec<SynthObject>,
        support: &[(u32, u32, u8)],
        frame: ScanFrame,
    ) -> Self {
        let relationships = relationships_of(&objects, support, &frame);
        SyntheticScan {
            scan_id,
            split,
            room,
            objects,
            relationships,
            vertices: Vec::new(),
            first_seen: Vec::new(),
            frame,
        }
    }
}

/// A turn about the vertical axis through the room's centre. A handheld capture's frame is
/// gravity-aligned (z up) but at any angle to the walls (real ScanNet points: the test
/// `a_real_capture_frame_is_not_aligned_with_its_walls`), so that axis-aligned boxes (the 11-d
/// descriptor's dims, the box-size baseline) of everything, walls included, depend on how the
/// room lies in the frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScanFrame {
    /// Room centre `(x, y)` in the room frame (the turn keeps it in place).
    pub centre: [f64; 2],
    /// Turn (radians, counter-clockwise from above).
    pub yaw: f64,
}

impl ScanFrame {
    /// The frame of a room of size `room` turned by `yaw`.
    pub fn turned(room: [f64; 3], yaw: f64) -> Self {
        Self { centre: [0.5 * room[0], 0.5 * room[1]], yaw }
    }

    /// A room-frame point in the scan frame (exactly `p` when the room is not turned).
    pub fn to_scan(&self, p: [f64; 3]) -> [f64; 3] {
        if self.yaw == 0.0 {
            return p;
        }
        let (x, y) = shapes::rotate_xy(self.yaw, p[0] - self.centre[0], p[1] - self.centre[1]);
        [x + self.centre[0], y + self.centre[1], p[2]]
    }

    /// A scan-frame point in the room frame (the turn back).
    pub fn to_room(&self, p: [f64; 3]) -> [f64; 3] {
        ScanFrame { yaw: -self.yaw, ..*self }.to_scan(p)
    }

    /// The rule box of a room-frame object, in the scan frame: its construction box turned with
    /// the room, and the world bounds of that box.
    pub fn rule_object(&self, o: &SynthObject) -> rules::RuleObject {
        if self.yaw == 0.0 {
            return o.rule_object();
        }
        let c = self.to_scan([0.5 * (o.min[0] + o.max[0]), 0.5 * (o.min[1] + o.max[1]), 0.0]);
        let yaw = o.yaw + self.yaw;
        let e = shapes::rotated_extent(o.size, yaw);
        rules::RuleObject {
            id: o.id,
            label: o.label.clone(),
            shape: o.shape,
            size: o.size,
            yaw,
            min: [c[0] - 0.5 * e[0], c[1] - 0.5 * e[1], o.min[2]],
            max: [c[0] + 0.5 * e[0], c[1] + 0.5 * e[1], o.max[2]],
        }
    }
}

/// Statistics match of a generated dataset against its source statistics.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StatsMatch {
    /// Pearson r of the 160 per-class instance counts.
    pub class_frequency_r: f64,
    /// Pearson r of the 26 per-predicate tuple counts (ids 1..=26).
    pub predicate_frequency_r: f64,
    pub mean_objects_generated: f64,
    pub mean_objects_source: f64,
    pub tuples_per_scan_generated: f64,
    pub tuples_per_scan_source: f64,
    pub predicate_mix_generated: PredicateMix,
    pub predicate_mix_source: PredicateMix,
    /// Pearson r of the close-by pair counts per class pair (what stands near what), over the
    /// class pairs close by in the source or the generated scans.
    pub proximity_r: f64,
}

/// Shares of a dataset's tuples by kind of predicate, and of its related pairs that carry more
/// than one predicate (the generator's targets: within ±5 points of the real 3DSSG training split).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PredicateMix {
    /// Left, right, front, behind, close by.
    pub viewpoint: f64,
    /// Every "on" and "in" predicate, attached to, supported by ([`ksgn_eval::PredicateGroup::Support`]).
    pub support: f64,
    /// Bigger, smaller, higher, lower than, same symmetry as.
    pub comparative: f64,
    pub same_as: f64,
    /// The other semantic predicates: part of, belonging to, build in, connected to, cover,
    /// leaning against.
    pub other_semantic: f64,
    /// Related ordered pairs with more than one predicate.
    pub multilabel_pairs: f64,
}

impl PredicateMix {
    /// From tuple counts per predicate id (length 27) and the related / multi-label pair counts.
    pub fn from_counts(per_predicate: &[f64], related_pairs: f64, multilabel_pairs: f64) -> Self {
        use ksgn_eval::PredicateGroup as G;
        let total = per_predicate.iter().sum::<f64>().max(1.0);
        let share = |keep: &dyn Fn(u8) -> bool| {
            (1..per_predicate.len()).filter(|&p| keep(p as u8)).map(|p| per_predicate[p]).sum::<f64>() / total
        };
        let group = |p: u8| ksgn_vocab::predicate_name(p).and_then(G::of);
        PredicateMix {
            viewpoint: share(&|p| group(p) == Some(G::Viewpoint)),
            support: share(&|p| group(p) == Some(G::Support)),
            comparative: share(&|p| group(p) == Some(G::Comparative)),
            same_as: share(&|p| p == SAME_AS),
            other_semantic: share(&|p| group(p) == Some(G::Semantic) && p != SAME_AS),
            multilabel_pairs: multilabel_pairs / related_pairs.max(1.0),
        }
    }

    /// `(name, share)` of the five kinds and the multi-label share, in reporting order.
    pub fn entries(&self) -> [(&'static str, f64); 6] {
        [
            ("viewpoint", self.viewpoint),
            ("support", self.support),
            ("comparative", self.comparative),
            ("same as", self.same_as),
            ("other semantic", self.other_semantic),
            ("multi-label pairs", self.multilabel_pairs),
        ]
    }
}

/// 3DSSG id of `same as`.
const SAME_AS: u8 = 13;

/// What [`generate`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SynthReport {
    pub scans: usize,
    /// Scans found complete on disk and not rewritten.
    pub scans_skipped: usize,
    /// Vertices over all scans.
    pub points: usize,
    pub seconds: f64,
    pub stats_match: StatsMatch,
}

/// Seed of scan `index` of a dataset seeded with `seed` (independent of thread scheduling).
pub fn scan_seed(seed: u64, index: usize) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    mix(seed ^ mix(index as u64 + 1))
}

/// Train / validation / test fractions in [0, 1] that sum to 1 (both generators' configs).
pub(crate) fn check_split_fractions(fractions: [f32; 3]) -> Result<(), SynthError> {
    let s: f32 = fractions.iter().sum();
    if fractions.iter().any(|f| !(0.0..=1.0).contains(f)) || (s - 1.0).abs() > 1e-3 {
        return Err(SynthError::Config(format!("split fractions {fractions:?} must be in [0, 1] and sum to 1")));
    }
    Ok(())
}

/// The split of every scan: a seeded permutation cut at the fractions.
pub fn assign_splits(n: usize, fractions: [f32; 3], seed: u64) -> Vec<Split> {
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5011_7000);
    for i in (1..n).rev() {
        order.swap(i, rng.gen_range(0..=i));
    }
    let n_train = (n as f64 * fractions[0] as f64).round() as usize;
    let n_val = ((n as f64 * fractions[1] as f64).round() as usize).min(n - n_train.min(n));
    let mut out = vec![Split::Test; n];
    for (rank, &i) in order.iter().enumerate() {
        out[i] = if rank < n_train {
            Split::Train
        } else if rank < n_train + n_val {
            Split::Validation
        } else {
            Split::Test
        };
    }
    out
}

pub(crate) fn uuid_like(seed: u64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1d);
    let a: u128 = rng.gen();
    let h = format!("{a:032x}");
    format!("{}-{}-{}-{}-{}", &h[0..8], &h[8..12], &h[12..16], &h[16..20], &h[20..32])
}

/// Blueprint scans: `(scan id, objects, tuples)` with sub-graphs merged.
pub(crate) type Blueprint = (String, BTreeMap<u32, String>, Vec<(u32, u32, u8)>);

pub(crate) fn load_blueprints(path: &Path) -> Result<Vec<Blueprint>, SynthError> {
    let file = stats::read_relationships(path)?;
    let mut scans: BTreeMap<String, (BTreeMap<u32, String>, std::collections::BTreeSet<(u32, u32, u8)>)> =
        BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for (i, s) in file.scans.iter().enumerate() {
        let entry = format!("scans[{i}] (scan {})", s.scan);
        let objects = s.objects.as_ref().ok_or_else(|| SynthError::Blueprint {
            file: path.display().to_string(),
            entry: entry.clone(),
            msg: "has no \"objects\" map (labels are needed)".into(),
        })?;
        if !scans.contains_key(&s.scan) {
            order.push(s.scan.clone());
        }
        let e = scans.entry(s.scan.clone()).or_default();
        for (id, label) in objects {
            let id: u32 = id.parse().map_err(|_| SynthError::Blueprint {
                file: path.display().to_string(),
                entry: entry.clone(),
                msg: format!("object id '{id}' is not a number"),
            })?;
            if id == 0 || id > u16::MAX as u32 {
                return Err(SynthError::Blueprint {
                    file: path.display().to_string(),
                    entry: entry.clone(),
                    msg: format!("object id {id} outside 1..=65535"),
                });
            }
            e.0.insert(id, label.clone());
        }
        e.1.extend(s.relationships.iter().map(|t| (t.0, t.1, t.2)));
    }
    if order.is_empty() {
        return Err(SynthError::Blueprint {
            file: path.display().to_string(),
            entry: "scans".into(),
            msg: "no scans".into(),
        });
    }
    Ok(order
        .into_iter()
        .map(|s| {
            let (o, t) = scans.remove(&s).unwrap();
            (s, o, t.into_iter().collect())
        })
        .collect())
}

/// The layout (objects and tuples) of one scan, without points.
pub(crate) fn layout_scan(
    stats: &SceneStatistics,
    sampler: &scene::Sampler,
    blueprint: Option<(&str, &Blueprint)>,
    index: usize,
    seed: u64,
    cfg: &SynthConfig,
    split: Split,
) -> Result<SyntheticScan, SynthError> {
    let s = scan_seed(seed, index);
    let mut rng = ChaCha8Rng::seed_from_u64(s);
    let (scan_id, plan) = match blueprint {
        Some((file, (id, objects, tuples))) => (id.clone(), scene::plan_from_blueprint(file, id, objects, tuples)?),
        None => (uuid_like(s), sampler.plan(&mut rng, cfg.min_objects, cfg.max_objects)),
    };
    let n_free = plan.iter().filter(|p| !matches!(p.label.as_str(), "floor" | "wall" | "ceiling")).count();
    let room = scene::room_size(&mut rng, n_free);
    let objects = scene::place(&mut rng, &plan, room, Some(&sampler.near));
    let mut support: Vec<(u32, u32, u8)> =
        objects.iter().filter_map(|o| o.support.filter(|s| s.2).map(|(p, pred, _)| (o.id, p, pred))).collect();
    match blueprint {
        None => {
            let extra = scene::extra_supports(&mut rng, stats, &objects, &support);
            support.extend(extra);
            support.extend(scene::structural_tuples(&mut rng, stats, &objects));
        }
        Some((_, (_, _, tuples))) => {
            // Room-surface tuples of the blueprint that hold on the generated room.
            let by_id: BTreeMap<u32, &SynthObject> = objects.iter().map(|o| (o.id, o)).collect();
            for &(a, b, p) in tuples {
                if let (Some(oa), Some(ob)) = (by_id.get(&a), by_id.get(&b)) {
                    if oa.shape.is_structural()
                        && a != b
                        && rules::support_kind(p).is_some()
                        && rules::support_holds(p, &oa.rule_object(), &ob.rule_object())
                    {
                        support.push((a, b, p));
                    }
                }
            }
        }
    }
    // Its own stream: the turn changes no other draw of the layout.
    let frame = if cfg.turn_rooms {
        ScanFrame::turned(room, ChaCha8Rng::seed_from_u64(s ^ 0x7a3e_f4a2).gen_range(0.0..std::f64::consts::TAU))
    } else {
        ScanFrame::default()
    };
    Ok(SyntheticScan::layout(scan_id, split, room, objects, &support, frame))
}

/// All tuples of a scan: the given support tuples plus the tuples the rules derive from the
/// objects' boxes in the scan frame `frame` (the viewpoint predicates depend on it).
pub fn relationships_of(
    objects: &[SynthObject],
    support: &[(u32, u32, u8)],
    frame: &ScanFrame,
) -> Vec<RelationshipTuple> {
    let linked: std::collections::HashSet<(u32, u32)> =
        support.iter().flat_map(|&(a, b, _)| [(a, b), (b, a)]).collect();
    let mut parents: BTreeMap<u32, std::collections::BTreeSet<u32>> = BTreeMap::new();
    for &(child, parent, _) in support {
        parents.entry(child).or_default().insert(parent);
    }
    let same_support = |a: u32, b: u32| match (parents.get(&a), parents.get(&b)) {
        (Some(pa), Some(pb)) => !pa.is_disjoint(pb),
        _ => true,
    };
    let mut t: Vec<(u32, u32, u8)> = support.to_vec();
    let ro: Vec<_> = objects.iter().map(|o| frame.rule_object(o)).collect();
    for a in &ro {
        for b in &ro {
            if let Some(ps) = rules::pair_predicates(a, b, linked.contains(&(a.id, b.id)), same_support(a.id, b.id)) {
                t.extend(ps.into_iter().map(|p| (a.id, b.id, p)));
            }
        }
    }
    t.sort();
    t.dedup();
    t.into_iter()
        .map(|(a, b, p)| RelationshipTuple(a, b, p, ksgn_vocab::predicate_name(p).unwrap_or("none").to_string()))
        .collect()
}

/// Generates scan `scan_index` of the dataset seeded with `seed` in memory (points included).
/// With `cfg.blueprints` the blueprint file is read on every call (use [`generate`] for many).
pub fn generate_scan(
    stats: &SceneStatistics,
    scan_index: usize,
    seed: u64,
    cfg: &SynthConfig,
) -> Result<SyntheticScan, SynthError> {
    cfg.check()?;
    let sampler = scene::Sampler::new(stats);
    let blue = cfg.blueprints.as_deref().map(load_blueprints).transpose()?;
    let n = blue.as_ref().map_or(cfg.scans, |b| b.len().min(cfg.scans)).max(scan_index + 1);
    let split = assign_splits(n, cfg.split_fractions, seed)[scan_index];
    let file = cfg.blueprints.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    let bp = blue.as_ref().map(|b| (file.as_str(), &b[scan_index % b.len()]));
    let mut scan = layout_scan(stats, &sampler, bp, scan_index, seed, cfg, split)?;
    add_points(&mut scan, seed, scan_index, cfg);
    Ok(scan)
}

/// The layouts (objects and tuples, no points) of scans `0..cfg.scans` of the dataset seeded
/// with `seed`, sampled from the statistics (`cfg.blueprints` is not read): what
/// [`stats_match`] needs, at a fraction of the cost of [`generate_scan`]. One thread. A layout
/// holds every placed object; the generated scan keeps those its scanner saw
/// ([`generate_scan`]'s objects and tuples are a subset of the layout's).
pub fn layout_scans(stats: &SceneStatistics, seed: u64, cfg: &SynthConfig) -> Result<Vec<SyntheticScan>, SynthError> {
    let sampler = scene::Sampler::new(stats);
    let splits = assign_splits(cfg.scans, cfg.split_fractions, seed);
    (0..cfg.scans).map(|i| layout_scan(stats, &sampler, None, i, seed, cfg, splits[i])).collect()
}

/// Scans the room ([`scanner::observe`]) and keeps what a 3RScan annotation would hold: an
/// instance is annotated on the mesh, so objects with fewer than
/// [`scanner::MIN_ANNOTATED_VERTICES`] fused vertices (never seen, or only a speck) leave the
/// scan with their vertices and every tuple that names them ([`keep_objects`]).
pub(crate) fn add_points(scan: &mut SyntheticScan, seed: u64, index: usize, cfg: &SynthConfig) {
    let mut rng = ChaCha8Rng::seed_from_u64(scan_seed(seed, index) ^ 0x0070_1275);
    let obs = scanner::observe(&mut rng, &scan.objects, scan.room, cfg.target_vertices);
    let mut count: BTreeMap<u16, usize> = BTreeMap::new();
    for v in &obs.vertices {
        *count.entry(v.object_id).or_default() += 1;
    }
    let kept: std::collections::BTreeSet<u32> =
        count.into_iter().filter(|&(_, n)| n >= scanner::MIN_ANNOTATED_VERTICES).map(|(id, _)| id as u32).collect();
    keep_objects(scan, &kept);
    let (vertices, first_seen) =
        obs.vertices.into_iter().zip(obs.first_seen).filter(|(v, _)| kept.contains(&(v.object_id as u32))).unzip();
    scan.vertices = vertices;
    scan.first_seen = first_seen;
    to_scan_frame(&mut scan.vertices, &scan.frame);
}

/// Room-frame vertices (the scanner's) into the scan frame.
pub(crate) fn to_scan_frame(vertices: &mut [LabeledVertex], frame: &ScanFrame) {
    for v in vertices {
        let p = frame.to_scan(v.position.map(f64::from));
        v.position = p.map(|x| x as f32);
    }
}

/// Restricts a scan's objects to the ids in `kept`: their support tuples stay, the geometric
/// tuples are derived again (a viewpoint pair depends on the members' support parents, and a
/// parent may have left the scan).
pub(crate) fn keep_objects(scan: &mut SyntheticScan, kept: &std::collections::BTreeSet<u32>) {
    scan.objects.retain(|o| kept.contains(&o.id));
    let support: Vec<(u32, u32, u8)> = scan
        .relationships
        .iter()
        .filter(|t| kept.contains(&t.0) && kept.contains(&t.1) && stats::SUPPORT_LIKE_PREDICATES.contains(&t.2))
        .map(|t| (t.0, t.1, t.2))
        .collect();
    scan.relationships = relationships_of(&scan.objects, &support, &scan.frame);
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// Compares generated scans (layouts suffice) with the source statistics.
pub fn stats_match(stats: &SceneStatistics, scans: &[SyntheticScan]) -> StatsMatch {
    let mut classes = vec![0.0; 160];
    let mut preds = vec![0.0; ksgn_vocab::N_PREDICATE_IDS];
    let mut n_obj = 0usize;
    let mut n_tup = 0usize;
    let (mut related, mut multilabel) = (0.0, 0.0);
    let class_index: BTreeMap<&str, u32> =
        stats.classes.iter().enumerate().map(|(i, c)| (c.label.as_str(), i as u32)).collect();
    let mut near: BTreeMap<(u32, u32), [f64; 2]> =
        stats.proximity.iter().map(|&[a, b, n]| ((a, b), [0.0, n as f64])).collect();
    for s in scans {
        let label: BTreeMap<u32, &str> = s.objects.iter().map(|o| (o.id, o.label.as_str())).collect();
        for t in s.relationships.iter().filter(|t| t.2 == 6 && t.0 < t.1) {
            // close by is symmetric: each unordered pair once.
            if let (Some(&a), Some(&b)) = (class_index.get(label[&t.0]), class_index.get(label[&t.1])) {
                near.entry((a.min(b), a.max(b))).or_default()[0] += 1.0;
            }
        }
        n_obj += s.objects.len();
        n_tup += s.relationships.len();
        // Tuples are sorted, so one pair's predicates are adjacent.
        for pair in s.relationships.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)) {
            related += 1.0;
            multilabel += f64::from(u8::from(pair.len() > 1));
        }
        for o in &s.objects {
            if let Some(i) = ksgn_vocab::class160_index(&o.label) {
                classes[i] += 1.0;
            }
        }
        for t in &s.relationships {
            preds[t.2 as usize] += 1.0;
        }
    }
    let src_p: Vec<f64> = stats.predicate_counts.iter().map(|&v| v as f64).collect();
    let n = scans.len().max(1) as f64;
    StatsMatch {
        class_frequency_r: pearson(&classes, &stats.class_frequencies160()),
        predicate_frequency_r: pearson(&preds[1..], &src_p[1..]),
        mean_objects_generated: n_obj as f64 / n,
        mean_objects_source: stats.mean_objects_per_scan(),
        tuples_per_scan_generated: n_tup as f64 / n,
        tuples_per_scan_source: stats.n_tuples as f64 / stats.n_scans.max(1) as f64,
        predicate_mix_generated: PredicateMix::from_counts(&preds, related, multilabel),
        predicate_mix_source: PredicateMix::from_counts(
            &src_p,
            stats.n_related_pairs as f64,
            stats.n_multilabel_pairs as f64,
        ),
        proximity_r: {
            let (g, r): (Vec<f64>, Vec<f64>) = near.values().map(|v| (v[0], v[1])).unzip();
            pearson(&g, &r)
        },
    }
}

/// Writes a dataset under `out_root` (layout in [`write`]). Deterministic: the same statistics,
/// configuration and seed give byte-identical files. Resumable: a scan whose PLY and semseg
/// already exist is not rewritten (its layout is recomputed for the dataset-level files).
pub fn generate(
    out_root: &Path,
    stats: &SceneStatistics,
    cfg: &SynthConfig,
    progress: bool,
) -> Result<SynthReport, SynthError> {
    use rayon::prelude::*;
    cfg.check()?;
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out_root)
        .map_err(|e| SynthError::Io { path: out_root.display().to_string(), source: e })?;
    let blue = cfg.blueprints.as_deref().map(load_blueprints).transpose()?;
    let n = blue.as_ref().map_or(cfg.scans, |b| b.len().min(cfg.scans));
    if n == 0 {
        return Err(SynthError::Config("no scans to generate".into()));
    }
    let splits = assign_splits(n, cfg.split_fractions, cfg.seed);
    let sampler = scene::Sampler::new(stats);
    let file = cfg.blueprints.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    let bar = GenerationProgress::start(n, out_root, progress);
    let results: Vec<Result<(SyntheticScan, usize, bool), SynthError>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let bp = blue.as_ref().map(|b| (file.as_str(), &b[i]));
            let mut scan = layout_scan(stats, &sampler, bp, i, cfg.seed, cfg, splits[i])?;
            let dir = out_root.join(&scan.scan_id);
            let skipped = write::scan_complete(&dir);
            let points;
            if !skipped {
                add_points(&mut scan, cfg.seed, i, cfg);
                write::write_scan(&dir, &scan, cfg.ply_format)?;
                if let Some(f) = cfg.sweep_frames {
                    write_sweep(out_root, &scan, f, cfg.ply_format)?;
                }
                points = scan.vertices.len();
                scan.vertices = Vec::new();
            } else {
                // The written scan holds the objects its scanner saw: the layout is cut to them.
                let kept = write::semseg_object_ids(&dir)?;
                keep_objects(&mut scan, &kept);
                points = write::ply_vertex_count(&dir).unwrap_or(0);
            }
            bar.inc();
            Ok((scan, points, skipped))
        })
        .collect();
    bar.finish();
    let mut scans = Vec::with_capacity(n);
    let (mut points, mut skipped) = (0, 0);
    for r in results {
        let (s, p, sk) = r?;
        points += p;
        skipped += usize::from(sk);
        scans.push(s);
    }
    write::write_dataset_files(out_root, &scans)?;
    Ok(SynthReport {
        scans: n,
        scans_skipped: skipped,
        points,
        seconds: t0.elapsed().as_secs_f64(),
        stats_match: stats_match(stats, &scans),
    })
}

/// The progress of [`generate`], shown from its first second (a default dataset takes minutes):
/// a bar with a steady tick on a terminal, plain lines on stderr otherwise (a log), one at the
/// start, then at most one per [`GenerationProgress::LINE_INTERVAL`], and one at the end.
struct GenerationProgress {
    bar: Option<indicatif::ProgressBar>,
    lines: Option<std::sync::Mutex<std::time::Instant>>,
    done: std::sync::atomic::AtomicUsize,
    total: usize,
    t0: std::time::Instant,
}

impl GenerationProgress {
    const LINE_INTERVAL: std::time::Duration = std::time::Duration::from_secs(10);

    fn start(total: usize, out: &Path, show: bool) -> GenerationProgress {
        use std::io::IsTerminal;
        let t0 = std::time::Instant::now();
        let (mut bar, mut lines) = (None, None);
        if show && std::io::stderr().is_terminal() {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "synth {bar:40} {pos}/{len} scans [{elapsed_precise} < {eta_precise}]",
                )
                .expect("valid progress template"),
            );
            b.enable_steady_tick(std::time::Duration::from_millis(500));
            bar = Some(b);
        } else if show {
            eprintln!("synth: 0/{total} scans into {}", out.display());
            lines = Some(std::sync::Mutex::new(t0));
        }
        GenerationProgress { bar, lines, done: Default::default(), total, t0 }
    }

    fn inc(&self) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
        }
        if let Some(last) = &self.lines {
            let mut last = last.lock().unwrap_or_else(|e| e.into_inner());
            if done == self.total || last.elapsed() >= Self::LINE_INTERVAL {
                *last = std::time::Instant::now();
                eprintln!("synth: {done}/{} scans ({:.0} s)", self.total, self.t0.elapsed().as_secs_f64());
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests;
