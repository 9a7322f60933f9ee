//! The knowledge probe: a small controlled dataset in which geometry cannot
//! tell two classes apart but knowledge can.
//!
//! Each [`TwinPair`] of [`TWIN_PAIRS`] holds two real 3DSSG classes (the *twins*) that get one
//! geometry template (shape, size distribution, colour) and the same height above the floor:
//! they differ only in what they rest on. Each twin rests on its own *parent* class with the
//! pair's support predicate (pillow lying on a bed, cushion lying on a sofa; monitor standing on
//! a desk, tv standing on a tv stand), and the two parents are geometrically distinct but get
//! the same support-surface height distribution, so nothing of the twin's own points or 11-d
//! context (centroid, spread, size) depends on which twin it is. Every room holds one parent of
//! each pair (a bedroom-like or living-room-like choice, uniform), with probability
//! [`ProbeConfig::both_parents`] the other one as well, each parent with 1..=`max_twins` twins,
//! and [`DISTRACTORS`] on the floor. Relationships are the construction's support tuples plus the
//! geometric rules of [`crate::rules`] ([`crate::relationships_of`]), as the default generator.
//!
//! The rule table ([`TWIN_PAIRS`], flattened by [`rules`]) is the only knowledge the probe's
//! knowledge graph may carry (`ksgn_kg_build::probe`, which receives it as plain data).
//!
//! **O160R26 only**: in RIO27 `cushion` maps onto `pillow`, so the first pair collapses into one
//! class there.
//!
//! The dataset is written with the default generator's writers ([`crate::write`]): same
//! 3RScan/3DSSG files, so `ksgn prep`, `train` and `eval` read it unchanged. Deterministic: the
//! same configuration gives byte-identical files.

use crate::rules::support_kind;
use crate::scene::{self, collides, jitter_color, make_shaped_object, Planned};
use crate::shapes::{quarter_yaw, rotate_xy, rotated_extent, shape_table, top_surface};
use crate::{assign_splits, scan_seed, uuid_like, write, PlyFormat, SynthError, SyntheticScan};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// One rule of the generator: `twin predicate parent` (predicate = 3DSSG id).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TwinRule {
    pub twin: &'static str,
    pub predicate: u8,
    pub parent: &'static str,
}

impl TwinRule {
    pub fn predicate_name(&self) -> &'static str {
        ksgn_vocab::predicate_name(self.predicate).expect("probe predicates are 3DSSG predicates")
    }
}

/// Two twins that share one geometry and differ only in their parent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwinPair {
    pub rules: [TwinRule; 2],
    /// Class whose shape-table row (shape, size, colour) both twins take.
    pub template: &'static str,
    /// Height of the parents' support surface above the floor (uniform, metres); the parents'
    /// heights are scaled to it, so both twins rest at the same height distribution.
    pub surface_height: [f64; 2],
    /// Twins per parent: uniform in 1..=max_twins.
    pub max_twins: usize,
}

/// The probe's rules: the one table the generator and the knowledge graph read.
pub const TWIN_PAIRS: [TwinPair; 2] = [
    TwinPair {
        rules: [
            TwinRule { twin: "pillow", predicate: 16, parent: "bed" },
            TwinRule { twin: "cushion", predicate: 16, parent: "sofa" },
        ],
        template: "pillow",
        surface_height: [0.40, 0.52],
        max_twins: 3,
    },
    TwinPair {
        rules: [
            TwinRule { twin: "monitor", predicate: 15, parent: "desk" },
            TwinRule { twin: "tv", predicate: 15, parent: "tv stand" },
        ],
        template: "monitor",
        surface_height: [0.60, 0.75],
        max_twins: 2,
    },
];

/// Floor objects of other classes (none of them a twin or a parent, none shaped like one).
pub const DISTRACTORS: [&str; 8] = ["chair", "lamp", "plant", "trash can", "stool", "bag", "wardrobe", "bookshelf"];

/// Every rule of [`TWIN_PAIRS`], pair after pair.
pub fn rules() -> Vec<TwinRule> {
    TWIN_PAIRS.iter().flat_map(|p| p.rules).collect()
}

/// The twin classes (whose Obj@1 the probe reports).
pub fn twin_classes() -> Vec<&'static str> {
    rules().iter().map(|r| r.twin).collect()
}

/// Probe settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeConfig {
    pub scans: usize,
    pub seed: u64,
    /// Train / validation / test fractions.
    pub split_fractions: [f32; 3],
    /// Vertices per scan.
    pub target_vertices: usize,
    /// Distractors per room: uniform in this range.
    pub distractors: [usize; 2],
    /// Probability that a room holds the second parent of a pair (with its twins) too.
    pub both_parents: f64,
    pub ply_format: PlyFormat,
}

impl ProbeConfig {
    /// `small` (48 scans: 24 train, 6 validation, 18 test; 12k vertices; the CI size) or `full`
    /// (240 scans: 120 / 24 / 96; 20k vertices; the study's size). Half of the scans train:
    /// a small training split is part of the design (with few examples, knowledge matters).
    pub fn preset(name: &str) -> Result<Self, SynthError> {
        let base = ProbeConfig {
            scans: 48,
            seed: 0,
            split_fractions: [0.5, 0.125, 0.375],
            target_vertices: 12_000,
            distractors: [2, 5],
            both_parents: 0.2,
            ply_format: PlyFormat::BinaryLittleEndian,
        };
        match name {
            "small" => Ok(base),
            "full" => Ok(ProbeConfig { scans: 240, split_fractions: [0.5, 0.1, 0.4], target_vertices: 20_000, ..base }),
            _ => Err(SynthError::Config(format!("unknown probe size '{name}' (expected small or full)"))),
        }
    }

    fn check(&self) -> Result<(), SynthError> {
        crate::check_split_fractions(self.split_fractions)?;
        if self.scans == 0 {
            return Err(SynthError::Config("the probe needs at least one scan".into()));
        }
        if self.target_vertices < 1000 {
            return Err(SynthError::Config(format!("target_vertices {} is below 1000", self.target_vertices)));
        }
        if self.distractors[0] > self.distractors[1] || !(0.0..=1.0).contains(&self.both_parents) {
            return Err(SynthError::Config(format!(
                "distractors {:?} must be an ascending range and both_parents {} a probability",
                self.distractors, self.both_parents
            )));
        }
        Ok(())
    }
}

/// What [`generate_probe`] wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProbeDatasetReport {
    pub scans: usize,
    pub points: usize,
    /// Instances per twin class over all scans, in [`rules`] order.
    pub twins: Vec<(String, usize)>,
    pub seconds: f64,
}

/// Up to 40 floor positions of an object; `None` when it fits nowhere.
fn place_on_floor(
    rng: &mut ChaCha8Rng,
    objects: &[scene::SynthObject],
    id: u32,
    label: &str,
    size: [f64; 3],
    room: [f64; 3],
) -> Option<scene::SynthObject> {
    let row = shape_table().get(label)?;
    for _ in 0..40 {
        // Quarter turns only: the twins' observations must not depend on anything but the class.
        let q = quarter_yaw(rng.gen_range(0..4));
        let e = rotated_extent(size, q);
        if e[0] > room[0] || e[1] > room[1] {
            return None;
        }
        let base =
            [rng.gen_range(0.5 * e[0]..=room[0] - 0.5 * e[0]), rng.gen_range(0.5 * e[1]..=room[1] - 0.5 * e[1]), 0.0];
        let o = make_shaped_object(id, label, row.shape, size, q, base, jitter_color(rng, row.color));
        if !collides(&o, objects) {
            return Some(o);
        }
    }
    None
}

/// Up to 40 positions of a twin on the support surface of `parent` (in the template's shape).
fn place_on(
    rng: &mut ChaCha8Rng,
    objects: &[scene::SynthObject],
    parent: &scene::SynthObject,
    id: u32,
    label: &str,
    template: &str,
    predicate: u8,
) -> Option<scene::SynthObject> {
    let row = shape_table().get(template)?;
    // One draw of the template's size per twin, identical for both twins of a pair.
    let size = row.size.map(|v| v * rng.gen_range(0.85..1.15));
    let (fx, fy, fz) = top_surface(parent.shape);
    let c = [0.5 * (parent.min[0] + parent.max[0]), 0.5 * (parent.min[1] + parent.max[1])];
    let (ax, ay) = rotate_xy(parent.yaw, fx[0] * parent.size[0], fy[0] * parent.size[1]);
    let (bx, by) = rotate_xy(parent.yaw, fx[1] * parent.size[0], fy[1] * parent.size[1]);
    let z = parent.min[2] + fz * parent.size[2];
    for _ in 0..40 {
        let q = quarter_yaw(rng.gen_range(0..4));
        let base = [c[0] + rng.gen_range(ax.min(bx)..=ax.max(bx)), c[1] + rng.gen_range(ay.min(by)..=ay.max(by)), z];
        let o = make_shaped_object(id, label, row.shape, size, q, base, jitter_color(rng, row.color));
        if !collides(&o, objects) && crate::rules::support_holds(predicate, &o.rule_object(), &parent.rule_object()) {
            return Some(o);
        }
    }
    None
}

/// The layout (objects and tuples, no points) of probe scan `index` under `pairs` (the
/// generator passes [`TWIN_PAIRS`]; tests pass a permuted table).
pub(crate) fn layout_probe_scan(
    pairs: &[TwinPair],
    cfg: &ProbeConfig,
    index: usize,
    split: ksgn_vocab::formats::Split,
) -> SyntheticScan {
    let s = scan_seed(cfg.seed, index);
    let mut rng = ChaCha8Rng::seed_from_u64(s ^ 0x9b0b_e000);
    let room = [rng.gen_range(4.5..6.0), rng.gen_range(4.0..5.5), rng.gen_range(2.5..2.8)];
    let surfaces: Vec<Planned> = ["floor", "wall", "wall", "wall", "wall"]
        .iter()
        .enumerate()
        .map(|(i, l)| Planned { id: i as u32 + 1, label: l.to_string(), support: None, same_model: 0.0 })
        .collect();
    let mut objects = scene::place(&mut rng, &surfaces, room, None);
    let floor_id = 1;
    let next_id = |objects: &[scene::SynthObject]| objects.iter().map(|o| o.id).max().unwrap_or(0) + 1;
    for pair in pairs {
        let first = rng.gen_range(0..2usize);
        let both = rng.gen::<f64>() < cfg.both_parents;
        for k in [first, 1 - first] {
            if k != first && !both {
                continue;
            }
            let rule = pair.rules[k];
            let row = shape_table().get(rule.parent).expect("probe parents are 3DSSG classes");
            let surface = rng.gen_range(pair.surface_height[0]..pair.surface_height[1]);
            let (_, _, fz) = top_surface(row.shape);
            let size = [row.size[0] * rng.gen_range(0.9..1.1), row.size[1] * rng.gen_range(0.9..1.1), surface / fz];
            let id = next_id(&objects);
            let Some(mut parent) = place_on_floor(&mut rng, &objects, id, rule.parent, size, room) else {
                continue;
            };
            parent.support = Some((floor_id, 15, true));
            objects.push(parent.clone());
            let n = rng.gen_range(1..=pair.max_twins);
            for _ in 0..n {
                let id = next_id(&objects);
                if let Some(mut t) = place_on(&mut rng, &objects, &parent, id, rule.twin, pair.template, rule.predicate)
                {
                    t.support = Some((parent.id, rule.predicate, true));
                    objects.push(t);
                }
            }
        }
    }
    let n_distractors = rng.gen_range(cfg.distractors[0]..=cfg.distractors[1]);
    for _ in 0..n_distractors {
        let label = DISTRACTORS[rng.gen_range(0..DISTRACTORS.len())];
        let row = shape_table().get(label).expect("distractors are 3DSSG classes");
        let size = row.size.map(|v| v * rng.gen_range(0.85..1.15));
        let id = next_id(&objects);
        if let Some(mut o) = place_on_floor(&mut rng, &objects, id, label, size, room) {
            o.support = Some((floor_id, 15, true));
            objects.push(o);
        }
    }
    let support: Vec<(u32, u32, u8)> =
        objects.iter().filter_map(|o| o.support.filter(|s| s.2).map(|(p, pred, _)| (o.id, p, pred))).collect();
    debug_assert!(support.iter().all(|t| support_kind(t.2).is_some()));
    // The probe's rooms are written as built: its twins differ in context only.
    SyntheticScan::layout(uuid_like(s ^ 0x9b0b_e000), split, room, objects, &support, crate::ScanFrame::default())
}

/// Probe scan `index` in memory, points included.
pub fn probe_scan(cfg: &ProbeConfig, index: usize) -> Result<SyntheticScan, SynthError> {
    cfg.check()?;
    let split = assign_splits(cfg.scans.max(index + 1), cfg.split_fractions, cfg.seed)[index];
    let mut scan = layout_probe_scan(&TWIN_PAIRS, cfg, index, split);
    add_probe_points(&mut scan, cfg, index);
    Ok(scan)
}

fn add_probe_points(scan: &mut SyntheticScan, cfg: &ProbeConfig, index: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(scan_seed(cfg.seed, index) ^ 0x0070_1275);
    scan.vertices = crate::sample::sample_points(&mut rng, &scan.objects, cfg.target_vertices);
}

/// Writes the probe dataset under `out_root` in the 3RScan/3DSSG layout of [`crate::write`].
pub fn generate_probe(out_root: &Path, cfg: &ProbeConfig, progress: bool) -> Result<ProbeDatasetReport, SynthError> {
    use rayon::prelude::*;
    cfg.check()?;
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out_root)
        .map_err(|e| SynthError::Io { path: out_root.display().to_string(), source: e })?;
    let splits = assign_splits(cfg.scans, cfg.split_fractions, cfg.seed);
    if progress {
        eprintln!("probe: writing {} scans to {}", cfg.scans, out_root.display());
    }
    let results: Vec<Result<(SyntheticScan, usize), SynthError>> = (0..cfg.scans)
        .into_par_iter()
        .map(|i| {
            let mut scan = layout_probe_scan(&TWIN_PAIRS, cfg, i, splits[i]);
            add_probe_points(&mut scan, cfg, i);
            write::write_scan(&out_root.join(&scan.scan_id), &scan, cfg.ply_format)?;
            let points = scan.vertices.len();
            scan.vertices = Vec::new();
            Ok((scan, points))
        })
        .collect();
    let mut scans = Vec::with_capacity(cfg.scans);
    let mut points = 0;
    for r in results {
        let (s, p) = r?;
        points += p;
        scans.push(s);
    }
    write::write_dataset_files(out_root, &scans)?;
    let twins = twin_classes()
        .into_iter()
        .map(|t| (t.to_string(), scans.iter().flat_map(|s| &s.objects).filter(|o| o.label == t).count()))
        .collect();
    Ok(ProbeDatasetReport { scans: cfg.scans, points, twins, seconds: t0.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_vocab::formats::Split;

    fn cfg(scans: usize) -> ProbeConfig {
        ProbeConfig { scans, target_vertices: 3000, ..ProbeConfig::preset("small").unwrap() }
    }

    #[test]
    fn rule_classes_are_160_classes_and_distinct() {
        let names: Vec<&str> = rules().iter().flat_map(|r| [r.twin, r.parent]).chain(DISTRACTORS).collect();
        for n in &names {
            assert!(ksgn_vocab::class160_index(n).is_some(), "{n} is not a 3DSSG class");
        }
        let set: std::collections::BTreeSet<&&str> = names.iter().collect();
        assert_eq!(set.len(), names.len(), "twins, parents and distractors must be distinct: {names:?}");
        for p in &TWIN_PAIRS {
            assert_eq!(p.rules[0].predicate, p.rules[1].predicate);
            assert!(support_kind(p.rules[0].predicate) == Some(crate::rules::SupportKind::On));
        }
    }

    /// Swapping the twins' labels of every pair swaps the labels and nothing else: the twins'
    /// geometry (and everything else in the scan) does not depend on which twin it is.
    #[test]
    fn twin_geometry_does_not_depend_on_the_twin_label() {
        let c = cfg(30);
        let mut swapped = TWIN_PAIRS;
        for p in &mut swapped {
            let (a, b) = (p.rules[0].twin, p.rules[1].twin);
            p.rules[0].twin = b;
            p.rules[1].twin = a;
        }
        let swap = |l: &str| match twin_classes().iter().position(|t| *t == l) {
            Some(i) => twin_classes()[i ^ 1].to_string(),
            None => l.to_string(),
        };
        let mut n_twins = 0;
        for i in 0..c.scans {
            let a = layout_probe_scan(&TWIN_PAIRS, &c, i, Split::Train);
            let b = layout_probe_scan(&swapped, &c, i, Split::Train);
            assert_eq!(a.objects.len(), b.objects.len());
            for (x, y) in a.objects.iter().zip(&b.objects) {
                assert_eq!(swap(&x.label), y.label);
                assert_eq!((x.shape, x.size, x.yaw, x.min, x.max), (y.shape, y.size, y.yaw, y.min, y.max));
                assert_eq!((&x.parts, x.support, x.color), (&y.parts, y.support, y.color));
                n_twins += usize::from(twin_classes().contains(&x.label.as_str()));
            }
            let tuples = |s: &SyntheticScan| s.relationships.iter().map(|t| (t.0, t.1, t.2)).collect::<Vec<_>>();
            assert_eq!(tuples(&a), tuples(&b));
        }
        assert!(n_twins > 2 * c.scans, "{n_twins} twins in {} scans", c.scans);
    }

    /// Over many rooms, both twins of a pair have the same shape, the same size distribution and
    /// the same height above the floor (their parents' surfaces share one distribution).
    #[test]
    fn twins_share_shape_size_and_height_distributions() {
        let c = cfg(400);
        let scans: Vec<SyntheticScan> =
            (0..c.scans).map(|i| layout_probe_scan(&TWIN_PAIRS, &c, i, Split::Train)).collect();
        for pair in &TWIN_PAIRS {
            let stats = |twin: &str| {
                let objs: Vec<_> = scans.iter().flat_map(|s| &s.objects).filter(|o| o.label == twin).collect();
                let n = objs.len() as f64;
                let shapes: std::collections::BTreeSet<String> =
                    objs.iter().map(|o| format!("{:?}", o.shape)).collect();
                let mean = |f: &dyn Fn(&&scene::SynthObject) -> f64| objs.iter().map(f).sum::<f64>() / n;
                let vol = mean(&|o| o.size.iter().product());
                let z = mean(&|o| o.min[2]);
                let (zlo, zhi) = objs.iter().fold((f64::MAX, f64::MIN), |(a, b), o| (a.min(o.min[2]), b.max(o.min[2])));
                (objs.len(), shapes, vol, z, zlo, zhi)
            };
            let (a, b) = (stats(pair.rules[0].twin), stats(pair.rules[1].twin));
            assert!(a.0 > 150 && b.0 > 150, "{a:?} {b:?}");
            assert_eq!(a.1, b.1);
            assert_eq!(a.1.len(), 1);
            assert!((a.2 / b.2 - 1.0).abs() < 0.06, "mean volume {} vs {}", a.2, b.2);
            assert!((a.3 - b.3).abs() < 0.015, "mean height {} vs {}", a.3, b.3);
            for (lo, hi) in [(a.4, a.5), (b.4, b.5)] {
                assert!(lo >= pair.surface_height[0] - 1e-9 && hi <= pair.surface_height[1] + 1e-9, "{lo}..{hi}");
            }
        }
        // Every twin rests on its rule's parent with the rule's predicate, and only there.
        for s in &scans {
            for o in &s.objects {
                if let Some(r) = rules().iter().find(|r| r.twin == o.label) {
                    let (p, pred, emitted) = o.support.unwrap();
                    let parent = s.objects.iter().find(|x| x.id == p).unwrap();
                    assert_eq!((parent.label.as_str(), pred, emitted), (r.parent, r.predicate, true));
                    assert!(s.relationships.iter().any(|t| (t.0, t.1, t.2) == (o.id, p, r.predicate)));
                }
            }
        }
    }

    #[test]
    fn same_seed_same_files() {
        let dir = tempfile::tempdir().unwrap();
        let c = cfg(4);
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let ra = generate_probe(&a, &c, false).unwrap();
        generate_probe(&b, &c, false).unwrap();
        let files = |root: &Path| {
            let mut v: Vec<(String, Vec<u8>)> = walk(root)
                .into_iter()
                .map(|p| (p.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&p).unwrap()))
                .collect();
            v.sort();
            v
        };
        let fa = files(&a);
        assert_eq!(fa.len(), 4 * 2 + 8, "{:?}", fa.iter().map(|f| &f.0).collect::<Vec<_>>());
        assert_eq!(fa, files(&b));
        assert_eq!(ra.scans, 4);
        let other = ProbeConfig { seed: 1, ..c };
        let cdir = dir.path().join("c");
        generate_probe(&cdir, &other, false).unwrap();
        assert_ne!(fa, files(&cdir));
        // The files read back as a 3DSSG dataset.
        let scans = ksgn_pointcloud::cache::list_scans(&a).unwrap();
        assert_eq!(scans.len(), 4);
    }

    fn walk(root: &Path) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(root).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
        out
    }
}
