//! Timing of the three models of `ksgn-model` on random scenes of three sizes, the achieved
//! GFLOP/s of the PointNet encoders against the CPU's peak, and the optimizer step (fused Adam
//! against its tensor-op reference).
//!
//! Each thread count is measured by [`measure`] in its own `ksgn bench` child process (libtorch's
//! intra-op threads set before any tensor work), which returns a [`ThreadRun`]; [`render`] turns
//! the runs into the Markdown section. Every cell reports min / median / max of its timed runs
//! after warm-ups ([`Plan`]). The PyTorch reference figures are from another run and are shown
//! with their date only, never as a ratio.

use ksgn_kg_build::{KgVariant, KnowledgeGraph, Matrix3};
use ksgn_model::{build_model, ksgn, parameter_count, sgpn, ModelConfig, ModelKind, SceneBatch, SceneGraphModel};
use ksgn_plumbing::machine;
use ksgn_train::adam::Adam;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::time::Instant;
use tch::{nn, Device, Kind, Tensor};

/// One benchmark scene size.
#[derive(Debug, Clone, Copy)]
pub struct SceneSize {
    pub name: &'static str,
    pub objects: i64,
    pub edges: i64,
    pub points: i64,
    pub union_points: i64,
}

/// The three sizes of docs/reference-implementations.md §7: a 3DSSG training sub-graph, a scan, a
/// large scan.
pub const SIZES: [SceneSize; 3] = [
    SceneSize { name: "a", objects: 9, edges: 72, points: 128, union_points: 256 },
    SceneSize { name: "b", objects: 30, edges: 300, points: 256, union_points: 512 },
    SceneSize { name: "c", objects: 80, edges: 1500, points: 256, union_points: 512 },
];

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

/// A random knowledge graph of the trained graph's shape (its edge types,
/// `ksgn_kg_build::external_edge_types`: 3 entity→entity, 2 entity→predicate, 2
/// predicate→entity, 2 predicate→predicate; 300-d features), ~5 % dense.
pub fn random_kg(n_classes: i64, n_predicates: i64, seed: i64) -> KnowledgeGraph {
    tch::manual_seed(seed);
    let (c, r1, d) = (n_classes as usize, n_predicates as usize + 1, 300);
    let m = |k: usize, rows: usize, cols: usize| {
        let len = (k * rows * cols) as i64;
        let v =
            Tensor::rand([len], (Kind::Float, Device::Cpu)) * Tensor::rand([len], (Kind::Float, Device::Cpu)).lt(0.05);
        Matrix3 { k, rows, cols, data: Vec::<f32>::try_from(v).unwrap_or_default() }
    };
    let emb = |rows: usize| {
        Vec::<f32>::try_from(Tensor::randn([(rows * d) as i64], (Kind::Float, Device::Cpu))).unwrap_or_default()
    };
    // The trained graph's edge types (their counts are the blocks' K).
    let [oo, op, po, pp] = ksgn_kg_build::external_edge_types();
    let blocks =
        [(m(oo.len(), c, c), oo), (m(op.len(), c, r1), op), (m(po.len(), r1, c), po), (m(pp.len(), r1, r1), pp)];
    KnowledgeGraph::new(ksgn_vocab::Setting::O160R26, KgVariant::External, blocks, [emb(c), emb(r1)], d)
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

/// How many runs each cell gets, and at which sizes and widths.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Plan {
    /// Quick: size a only, `ModelConfig::quick` widths, 1 warm-up + 3 timed runs (a smoke test
    /// of the bench, seconds); otherwise reference widths at a, b, c.
    pub quick: bool,
    pub warmups: usize,
    pub runs: usize,
    /// Size c's whole-model cells (SGPN and KSGN steps take seconds there).
    pub warmups_large: usize,
    pub runs_large: usize,
}

impl Plan {
    pub fn new(quick: bool) -> Plan {
        if quick {
            Plan { quick, warmups: 1, runs: 3, warmups_large: 1, runs_large: 3 }
        } else {
            Plan { quick, warmups: 5, runs: 30, warmups_large: 2, runs_large: 5 }
        }
    }

    fn sizes(&self) -> &'static [SceneSize] {
        if self.quick {
            &SIZES[..1]
        } else {
            &SIZES
        }
    }

    fn model_config(&self, kind: ModelKind) -> ModelConfig {
        if self.quick {
            ModelConfig::quick(kind)
        } else {
            ModelConfig::reference(kind)
        }
    }

    fn counts(&self, size: &SceneSize) -> (usize, usize) {
        if size.name == "c" {
            (self.warmups_large, self.runs_large)
        } else {
            (self.warmups, self.runs)
        }
    }
}

/// Fixed inputs of the section.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct BenchOptions {
    /// The whole-model rows run on CUDA device `N` (`--device cuda:N`); `None`: the CPU. The
    /// encoder, optimizer and peak rows are CPU rows either way.
    pub cuda: Option<usize>,
    pub seed: i64,
    pub n_classes: i64,
    pub n_predicates: i64,
    pub point_channels: i64,
    pub plan: Plan,
}

impl BenchOptions {
    pub fn new(seed: i64, quick: bool) -> BenchOptions {
        BenchOptions { cuda: None, seed, n_classes: 160, n_predicates: 26, point_channels: 3, plan: Plan::new(quick) }
    }

    /// Where the whole-model rows run.
    pub fn device(&self) -> Device {
        self.cuda.map_or(Device::Cpu, Device::Cuda)
    }
}

/// The timed runs of one cell, in milliseconds, in the order they ran.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Timing {
    pub warmups: usize,
    pub ms: Vec<f64>,
}

impl Timing {
    /// `f` run `warmups` times untimed, then `runs` times timed.
    pub fn measure(warmups: usize, runs: usize, mut f: impl FnMut()) -> Timing {
        for _ in 0..warmups {
            f();
        }
        let ms = (0..runs.max(1))
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        Timing { warmups, ms }
    }

    fn sorted(&self) -> Vec<f64> {
        let mut v = self.ms.clone();
        v.sort_by(|a, b| a.total_cmp(b));
        v
    }

    pub fn min(&self) -> f64 {
        self.sorted()[0]
    }

    /// The middle run (the mean of the two middle ones for an even count).
    pub fn median(&self) -> f64 {
        let v = self.sorted();
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        }
    }

    pub fn max(&self) -> f64 {
        self.sorted()[self.ms.len() - 1]
    }

    /// `min / median / max (N)` in ms with the given decimals.
    fn cell(&self, decimals: usize) -> String {
        format!("{:.d$} / {:.d$} / {:.d$} ({})", self.min(), self.median(), self.max(), self.ms.len(), d = decimals)
    }
}

/// One encoder at one size.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EncoderRow {
    pub size: String,
    pub encoder: String,
    pub gflop: f64,
    pub matmul: Timing,
    pub conv1d: Timing,
}

/// One model at one size.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelRow {
    pub model: String,
    pub params: i64,
    pub size: String,
    pub train_step: Timing,
    pub inference: Timing,
}

/// The optimizer step alone for one model at quick widths.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OptimizerRow {
    pub model: String,
    pub params: i64,
    pub fused: Timing,
    pub reference: Timing,
}

/// Everything one child process measured at one thread count.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ThreadRun {
    pub threads: i32,
    /// The child's own settings (`ksgn_plumbing::numerics`), `None` when it was not tuned.
    pub flush_denormals: Option<bool>,
    pub heap_only_allocations: Option<bool>,
    pub load_start: String,
    pub load_end: String,
    /// Median GFLOP/s of an n³ fp32 matmul (n in `peak_n`).
    pub peak_gflops: f64,
    pub peak_n: i64,
    pub encoders: Vec<EncoderRow>,
    pub models: Vec<ModelRow>,
    pub optimizer: Vec<OptimizerRow>,
}

/// Warm-ups and timed runs of each optimizer-step cell, quick or not.
pub const OPTIMIZER_WARMUPS: usize = 5;
pub const OPTIMIZER_RUNS: usize = 30;

fn matmul_gflops(n: i64, plan: &Plan) -> f64 {
    let a = Tensor::randn([n, n], (Kind::Float, Device::Cpu));
    let b = Tensor::randn([n, n], (Kind::Float, Device::Cpu));
    let out = Tensor::zeros([n, n], (Kind::Float, Device::Cpu));
    let t = Timing::measure(plan.warmups, plan.runs.min(10), || {
        let _ = a.matmul_out(&out, &b);
    });
    2.0 * (n as f64).powi(3) / (t.median() / 1e3) / 1e9
}

struct Built {
    vs: nn::VarStore,
    model: Box<dyn SceneGraphModel>,
}

fn build(cfg: &ModelConfig, o: &BenchOptions, kg: &KnowledgeGraph, device: Device) -> Built {
    tch::manual_seed(o.seed);
    let vs = nn::VarStore::new(device);
    let model = build_model(&vs.root(), cfg, o.n_classes, o.n_predicates, o.point_channels, Some(kg))
        .expect("bench model builds");
    Built { vs, model }
}

/// Measures every cell at the calling process's thread count, which must be set (and nothing
/// else timed) before: `ksgn bench` calls it in a fresh child per thread count.
pub fn measure(o: &BenchOptions, threads: i32) -> ThreadRun {
    let load_start = machine::load_average();
    let plan = o.plan;
    let kg = random_kg(o.n_classes, o.n_predicates, o.seed);
    let peak_n = if plan.quick { 512 } else { 2048 };
    let peak_gflops = matmul_gflops(peak_n, &plan);

    // PointNet encoders alone (SGPN widths), matmul vs conv1d.
    let mut encoders = Vec::new();
    let ModelConfig::Sgpn(sgpn_cfg) = plan.model_config(ModelKind::Sgpn) else { unreachable!() };
    for size in plan.sizes() {
        let b = random_scene(size, o.point_channels, o.n_classes, o.n_predicates, o.seed);
        tch::manual_seed(o.seed);
        let vs = nn::VarStore::new(Device::Cpu);
        let sgpn = sgpn::Sgpn::new(&vs.root(), &sgpn_cfg, o.n_classes, o.n_predicates, o.point_channels);
        let [enc_obj, enc_union] = sgpn.encoders();
        let union_input = sgpn.union_encoder_input(&b.union_points);
        for (name, enc, input, rows, pts) in [
            ("object", enc_obj, &b.object_points, size.objects, size.points),
            ("union", enc_union, &union_input, size.edges, size.union_points),
        ] {
            let (w, r) = (plan.warmups, plan.runs);
            let matmul = tch::no_grad(|| Timing::measure(w, r, || drop(enc.forward(input))));
            let conv1d = tch::no_grad(|| Timing::measure(w, r, || drop(enc.forward_conv1d(input))));
            let gflop = enc.flops(rows, pts) as f64 / 1e9;
            encoders.push(EncoderRow { size: size.name.into(), encoder: name.into(), gflop, matmul, conv1d });
        }
    }

    // Whole models: the training's own optimizer (`ksgn_train::Adam`), as `ksgn train` steps.
    let mut models = Vec::new();
    let device = o.device();
    // A GPU runs asynchronously: each timed call ends when the device is done.
    let synced = |f: &mut dyn FnMut()| {
        f();
        if let Device::Cuda(i) = device {
            tch::Cuda::synchronize(i as i64);
        }
    };
    for kind in ModelKind::ALL {
        let built = build(&plan.model_config(kind), o, &kg, device);
        let mut adam = Adam::new(&built.vs, 1e-4);
        let params = parameter_count(&built.vs);
        for size in plan.sizes() {
            let b = random_scene(size, o.point_channels, o.n_classes, o.n_predicates, o.seed + 1).to_device(device);
            let (w, r) = plan.counts(size);
            let inference =
                tch::no_grad(|| Timing::measure(w, r, || synced(&mut || drop(built.model.forward_t(&b, false)))));
            let train_step = Timing::measure(w, r, || {
                synced(&mut || {
                    adam.zero_grad();
                    training_loss(built.model.as_ref(), &b).backward();
                    adam.step();
                })
            });
            models.push(ModelRow { model: kind.name().into(), params, size: size.name.into(), train_step, inference });
        }
    }

    // The optimizer step alone at quick widths (what the study trains), fused against the
    // tensor-op chain, on the gradients of one real step.
    let mut optimizer = Vec::new();
    let b = random_scene(&SIZES[0], o.point_channels, o.n_classes, o.n_predicates, o.seed + 2);
    for kind in ModelKind::ALL {
        let built = build(&ModelConfig::quick(kind), o, &kg, Device::Cpu);
        let mut adam = Adam::new(&built.vs, 1e-4);
        adam.zero_grad();
        training_loss(built.model.as_ref(), &b).backward();
        // Milliseconds each, so the full counts even under `--quick`.
        let (w, r) = (OPTIMIZER_WARMUPS, OPTIMIZER_RUNS);
        let fused = Timing::measure(w, r, || adam.step());
        let reference = Timing::measure(w, r, || adam.step_reference());
        let params = parameter_count(&built.vs);
        optimizer.push(OptimizerRow { model: kind.name().into(), params, fused, reference });
    }

    let tuning = ksgn_plumbing::numerics::process_tuning();
    ThreadRun {
        threads,
        flush_denormals: tuning.map(|t| t.flush_denormals),
        heap_only_allocations: tuning.map(|t| t.heap_only_allocations),
        load_start,
        load_end: machine::load_average(),
        peak_gflops,
        peak_n,
        encoders,
        models,
        optimizer,
    }
}

/// PyTorch reference medians (3DSSG `cvpr21` code, torch 2.13 eager, glibc allocator fix as in
/// `ksgn_plumbing::numerics`), ms, measured in **another run** (docs/reference-implementations.md
/// §7), 2026-12-15, same machine kind. Per (model, size): train 1 thr, train 2 thr, inference 1
/// thr, inference 2 thr.
pub const PYTORCH_REFERENCE_DATE: &str = "2026-12-15";
fn pytorch_reference(model: &str, size: &str) -> Option<[f64; 4]> {
    Some(match (model, size) {
        ("SGFN", "a") => [42.3, 31.4, 7.8, 6.3],
        ("SGFN", "b") => [103.7, 69.3, 29.1, 17.0],
        ("SGFN", "c") => [338.4, 209.9, 97.4, 54.2],
        ("SGPN", "a") => [125.6, 67.7, 40.3, 19.9],
        ("SGPN", "b") => [843.2, 445.9, 293.9, 153.6],
        ("SGPN", "c") => [4006.7, 2069.5, 1481.6, 717.6],
        _ => return None,
    })
}

fn flag(v: Option<bool>) -> &'static str {
    match v {
        Some(true) => "on",
        Some(false) => "off",
        None => "not set",
    }
}

/// The Markdown section from the runs of [`measure`], one per thread count.
pub fn render(o: &BenchOptions, runs: &[ThreadRun]) -> String {
    let plan = o.plan;
    let machine::Cpu { model: cpu, mhz, avx512, cores: nproc, .. } = machine::cpu();
    let mut md = String::new();
    let _ = writeln!(md, "## Models: SGPN, SGFN, KSGN (`ksgn-model`)\n");
    let _ = writeln!(
        md,
        "Machine: `nproc` = {nproc}, CPU `{cpu}` at {mhz:.0} MHz{}; libtorch (tch 0.26); whole-model rows on {}, every other row on the CPU; precision fp32; seed {}; {} classes, {} predicates, xyz points. \
         {} widths{}. Random inputs. Every cell: min / median / max ms of N timed runs after {} warm-ups \
         (size c's whole-model cells: {} runs after {} warm-ups), each thread count in a fresh process. \
         Train step = zero_grad + train-mode forward + CE/BCE loss + backward + `ksgn_train::Adam` step; inference = eval-mode forward under `no_grad`.\n",
        if avx512 { ", AVX-512" } else { "" },
        match o.cuda {
            None => "the CPU".to_string(),
            Some(i) => format!("CUDA device {i} (each timed call synchronised)"),
        },
        o.seed,
        o.n_classes,
        o.n_predicates,
        if plan.quick { "`ModelConfig::quick`" } else { "Reference-config" },
        if plan.quick {
            ", size a only (`--quick`: a smoke test of the bench, not a benchmark)".to_string()
        } else {
            format!(
                " (KSGN: H = {}, T = {}, external KG of random values with 3+1+1+2 edge types, 300-d features)",
                ksgn::Config::default().hidden,
                ksgn::Config::default().steps
            )
        },
        plan.warmups,
        plan.runs_large,
        plan.warmups_large,
    );
    let _ = writeln!(md, "| threads | flush-to-zero | heap-only allocations | load average start → end |");
    let _ = writeln!(md, "|---|---|---|---|");
    for r in runs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} → {} |",
            r.threads,
            flag(r.flush_denormals),
            flag(r.heap_only_allocations),
            r.load_start,
            r.load_end
        );
    }

    // Peak FLOP/s: theoretical (2 FMA units × lanes × 2 FLOP × clock per core, an assumption for
    // AVX-512 server cores) and attainable (a large matmul, measured now).
    let lanes = if avx512 { 16.0 } else { 8.0 };
    let theo_core = 2.0 * lanes * 2.0 * mhz / 1e3;
    let _ = writeln!(md, "\n### CPU peak (fp32)\n");
    let _ = writeln!(
        md,
        "| threads | theoretical GFLOP/s (2 FMA × {lanes} lanes × 2 × clock × threads) | measured n³ matmul GFLOP/s (median) | n |"
    );
    let _ = writeln!(md, "|---|---|---|---|");
    for r in runs {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {:.1} | {} |",
            r.threads,
            theo_core * r.threads as f64,
            r.peak_gflops,
            r.peak_n
        );
    }

    let _ = writeln!(md, "\n### PointNet encoders (inference, no grad; SGPN widths)\n");
    let _ = writeln!(md, "FLOPs = 2 · rows · Σ(d_in · d_out) of the three matmuls (bias/ReLU/max not counted); GFLOP/s from the median. Baseline in the same process: the same layers as `conv1d(k=1)`, the PyTorch reference's formulation.\n");
    let _ = writeln!(md, "| size | encoder | GFLOP | threads | matmul ms (N) | GFLOP/s | % of measured peak | % of theoretical | conv1d ms (N) | conv1d / matmul (medians) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for i in 0..runs.first().map_or(0, |r| r.encoders.len()) {
        for r in runs {
            let e = &r.encoders[i];
            let rate = e.gflop / (e.matmul.median() / 1e3);
            let _ = writeln!(
                md,
                "| {} | {} | {:.3} | {} | {} | {rate:.1} | {:.0} % | {:.0} % | {} | {:.2} |",
                e.size,
                e.encoder,
                e.gflop,
                r.threads,
                e.matmul.cell(2),
                100.0 * rate / r.peak_gflops,
                100.0 * rate / (theo_core * r.threads as f64),
                e.conv1d.cell(2),
                e.conv1d.median() / e.matmul.median()
            );
        }
    }

    let _ = writeln!(md, "\n### Whole models, ms per scene\n");
    let _ = writeln!(md, "| model | params | size | threads | train step ms (N) | inference ms (N) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for i in 0..runs.first().map_or(0, |r| r.models.len()) {
        for r in runs {
            let m = &r.models[i];
            let _ = writeln!(
                md,
                "| {} | {:.2} M | {} | {} | {} | {} |",
                m.model,
                m.params as f64 / 1e6,
                m.size,
                r.threads,
                m.train_step.cell(1),
                m.inference.cell(1)
            );
        }
    }
    if !plan.quick {
        let _ = writeln!(
            md,
            "\nPyTorch reference medians, **from another run** ({PYTORCH_REFERENCE_DATE}: 3DSSG `cvpr21` code, torch 2.13 eager, \
             the same allocator setting, same machine kind; setup in `docs/reference-implementations.md` §7). Context only: they were not measured in this window, so no ratio against them is given.\n"
        );
        let _ = writeln!(md, "| model | size | train 1 thr | train 2 thr | inference 1 thr | inference 2 thr |");
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for model in ["SGFN", "SGPN"] {
            for size in &SIZES {
                if let Some([t1, t2, i1, i2]) = pytorch_reference(model, size.name) {
                    let _ = writeln!(md, "| {model} | {} | {t1:.1} | {t2:.1} | {i1:.1} | {i2:.1} |", size.name);
                }
            }
        }
    }

    let _ = writeln!(md, "\n### Optimizer step alone (`ModelConfig::quick`, gradients of one size-a step)\n");
    let _ = writeln!(md, "Fused: `Adam::step` (one pass per variable); reference: `Adam::step_reference` (the tensor-op chain it replaced), in the same process; {OPTIMIZER_RUNS} runs after {OPTIMIZER_WARMUPS} warm-ups.\n");
    let _ =
        writeln!(md, "| model | params | threads | fused ms (N) | tensor-op ms (N) | tensor-op / fused (medians) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for i in 0..runs.first().map_or(0, |r| r.optimizer.len()) {
        for r in runs {
            let a = &r.optimizer[i];
            let _ = writeln!(
                md,
                "| {} | {:.3} M | {} | {} | {} | {:.2} |",
                a.model,
                a.params as f64 / 1e6,
                r.threads,
                a.fused.cell(3),
                a.reference.cell(3),
                a.reference.median() / a.fused.median()
            );
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_statistics_are_min_median_max_of_the_runs() {
        let t = Timing { warmups: 0, ms: vec![3.0, 1.0, 2.0, 10.0] };
        assert_eq!((t.min(), t.median(), t.max()), (1.0, 2.5, 10.0));
        let t = Timing { warmups: 0, ms: vec![5.0, 1.0, 2.0] };
        assert_eq!((t.min(), t.median(), t.max()), (1.0, 2.0, 5.0));
        assert_eq!(t.cell(1), "1.0 / 2.0 / 5.0 (3)");
    }

    /// The PyTorch figures appear with their date and the other-run note, and no column of the
    /// section sets them against this run's times.
    #[test]
    fn reference_figures_are_dated_context_without_ratios() {
        let t = |ms: f64| Timing { warmups: 5, ms: vec![ms, ms * 1.1, ms * 0.9] };
        let models = ["SGPN", "SGFN"]
            .iter()
            .flat_map(|m| {
                SIZES.iter().map(move |s| ModelRow {
                    model: m.to_string(),
                    params: 1000,
                    size: s.name.into(),
                    train_step: t(10.0),
                    inference: t(2.0),
                })
            })
            .collect();
        let run = ThreadRun {
            threads: 1,
            flush_denormals: Some(true),
            heap_only_allocations: Some(false),
            load_start: "0.10".into(),
            load_end: "0.20".into(),
            peak_gflops: 100.0,
            peak_n: 2048,
            encoders: vec![],
            models,
            optimizer: vec![OptimizerRow { model: "SGFN".into(), params: 10, fused: t(1.0), reference: t(2.0) }],
        };
        let md = render(&BenchOptions::new(7, false), &[run]);
        assert!(md.contains(&format!("**from another run** ({PYTORCH_REFERENCE_DATE}")), "{md}");
        assert!(md.contains("| SGPN | c | 4006.7 | 2069.5 | 1481.6 | 717.6 |"), "{md}");
        assert!(md.contains("| 1 | on | off | 0.10 → 0.20 |"), "{md}");
        // Only same-process comparisons are ratios: neither the whole-model table nor the
        // reference table has a column that divides one by the other.
        assert!(md.contains("\n| model | params | size | threads | train step ms (N) | inference ms (N) |\n"), "{md}");
        assert!(
            md.contains("\n| model | size | train 1 thr | train 2 thr | inference 1 thr | inference 2 thr |\n"),
            "{md}"
        );
        assert!(md.contains("| SGFN | 0.00 M | a | 1 | 9.0 / 10.0 / 11.0 (3) | 1.8 / 2.0 / 2.2 (3) |"), "{md}");
    }
}
