//! Timing of the three models of `ksgn-model` (reference widths) on random scenes of three sizes,
//! 1 and 2 threads, and the achieved GFLOP/s of the PointNet encoders against the CPU's peak.
//!
//! [`run`] returns a Markdown section. Every figure is the
//! median of several runs after warm-up; baselines of the same run are the `conv1d` PointNet
//! (the PyTorch reference's formulation) and a large matrix multiply (attainable peak). The
//! PyTorch reference timings of `reference-timings.md` come from a different run and are only
//! shown as context.

use ksgn_kg_build::{EdgeSource, EdgeType, KgVariant, KnowledgeGraph, Matrix3};
use ksgn_model::{build_model, ksgn, parameter_count, sgpn, ModelConfig, ModelKind, SceneBatch, SceneGraphModel};
use ksgn_plumbing::machine;
use std::fmt::Write as _;
use std::time::Instant;
use tch::{nn, nn::OptimizerConfig, Device, Kind, Tensor};

/// One benchmark scene size.
#[derive(Debug, Clone, Copy)]
pub struct SceneSize {
    pub name: &'static str,
    pub objects: i64,
    pub edges: i64,
    pub points: i64,
    pub union_points: i64,
}

/// The three sizes of reference-timings.md: a 3DSSG training sub-graph, a scan, a large scan.
pub const SIZES: [SceneSize; 3] = [
    SceneSize { name: "a", objects: 9, edges: 72, points: 128, union_points: 256 },
    SceneSize { name: "b", objects: 30, edges: 300, points: 256, union_points: 512 },
    SceneSize { name: "c", objects: 80, edges: 1500, points: 256, union_points: 512 },
];

#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub threads: Vec<i32>,
    pub seed: i64,
    pub n_classes: i64,
    pub n_predicates: i64,
    pub point_channels: i64,
    /// Keep repeating a measurement until this many seconds have passed (after `min_runs`).
    pub seconds_per_cell: f64,
    pub min_runs: usize,
    pub max_runs: usize,
    /// Minimum runs for size c (fewer: its SGPN/KSGN steps take seconds).
    pub min_runs_large: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            threads: vec![1, 2],
            seed: 2020,
            n_classes: 160,
            n_predicates: 26,
            point_channels: 3,
            seconds_per_cell: 1.0,
            min_runs: 3,
            max_runs: 30,
            min_runs_large: 1,
        }
    }
}

/// A random scene with the given size (subject ≠ object), seeded by `tch::manual_seed`.
pub fn random_scene(size: &SceneSize, point_channels: i64, n_classes: i64, n_predicates: i64, seed: i64) -> SceneBatch {
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    let (n, e) = (size.objects, size.edges);
    let subj = Tensor::randint(n.max(1), [e], (Kind::Int64, Device::Cpu));
    let obj = if n > 1 {
        (&subj + 1i64 + Tensor::randint(n - 1, [e], (Kind::Int64, Device::Cpu))).remainder(n)
    } else {
        subj.copy()
    };
    SceneBatch {
        object_points: Tensor::randn([n, point_channels, size.points], opts),
        object_context: Tensor::rand([n, 11], opts) + 0.1,
        edge_index: Tensor::stack(&[subj, obj], 0),
        union_points: Tensor::randn([e, point_channels + 1, size.union_points], opts),
        union_context: Tensor::rand([e, 11], opts) + 0.1,
        edge_descriptor: Tensor::randn([e, 11], opts),
        object_labels: Tensor::randint(n_classes, [n], (Kind::Int64, Device::Cpu)),
        predicate_targets: Tensor::rand([e, n_predicates], opts).ge(0.9).to_kind(Kind::Float),
    }
}

/// A random knowledge graph of the briefed KSGN shape (3 entity→entity, 1 entity→predicate,
/// 1 predicate→entity, 2 predicate→predicate types; 300-d features), ~5 % dense.
pub fn random_kg(n_classes: i64, n_predicates: i64, seed: i64) -> KnowledgeGraph {
    tch::manual_seed(seed);
    let (c, r1, d) = (n_classes as usize, n_predicates as usize + 1, 300);
    let m = |k: usize, rows: usize, cols: usize| {
        let len = (k * rows * cols) as i64;
        let v =
            Tensor::rand([len], (Kind::Float, Device::Cpu)) * Tensor::rand([len], (Kind::Float, Device::Cpu)).lt(0.05);
        Matrix3 { k, rows, cols, data: Vec::<f32>::try_from(v).unwrap_or_default() }
    };
    let et = |name: &str, source| EdgeType { name: name.into(), source };
    let emb = |rows: usize| {
        Vec::<f32>::try_from(Tensor::randn([(rows * d) as i64], (Kind::Float, Device::Cpu))).unwrap_or_default()
    };
    KnowledgeGraph {
        setting: ksgn_vocab::Setting::O160R26,
        variant: KgVariant::External,
        obj_obj: m(3, c, c),
        obj_pred: m(1, c, r1),
        pred_obj: m(1, r1, c),
        pred_pred: m(2, r1, r1),
        obj_obj_types: vec![
            et("vg_subject_object", EdgeSource::VisualGenome),
            et("vg_object_subject", EdgeSource::VisualGenome),
            et("conceptnet_related_to", EdgeSource::ConceptNet),
        ],
        obj_pred_types: vec![et("vg_subject_of", EdgeSource::VisualGenome)],
        pred_obj_types: vec![et("vg_predicate_object", EdgeSource::VisualGenome)],
        pred_pred_types: vec![et("category", EdgeSource::Manual), et("wordnet_wup", EdgeSource::WordNet)],
        obj_embedding: emb(c),
        pred_embedding: emb(r1),
        embedding_dim: d,
    }
}

/// Median seconds of `f` after one warm-up call: at least `min_runs` runs, then more until
/// `budget_s` has passed or `max_runs` is reached. Returns (median, runs).
fn median_time(min_runs: usize, max_runs: usize, budget_s: f64, mut f: impl FnMut()) -> (f64, usize) {
    f();
    let start = Instant::now();
    let mut times = Vec::new();
    while times.len() < min_runs || (times.len() < max_runs && start.elapsed().as_secs_f64() < budget_s) {
        let t = Instant::now();
        f();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(|a, b| a.total_cmp(b));
    (times[times.len() / 2], times.len())
}

fn training_loss(m: &dyn SceneGraphModel, b: &SceneBatch) -> Tensor {
    let out = m.forward_t(b, true);
    out.object_logits.cross_entropy_for_logits(&b.object_labels)
        + out.predicate_logits.binary_cross_entropy_with_logits::<Tensor>(
            &b.predicate_targets,
            None,
            None,
            tch::Reduction::Mean,
        )
}

/// Attainable fp32 GFLOP/s: median of a 2048² × 2048² matmul into a preallocated output.
fn matmul_peak() -> f64 {
    let a = Tensor::randn([2048i64, 2048], (Kind::Float, Device::Cpu));
    let b = Tensor::randn([2048i64, 2048], (Kind::Float, Device::Cpu));
    let out = Tensor::zeros([2048i64, 2048], (Kind::Float, Device::Cpu));
    let (t, _) = median_time(5, 20, 1.0, || {
        let _ = a.matmul_out(&out, &b);
    });
    2.0 * 2048f64.powi(3) / t / 1e9
}

/// PyTorch reference (reference-timings.md, measured in a different run): per (model, size)
/// train 1t, train 2t, inference 1t, inference 2t in ms.
fn pytorch_reference(kind: ModelKind, size: &str) -> Option<[f64; 4]> {
    Some(match (kind, size) {
        (ModelKind::Sgfn, "a") => [45.6, 33.4, 8.4, 6.2],
        (ModelKind::Sgfn, "b") => [115.6, 77.2, 34.4, 22.1],
        (ModelKind::Sgfn, "c") => [367.9, 212.7, 93.5, 60.4],
        (ModelKind::Sgpn, "a") => [116.7, 69.7, 42.8, 21.4],
        (ModelKind::Sgpn, "b") => [1422.6, 845.0, 536.1, 387.7],
        (ModelKind::Sgpn, "c") => [10044.6, 5043.5, 4498.9, 1862.1],
        _ => return None,
    })
}

struct Built {
    _vs: nn::VarStore,
    model: Box<dyn SceneGraphModel>,
    opt: nn::Optimizer,
    params: i64,
}

fn build(cfg: &ModelConfig, o: &BenchOptions, kg: &KnowledgeGraph) -> Built {
    tch::manual_seed(o.seed);
    let vs = nn::VarStore::new(Device::Cpu);
    let model = build_model(&vs.root(), cfg, o.n_classes, o.n_predicates, o.point_channels, Some(kg))
        .expect("bench model builds");
    let opt = nn::Adam::default().build(&vs, 1e-4).expect("Adam");
    let params = parameter_count(&vs);
    Built { _vs: vs, model, opt, params }
}

/// Runs the whole benchmark (about 2–3 minutes on 2 cores) and returns its Markdown section.
pub fn run(o: &BenchOptions) -> String {
    let old_threads = tch::get_num_threads();
    let machine::Cpu { model: cpu, mhz, avx512, cores: nproc, .. } = machine::cpu();
    let kg = random_kg(o.n_classes, o.n_predicates, o.seed);
    let mut md = String::new();
    let _ = writeln!(md, "## Models: SGPN, SGFN, KSGN (`ksgn-model`)\n");
    let _ = writeln!(
        md,
        "Machine: `nproc` = {nproc}, CPU `{cpu}` at {mhz:.0} MHz{}; libtorch (tch 0.26), CPU; seed {}; {} classes, {} predicates, xyz points. \
         Reference-config widths (KSGN: H = {}, T = {}, external KG of random values with 3+1+1+2 edge types, 300-d features). \
         Random inputs; each figure is the median of N runs after one warm-up (N ≥ {}, ≥ {} for size c, repeated for up to {:.1} s). \
         Train step = train-mode forward + CE/BCE loss + backward + Adam step; inference = eval-mode forward under `no_grad`.\n",
        if avx512 { ", AVX-512" } else { "" },
        o.seed,
        o.n_classes,
        o.n_predicates,
        ksgn::Config::default().hidden,
        ksgn::Config::default().steps,
        o.min_runs,
        o.min_runs_large,
        o.seconds_per_cell
    );

    // Peak FLOP/s: theoretical (2 FMA units × 16 f32 lanes × 2 FLOP × clock per core, an assumption
    // for AVX-512 server cores) and attainable (a large matmul, measured now).
    let lanes = if avx512 { 16.0 } else { 8.0 };
    let theo_core = 2.0 * lanes * 2.0 * mhz / 1e3;
    let mut peaks = Vec::new();
    for &t in &o.threads {
        tch::set_num_threads(t);
        peaks.push((t, matmul_peak()));
    }
    let _ = writeln!(md, "### CPU peak (fp32)\n");
    let _ = writeln!(md, "| threads | theoretical GFLOP/s (2 FMA × {lanes} lanes × 2 × clock × threads) | measured 2048³ matmul GFLOP/s |");
    let _ = writeln!(md, "|---|---|---|");
    for &(t, p) in &peaks {
        let _ = writeln!(md, "| {t} | {:.0} | {:.1} |", theo_core * t as f64, p);
    }

    // PointNet encoders alone (SGPN/KSGN widths: C → 64 → 128 → 256), matmul vs conv1d.
    let _ = writeln!(md, "\n### PointNet encoders (inference, no grad; widths C→64→128→256)\n");
    let _ = writeln!(md, "FLOPs = 2 · rows · Σ(d_in · d_out) of the three matmuls (bias/ReLU/max not counted). Baseline in this run: the same layers as `conv1d(k=1)`, the PyTorch reference's formulation.\n");
    let _ = writeln!(md, "| size | encoder | GFLOP | threads | matmul ms | GFLOP/s | % of measured peak | % of theoretical | conv1d ms | conv1d / matmul |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    let sgpn_cfg = ModelConfig::reference(ModelKind::Sgpn);
    for size in &SIZES {
        let b = random_scene(size, o.point_channels, o.n_classes, o.n_predicates, o.seed);
        tch::manual_seed(o.seed);
        let vs = nn::VarStore::new(Device::Cpu);
        let ModelConfig::Sgpn(c) = &sgpn_cfg else { unreachable!() };
        let sgpn = sgpn::Sgpn::new(&vs.root(), c, o.n_classes, o.n_predicates, o.point_channels);
        let [enc_obj, enc_union] = sgpn.encoders();
        for (name, enc, input, rows, pts) in [
            ("object", enc_obj, &b.object_points, size.objects, size.points),
            ("union", enc_union, &b.union_points, size.edges, size.union_points),
        ] {
            let gflop = enc.flops(rows, pts) as f64 / 1e9;
            for (&t, &(_, peak)) in o.threads.iter().zip(&peaks) {
                tch::set_num_threads(t);
                let (mm, _) = tch::no_grad(|| {
                    median_time(o.min_runs, o.max_runs, o.seconds_per_cell / 2.0, || drop(enc.forward(input)))
                });
                let (cv, _) = tch::no_grad(|| {
                    median_time(o.min_runs, o.max_runs, o.seconds_per_cell / 2.0, || drop(enc.forward_conv1d(input)))
                });
                let rate = gflop / mm;
                let _ = writeln!(
                    md,
                    "| {} | {name} | {gflop:.3} | {t} | {:.2} | {rate:.1} | {:.0} % | {:.0} % | {:.2} | {:.2} |",
                    size.name,
                    mm * 1e3,
                    100.0 * rate / peak,
                    100.0 * rate / (theo_core * t as f64),
                    cv * 1e3,
                    cv / mm
                );
            }
        }
    }

    // Whole models.
    let _ = writeln!(md, "\n### Whole models (reference widths), ms per scene\n");
    let _ = writeln!(md, "PyTorch columns: reference-timings.md (3DSSG `cvpr21` code, torch 2.13 eager, same machine kind, **measured in a different run**); ratio = PyTorch ms / ours (> 1: ours faster).\n");
    let _ = writeln!(md, "| model | params | size | threads | train step ms (N) | inference ms (N) | PyTorch train ms | train ratio | PyTorch inference ms | inference ratio |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for kind in ModelKind::ALL {
        let cfg = ModelConfig::reference(kind);
        let mut built = build(&cfg, o, &kg);
        for size in &SIZES {
            let b = random_scene(size, o.point_channels, o.n_classes, o.n_predicates, o.seed + 1);
            let min_runs = if size.name == "c" { o.min_runs_large } else { o.min_runs };
            for (ti, &t) in o.threads.iter().enumerate() {
                tch::set_num_threads(t);
                let (inf, n_inf) = tch::no_grad(|| {
                    median_time(min_runs, o.max_runs, o.seconds_per_cell, || drop(built.model.forward_t(&b, false)))
                });
                let Built { model, opt, .. } = &mut built;
                let (train, n_train) = median_time(min_runs, o.max_runs, o.seconds_per_cell, || {
                    let loss = training_loss(model.as_ref(), &b);
                    opt.backward_step(&loss);
                });
                let (ref_train, ref_inf) = match pytorch_reference(kind, size.name) {
                    Some(r) => (r[ti.min(1)], r[2 + ti.min(1)]),
                    None => (f64::NAN, f64::NAN),
                };
                let cell = |v: f64| {
                    if v.is_nan() {
                        "–".to_string()
                    } else {
                        format!("{v:.1}")
                    }
                };
                let ratio = |r: f64, ours: f64| {
                    if r.is_nan() {
                        "–".to_string()
                    } else {
                        format!("{:.2}", r / (ours * 1e3))
                    }
                };
                let _ = writeln!(
                    md,
                    "| {} | {:.2} M | {} | {t} | {:.1} ({n_train}) | {:.1} ({n_inf}) | {} | {} | {} | {} |",
                    kind.name(),
                    built.params as f64 / 1e6,
                    size.name,
                    train * 1e3,
                    inf * 1e3,
                    cell(ref_train),
                    ratio(ref_train, train),
                    cell(ref_inf),
                    ratio(ref_inf, inf)
                );
            }
        }
    }

    // Quick configs at size a (what training experiments on 2 cores use).
    let _ = writeln!(md, "\n### `ModelConfig::quick` at size a (train step)\n");
    let _ = writeln!(md, "| model | params | threads | train step ms | 1500 steps (s) |");
    let _ = writeln!(md, "|---|---|---|---|---|");
    let size = &SIZES[0];
    let b = random_scene(size, o.point_channels, o.n_classes, o.n_predicates, o.seed + 2);
    for kind in ModelKind::ALL {
        let mut built = build(&ModelConfig::quick(kind), o, &kg);
        for &t in &o.threads {
            tch::set_num_threads(t);
            let Built { model, opt, .. } = &mut built;
            let (train, _) = median_time(o.min_runs, o.max_runs, o.seconds_per_cell, || {
                let loss = training_loss(model.as_ref(), &b);
                opt.backward_step(&loss);
            });
            let _ = writeln!(
                md,
                "| {} | {:.3} M | {t} | {:.1} | {:.0} |",
                kind.name(),
                built.params as f64 / 1e6,
                train * 1e3,
                1500.0 * train
            );
        }
    }
    tch::set_num_threads(old_threads);
    md
}
