//! Where a training iteration's time goes, per model, at the study's quick widths on the study's
//! sub-graphs: sub-graph sampling, batch assembly, the forward pass by component
//! ([`ksgn_model::profile`]: PointNets, other encoders, message passing, knowledge-graph steps,
//! readout; the loss is the rest of the forward), backward, and the optimizer step (zero_grad +
//! `ksgn_train::Adam::step`); each component's forward FLOPs (counted from the layer shapes,
//! [`ksgn_model::EncodedForward::forward_flops`]) against its time.
//!
//! Inputs: synthetic rooms of the default generator (setting O160R26), prepared as the quick
//! preset prepares them (P = 128, Pu = 256), sub-graphs drawn as training draws them
//! (`SubgraphConfig::default`), the same sequence for every model. Models are randomly
//! initialised (`ModelConfig::quick`); KSGN uses the external-KG path with a random knowledge
//! graph of the real shapes ([`crate::model::random_kg`]). The steps train as `ksgn train` steps
//! (the quick preset's `OptimConfig`, the training's own loss and Adam).

use anyhow::Context;
use ksgn_model::{build_model, profile, EncodedForward, ModelConfig, ModelKind, SceneBatch, SceneShape};
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::prep::{GroundTruth, SampleBuilder};
use ksgn_pointcloud::subgraph::{sample_subgraph, SubgraphConfig};
use ksgn_pointcloud::PointCloud;
use ksgn_synth::{generate_scan, SceneStatistics, SynthConfig};
use ksgn_train::adam::Adam;
use ksgn_train::engine::{scene_losses, training_forward};
use ksgn_vocab::{SceneSample, Setting};
use rand::SeedableRng;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct ProfileOptions {
    pub seed: u64,
    /// Synthetic rooms the sub-graphs are drawn from.
    pub scans: usize,
    /// Untimed steps first (allocator and caches warm).
    pub warmups: usize,
    /// Timed steps per model.
    pub steps: usize,
    /// libtorch thread counts, each measured in this process in turn.
    pub threads: Vec<i32>,
}

impl Default for ProfileOptions {
    fn default() -> Self {
        ProfileOptions { seed: 7, scans: 4, warmups: 20, steps: 200, threads: vec![1, 2] }
    }
}

/// Stages of a step other than the forward's components.
pub const SAMPLING: &str = "sub-graph sampling";
pub const BATCH: &str = "batch assembly";
pub const LOSS: &str = "loss (rest of the forward)";
pub const BACKWARD: &str = "backward";
pub const OPTIMIZER: &str = "optimizer (zero_grad + Adam step)";

/// Seconds and forward FLOPs summed over the timed steps, per stage, in the order of a step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepProfile {
    pub model: &'static str,
    pub threads: i32,
    pub steps: usize,
    pub objects: usize,
    pub edges: usize,
    /// `(stage, seconds, forward FLOPs)`; FLOPs 0 where not counted.
    pub stages: Vec<(&'static str, f64, f64)>,
}

impl StepProfile {
    fn add(&mut self, stage: &'static str, seconds: f64, flops: f64) {
        match self.stages.iter_mut().find(|s| s.0 == stage) {
            Some(s) => {
                s.1 += seconds;
                s.2 += flops;
            }
            None => self.stages.push((stage, seconds, flops)),
        }
    }

    /// Mean milliseconds of a whole step.
    pub fn step_ms(&self) -> f64 {
        self.stages.iter().map(|s| s.1).sum::<f64>() * 1e3 / self.steps.max(1) as f64
    }

    /// Forward FLOPs of all components of the timed steps.
    pub fn forward_flops(&self) -> f64 {
        self.stages.iter().map(|s| s.2).sum()
    }
}

/// The training samples: default-generator rooms with their labels and tuples, prepared at the
/// quick preset's sizes.
fn training_scans(o: &ProfileOptions) -> anyhow::Result<Vec<SceneSample>> {
    let cfg = SynthConfig::preset("default").expect("preset exists");
    let prep = PrepConfig { points_per_object: 128, points_per_union: 256, ..PrepConfig::default() };
    let mut builder = SampleBuilder::new(&prep)?;
    (0..o.scans)
        .map(|i| {
            let scan = generate_scan(&SceneStatistics::embedded(), i, o.seed, &cfg)
                .with_context(|| format!("synthetic scan {i}"))?;
            let cloud = PointCloud::new(
                scan.vertices.iter().map(|v| v.position).collect(),
                None,
                scan.vertices.iter().map(|v| v.object_id as u32).collect(),
            );
            let labels: HashMap<u32, String> = scan.objects.iter().map(|o| (o.id, o.label.clone())).collect();
            let truth = GroundTruth { labels: Some(&labels), relationships: &scan.relationships };
            Ok(builder.build(&scan.scan_id, &cloud, &truth)?.sample)
        })
        .collect()
}

/// One model's timed steps at the current thread count.
fn profile_model(
    kind: ModelKind,
    scans: &[SceneSample],
    o: &ProfileOptions,
    threads: i32,
) -> anyhow::Result<StepProfile> {
    let labels = Setting::O160R26.labels();
    let (c, r) = (labels.n_classes() as i64, labels.n_predicates() as i64);
    tch::manual_seed(o.seed as i64);
    let kg = (kind == ModelKind::Ksgn).then(|| crate::model::random_kg(c, r, o.seed as i64));
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let model = build_model(&vs.root(), &ModelConfig::quick(kind), c, r, 3, kg.as_ref())?;
    let encoded: &dyn EncodedForward = model.encoded().context("the model has no encoder split")?;
    let optim = ksgn_run::config::OptimConfig::default();
    let mut adam = Adam::new(&vs, optim.learning_rate);
    let sub = SubgraphConfig::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(o.seed);
    let mut prof = StepProfile { model: kind.name(), threads, ..Default::default() };
    let (lambda, weighting) = (optim.lambda_obj, optim.class_weighting);
    for step in 0..o.warmups + o.steps {
        let timed = step >= o.warmups;
        let t = Instant::now();
        let sample = sample_subgraph(&scans[step % scans.len()], &sub, &mut rng);
        let sampling = t.elapsed().as_secs_f64();
        if sample.n_objects() == 0 {
            continue;
        }
        let t = Instant::now();
        let batch = SceneBatch::from_sample(&sample, tch::Device::Cpu);
        let assembly = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let ((out, deep), components) =
            profile::record(|| training_forward(model.as_ref(), &batch, lambda, weighting, None));
        let (total, _, _) = scene_losses(&out, &batch, lambda, weighting, None);
        let total = deep.map_or_else(|| total.shallow_clone(), |d| &total + d);
        let loss_value = total.double_value(&[]);
        let forward = t.elapsed().as_secs_f64();
        let t = Instant::now();
        adam.zero_grad();
        let zero = t.elapsed().as_secs_f64();
        let t = Instant::now();
        total.backward();
        let backward = t.elapsed().as_secs_f64();
        let t = Instant::now();
        adam.step();
        let optimizer = zero + t.elapsed().as_secs_f64();
        anyhow::ensure!(loss_value.is_finite(), "{}: non-finite loss at step {step}", kind.name());
        if !timed {
            continue;
        }
        let shape = SceneShape {
            n: sample.n_objects() as i64,
            e: sample.n_edges() as i64,
            p: sample.points_per_object as i64,
            pu: sample.points_per_union as i64,
        };
        let flops: HashMap<&str, f64> = encoded.forward_flops(shape).into_iter().collect();
        prof.steps += 1;
        prof.objects += sample.n_objects();
        prof.edges += sample.n_edges();
        prof.add(SAMPLING, sampling, 0.0);
        prof.add(BATCH, assembly, 0.0);
        let mut in_components = 0.0;
        for (name, secs) in components {
            in_components += secs;
            prof.add(name, secs, flops.get(name).copied().unwrap_or(0.0));
        }
        prof.add(LOSS, (forward - in_components).max(0.0), 0.0);
        // Backward ≈ twice the forward's GEMM FLOPs (input and weight gradients), a convention.
        let fwd: f64 = flops.values().sum();
        prof.add(BACKWARD, backward, 2.0 * fwd);
        prof.add(OPTIMIZER, optimizer, 0.0);
    }
    Ok(prof)
}

/// Runs every model at every thread count and returns the Markdown section.
pub fn run(o: &ProfileOptions) -> anyhow::Result<String> {
    let scans = training_scans(o)?;
    let mut profiles = Vec::new();
    for &th in &o.threads {
        tch::set_num_threads(th);
        for kind in ModelKind::ALL {
            eprintln!("[bench] profile: {}, {th} thread(s) ...", kind.name());
            profiles.push(profile_model(kind, &scans, o, th)?);
        }
    }
    Ok(render(o, &scans, &profiles))
}

/// The Markdown section of [`run`]'s profiles (pure: the figures come in).
pub fn render(o: &ProfileOptions, scans: &[SceneSample], profiles: &[StepProfile]) -> String {
    let mut md = String::from("## Training-step profile (`ksgn-model`, `ksgn-train`)\n\n");
    let objects: usize = scans.iter().map(|s| s.n_objects()).sum();
    let _ = writeln!(
        md,
        "{} default-generator rooms (O160R26, {objects} objects in all), prepared at the quick preset's P = 128, Pu = 256; \
         sub-graphs drawn as training draws them (`SubgraphConfig::default`), the same sequence for every model. \
         `ModelConfig::quick` widths, random initialisation (KSGN: external-KG path, random graph of the real shapes). \
         {} warm-up and {} timed training steps per model and thread count, in one process; figures are means per step. \
         Forward components are wall time between libtorch calls (`ksgn_model::profile`); GFLOP/s = the component's \
         matmul FLOPs (counted from the layer shapes, dense, 2 per multiply-add) / its time; backward FLOPs are taken \
         as 2× the forward's (a convention: input and weight gradients). Count of libtorch ops per step: not measured \
         (tch exposes no autograd-graph walk or op profiler).\n",
        scans.len(),
        o.warmups,
        o.steps
    );
    for p in profiles {
        let steps = p.steps.max(1) as f64;
        let step_ms = p.step_ms();
        let _ = writeln!(
            md,
            "\n**{}, {} thread(s)**: {:.2} ms per step ({:.1} objects, {:.1} edges per sub-graph on average), forward \
             {:.1} MFLOP per step.\n",
            p.model,
            p.threads,
            step_ms,
            p.objects as f64 / steps,
            p.edges as f64 / steps,
            p.forward_flops() / steps / 1e6
        );
        md.push_str("| stage | ms per step | share | MFLOP per step | GFLOP/s |\n|---|---|---|---|---|\n");
        for (stage, secs, flops) in &p.stages {
            let ms = secs * 1e3 / steps;
            let rate = if *flops > 0.0 { format!("{:.1}", flops / secs / 1e9) } else { "–".into() };
            let mflop = if *flops > 0.0 { format!("{:.2}", flops / steps / 1e6) } else { "–".into() };
            let _ = writeln!(md, "| {stage} | {ms:.3} | {:.1} % | {mflop} | {rate} |", 100.0 * ms / step_ms.max(1e-12));
        }
    }
    let ratio = |th: i32| {
        let find = |m: &str| profiles.iter().find(|p| p.model == m && p.threads == th).map(|p| p.step_ms());
        Some(find("KSGN")? / find("SGFN")?)
    };
    let ratios: Vec<String> =
        o.threads.iter().filter_map(|&th| ratio(th).map(|r| format!("{r:.2}× at {th} thread(s)"))).collect();
    if !ratios.is_empty() {
        let _ = writeln!(md, "\nKSGN / SGFN step time on the same sub-graphs: {}.", ratios.join(", "));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forward FLOPs of a tiny SGPN, counted by hand from its layer shapes, and the
    /// components' split: KSGN without a graph has no knowledge-graph FLOPs, with one it has.
    #[test]
    fn flop_counts_follow_the_layer_shapes() {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let cfg = ModelConfig::Sgpn(ksgn_model::sgpn::Config {
            point_widths: vec![8],
            object_dim: 4,
            edge_dim: 4,
            gcn_hidden: 4,
            gcn_layers: 1,
            classifier_widths: [4, 4],
            classifier_dropout: 0.0,
            mask_encoding: Default::default(),
        });
        let m = build_model(&vs.root(), &cfg, 5, 2, 3, None).unwrap();
        let shape = SceneShape { n: 2, e: 3, p: 10, pu: 6 };
        let f: HashMap<&str, f64> = m.encoded().unwrap().forward_flops(shape).into_iter().collect();
        // PointNets: objects 2·10 points × 2(3·8 + 8·4), unions 3·6 points × 2(4·8 + 8·4).
        assert_eq!(f[profile::POINTNETS], (20 * 2 * (24 + 32) + 18 * 2 * (32 + 32)) as f64);
        // TripletGCN: nn1 [12 → 4 → 12] per edge, nn2 [4 → 4 → 4] per node.
        assert_eq!(f[profile::MESSAGE_PASSING], (3 * 2 * (48 + 48) + 2 * 2 * (16 + 16)) as f64);
        // Heads [4 → 4 → 4 → 5] per object, [4 → 4 → 4 → 2] per edge.
        assert_eq!(f[profile::READOUT], (2 * 2 * (16 + 16 + 20) + 3 * 2 * (16 + 16 + 8)) as f64);

        let ksgn = |mode| {
            let vs = tch::nn::VarStore::new(tch::Device::Cpu);
            let c = ksgn_model::ksgn::Config { kg_mode: mode, ..ksgn_model::ksgn::Config::quick() };
            let kg = crate::model::random_kg(160, 26, 1);
            let m = build_model(&vs.root(), &ModelConfig::Ksgn(c), 160, 26, 3, Some(&kg)).unwrap();
            m.encoded().unwrap().forward_flops(SceneShape { n: 9, e: 72, p: 128, pu: 256 })
        };
        let (none, external) = (ksgn(ksgn_model::KgMode::None), ksgn(ksgn_model::KgMode::External));
        let get = |v: &[(&str, f64)], k: &str| v.iter().find(|x| x.0 == k).map_or(0.0, |x| x.1);
        assert_eq!(get(&none, profile::KNOWLEDGE_GRAPH), 0.0);
        assert!(get(&external, profile::KNOWLEDGE_GRAPH) > 0.0);
        assert_eq!(get(&none, profile::POINTNETS), get(&external, profile::POINTNETS));
    }

    #[test]
    fn the_section_shows_every_stage_and_the_ksgn_sgfn_ratio() {
        let p = |model, ms: f64| StepProfile {
            model,
            threads: 2,
            steps: 2,
            objects: 18,
            edges: 100,
            stages: vec![(SAMPLING, 0.0002, 0.0), (profile::POINTNETS, ms * 1e-3, 4e7), (BACKWARD, ms * 1e-3, 8e7)],
        };
        let o = ProfileOptions { threads: vec![2], ..Default::default() };
        let md = render(&o, &[], &[p("SGFN", 2.0), p("KSGN", 8.0)]);
        // KSGN: 8.1 ms per step, of which 4 ms PointNets at 2e7 FLOP each.
        assert!(md.contains("| PointNets | 4.000 | 49.4 % | 20.00 | 5.0 |"), "{md}");
        assert!(md.contains("| sub-graph sampling | 0.100 | 1.2 % | – | – |"), "{md}");
        assert!(md.contains("KSGN / SGFN step time on the same sub-graphs: 3.86× at 2 thread(s)"), "{md}");
    }
}
