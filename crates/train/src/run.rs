//! One training run from a [`TrainConfig`], and the evaluation of a finished run's checkpoint.

use crate::engine::{self, LoopHooks, ModelFactory, Progress, SceneSampler};
use crate::error::{Result, TrainError};
use crate::validate::{predict_scans, EvalValidator};
use ksgn_eval::{EvalConfig, Metrics};
use ksgn_kg_build::KnowledgeGraph;
use ksgn_model::Precision;
use ksgn_run::checkpoint::TrainState;
use ksgn_run::{build_run_model, load_knowledge_graph, load_model, open_dataset, run_identity, Expect, TrainConfig};
use ksgn_vocab::formats::Split;
use ksgn_vocab::SceneSample;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use tch::nn;

/// Options of a run besides its config.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub resume: bool,
    pub progress: Progress,
    /// Stops the run at the next iteration, saving its last checkpoint (a signal handler's flag).
    pub stop: Option<&'static std::sync::atomic::AtomicBool>,
    /// With `resume`: a finished run may be given more iterations (`optim.iterations` larger
    /// than the saved config's; everything else must agree).
    pub extend: bool,
    /// Where to train (not part of the config: a run moves between machines; the CPU by default).
    pub device: ksgn_model::DeviceChoice,
}

/// What a finished (or already finished) run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub run_dir: PathBuf,
    pub state: TrainState,
    pub parameters: i64,
    /// Stopped by `RunOptions::stop` before the end of its budget (the last checkpoint holds it).
    pub interrupted: bool,
    /// A resumed run that had already finished its budget: nothing was trained.
    pub already_finished: bool,
}

impl RunSummary {
    pub fn describe(&self) -> String {
        let s = &self.state;
        if self.interrupted {
            return format!(
                "{}: interrupted at iteration {}; the last checkpoint holds it (resume with --resume)",
                self.run_dir.display(),
                s.iteration
            );
        }
        format!(
            "{}: {} iterations{}, best validation {} at iteration {} ({} parameters, {:.0} s)",
            self.run_dir.display(),
            s.iteration,
            if s.stopped_early { " (stopped early)" } else { "" },
            s.best_value.map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into()),
            s.best_iteration.map(|i| i.to_string()).unwrap_or_else(|| "-".into()),
            self.parameters,
            s.wall_s
        )
    }
}

fn model_factory<'a>(cfg: &'a TrainConfig, kg: Option<&'a KnowledgeGraph>) -> Box<ModelFactory<'a>> {
    Box::new(move |p: &nn::Path| Ok(build_run_model(cfg, kg, p)?))
}

/// Trains one run: writes `config.toml`, `metrics.csv` and `checkpoints/` into `cfg.out`. A
/// finished run is returned as is; an unfinished one needs `resume`.
pub fn train(cfg: &TrainConfig, opts: &RunOptions) -> Result<RunSummary> {
    // First: a device this machine lacks is refused before the run directory is touched.
    let device = opts.device.resolve()?;
    tch::set_num_threads(cfg.threads.max(1) as i32);
    // Before the run directory is written: a prep cache prepared otherwise than `cfg.prep` is
    // refused here, so a config.toml states the samples its run trained on.
    // A run directory that exists is locked first: a second trainer on it is refused as such,
    // whatever else is wrong with its command.
    let lock = |dir: &Path| ksgn_plumbing::lock_run_dir(dir).map_err(ksgn_run::RunError::from);
    let held = if cfg.out.is_dir() { Some(lock(&cfg.out)?) } else { None };
    let ds = open_dataset(cfg, &cfg.out, opts.progress != Progress::Hidden)?;
    ksgn_plumbing::create_dir_all(&cfg.out)?;
    let _lock = match held {
        Some(l) => l,
        None => lock(&cfg.out)?,
    };
    let config_path = cfg.out.join("config.toml");
    if opts.resume && config_path.exists() {
        let saved = TrainConfig::load(&config_path)?;
        resume_conflict(&saved, cfg, opts.extend)?;
    }
    // A resumed run's config.toml is rewritten (an extended budget) only once the loop has read
    // its checkpoint: a resume refused for a bad checkpoint leaves the run as it was.
    let resuming = opts.resume && config_path.exists();
    let before = match resuming {
        true => ksgn_run::checkpoint::current(&cfg.out, ksgn_run::checkpoint::CheckpointKind::Last)?
            .map(|d| ksgn_run::checkpoint::read_state(&d))
            .transpose()?,
        false => None,
    };
    if !resuming {
        cfg.save(&config_path)?;
    }
    let train_scans = ds.load_split(Split::Train)?;
    let val_scans = ds.load_split(Split::Validation)?;
    let kg = load_knowledge_graph(cfg, &cfg.out)?;
    let identity = run_identity(cfg, &cfg.out)?;
    let factory = model_factory(cfg, kg.as_ref());
    let sub = cfg.subgraph.sampler.clone();
    let sampler_fn =
        move |s: &SceneSample, rng: &mut ChaCha8Rng| ksgn_pointcloud::subgraph::sample_subgraph(s, &sub, rng);
    let sampler: Option<&SceneSampler> = if cfg.subgraph.enabled { Some(&sampler_fn) } else { None };
    let labels = cfg.setting.labels();
    let validator = EvalValidator { labels, config: EvalConfig::default() };
    let hooks = LoopHooks {
        resume: opts.resume,
        stop_after: None,
        progress: opts.progress,
        stop: opts.stop,
        extend: opts.extend,
        identity: Some(identity),
        device,
    };
    let out = engine::train_loop(
        &cfg.out,
        &cfg.optim,
        &cfg.validation,
        cfg.seed,
        &train_scans,
        &val_scans,
        labels.n_classes(),
        &*factory,
        sampler,
        &validator,
        &hooks,
    )?;
    if resuming {
        cfg.save(&config_path)?;
    }
    let vs = nn::VarStore::new(tch::Device::Cpu);
    let _m = factory(&vs.root())?;
    let already_finished = before.is_some_and(|b| b.finished && b.iteration == out.state.iteration);
    Ok(RunSummary {
        already_finished,
        run_dir: cfg.out.clone(),
        state: out.state,
        parameters: ksgn_model::parameter_count(&vs),
        interrupted: out.interrupted,
    })
}

/// The first field that a resumed run may not change, with both values (`Ok`: the configs
/// agree). Only the iteration budget may grow, and only with `extend`.
fn resume_conflict(saved: &TrainConfig, cfg: &TrainConfig, extend: bool) -> Result<()> {
    let conflict = |field: &'static str, saved: String, requested: String| {
        Err(TrainError::ResumeConflict { run_dir: cfg.out.clone(), field, saved, requested })
    };
    let same_optim =
        ksgn_run::config::OptimConfig { iterations: cfg.optim.iterations, ..saved.optim.clone() } == cfg.optim;
    if saved.model != cfg.model {
        return conflict("model", json(&saved.model), json(&cfg.model));
    }
    if !same_optim {
        let optim = |o: &ksgn_run::config::OptimConfig| {
            json(&ksgn_run::config::OptimConfig { iterations: saved.optim.iterations, ..o.clone() })
        };
        return conflict("optim (learning rate, λ or class weighting)", optim(&saved.optim), optim(&cfg.optim));
    }
    let (had, want) = (saved.optim.iterations, cfg.optim.iterations);
    if !(had == want || (extend && want > had)) {
        let last = ksgn_run::checkpoint::current(&cfg.out, ksgn_run::checkpoint::CheckpointKind::Last)?;
        let state = last.map(|d| ksgn_run::checkpoint::read_state(&d)).transpose()?.unwrap_or_default();
        return Err(TrainError::BudgetChange {
            run_dir: cfg.out.clone(),
            saved: had,
            trained: state.iteration,
            finished: state.finished,
            requested: want,
        });
    }
    if saved.seed != cfg.seed {
        return conflict("seed", saved.seed.to_string(), cfg.seed.to_string());
    }
    if saved.setting != cfg.setting {
        return conflict("setting", saved.setting.to_string(), cfg.setting.to_string());
    }
    Ok(())
}

/// Compact JSON of a config part, for an error that states two values.
fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|e| format!("<{e}>"))
}

/// Evaluates a run's best checkpoint on whole scans of `split` (all objects of the setting, the
/// run's candidate-edge rule) and writes `metrics.json`, `metrics.csv`, `per_class.csv`,
/// `predicate_scores.csv` (how the predicate scores depend on the pair) and the object confusion
/// matrix (`confusion.csv`, `confusion.png`) to `out`.
/// `data` replaces the run's dataset (a dataset root or prep cache moved or on another machine);
/// `precision` is what the model computes in (`ksgn_run::LoadedModel::at_precision`), on `device`.
pub fn evaluate_checkpoint(
    run_dir: &Path,
    data: Option<&Path>,
    split: Split,
    precision: Precision,
    device: ksgn_model::DeviceChoice,
    out: &Path,
) -> Result<Metrics> {
    Ok(evaluate_run(run_dir, data, split, precision, device, out, &EvalPictures::default())?.metrics)
}

/// Pictures an evaluation draws besides `confusion.png` (`ksgn eval` asks for them; the study's
/// evaluations keep their files as they were).
#[derive(Debug, Clone, Default)]
pub struct EvalPictures {
    /// `confusion-top<N>.png`: the N most confused classes, legible.
    pub top_confused: Option<usize>,
    /// For a KSGN internal run: `learned-kg/`, one heatmap per adjacency type of the graph it learned.
    pub learned_graph: bool,
}

/// What [`evaluate_run`] evaluated, where, and what it wrote.
#[derive(Debug)]
pub struct Evaluation {
    pub metrics: Metrics,
    /// The checkpoint directory evaluated (the best one, else the last).
    pub checkpoint: PathBuf,
    /// Its training iteration.
    pub iteration: u64,
    pub device: tch::Device,
    /// Every file written, in order.
    pub files: Vec<PathBuf>,
}

/// [`evaluate_checkpoint`] and the `pictures` asked for.
pub fn evaluate_run(
    run_dir: &Path,
    data: Option<&Path>,
    split: Split,
    precision: Precision,
    device: ksgn_model::DeviceChoice,
    out: &Path,
    pictures: &EvalPictures,
) -> Result<Evaluation> {
    let device = device.resolve()?;
    let loaded = load_model(run_dir, &Expect::default(), device)?.at_precision(precision);
    let checkpoint = loaded.weights.parent().unwrap_or(run_dir).to_path_buf();
    let iteration = ksgn_run::checkpoint::read_state(&checkpoint)?.iteration;
    let mut cfg = loaded.config.clone();
    if let Some(data) = data {
        // Given on the command line: relative to the working directory.
        cfg.data = std::path::absolute(data).map_err(ksgn_plumbing::IoError::at(data))?;
    }
    tch::set_num_threads(cfg.threads.max(1) as i32);
    let ds = open_dataset(&cfg, run_dir, false)?;
    check_annotated(&ds, split)?;
    let scans = ds.load_split(split)?;
    if scans.iter().all(|s| s.gt_triplets.is_empty()) {
        return Err(unannotated(&ds, split));
    }
    let labels = cfg.setting.labels();
    let preds = predict_scans(loaded.model.as_ref(), &scans, labels.n_classes())?;
    let m = ksgn_eval::evaluate(&preds, labels, &EvalConfig::default())?;
    for (metric, v) in [("RE", m.re), ("Obj@1", m.obj_at_1)] {
        if v.is_nan() {
            return Err(TrainError::NanMetric { metric, split: split.name(), data: ds.dir.clone() });
        }
    }
    ksgn_plumbing::create_dir_all(out)?;
    let mut files = vec![
        out.join("metrics.csv"),
        out.join("per_class.csv"),
        out.join("confusion.csv"),
        out.join("predicate_scores.csv"),
    ];
    m.write_csv(&files[0])?;
    m.write_per_class_csv(&files[1])?;
    ksgn_eval::calibration::write_predicate_scores(&preds, labels, m.config.threshold, &files[3])?;
    let confusion = ksgn_eval::ObjectConfusion::of(&preds, labels.n_classes())?;
    confusion.write_csv(labels, &files[2])?;
    let run_name = run_dir.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
    let title = format!("{run_name}, {} split ({}): object confusion", split.name(), cfg.setting);
    files.push(out.join("confusion.png"));
    confusion.write_png(labels, &title, &out.join("confusion.png"))?;
    if let Some(n) = pictures.top_confused {
        let path = out.join(format!("confusion-top{n}.png"));
        if !confusion.write_top_png(labels, &title, n, &path)?.is_empty() {
            files.push(path);
        }
    }
    if pictures.learned_graph {
        files.extend(write_learned_graph(&loaded, run_dir, &out.join("learned-kg"))?);
    }
    // Last: the study takes metrics.json as the mark of a finished evaluation.
    files.push(out.join("metrics.json"));
    m.write_json(out.join("metrics.json"))?;
    Ok(Evaluation { metrics: m, checkpoint, iteration, device, files })
}

/// The adjacencies a KSGN internal run learned (its `kg.<block>` weights, in place of its
/// graph file's zeros), one heatmap per type into `dir`; nothing for any other run.
fn write_learned_graph(loaded: &ksgn_run::LoadedModel, run_dir: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    let ksgn_model::ModelConfig::Ksgn(k) = &loaded.config.model else { return Ok(Vec::new()) };
    if k.kg_mode != ksgn_model::KgMode::Internal {
        return Ok(Vec::new());
    }
    let Some(mut kg) = ksgn_run::load_knowledge_graph(&loaded.config, run_dir)? else { return Ok(Vec::new()) };
    let vars = loaded.vs.variables();
    for (name, block) in [
        ("obj_obj", &mut kg.obj_obj),
        ("obj_pred", &mut kg.obj_pred),
        ("pred_obj", &mut kg.pred_obj),
        ("pred_pred", &mut kg.pred_pred),
    ] {
        let learned =
            vars.iter().find(|(v, _)| v.rsplit_once('.').is_some_and(|(p, b)| b == name && p.ends_with("kg")));
        let Some((_, t)) = learned else { continue };
        let t = t.to_kind(tch::Kind::Float).to_device(tch::Device::Cpu).flatten(0, -1);
        let values =
            Vec::<f32>::try_from(&t).map_err(|e| ksgn_run::RunError::torch("reading a learned adjacency", e))?;
        // A run that dropped edge types learned fewer: its blocks stay as the file has them.
        if values.len() == block.data.len() {
            block.data = values;
        }
    }
    let stem = format!(
        "{}_learned_{}",
        loaded.setting.name(),
        run_dir.file_name().map_or("run".into(), |n| n.to_string_lossy())
    );
    Ok(ksgn_kg_build::write_heatmaps(&kg, dir, &stem, "learned weight")?)
}

/// Refuses, before loading it, a split whose prep summary counts no ground-truth triplet.
fn check_annotated(ds: &ksgn_pointcloud::cache::PreparedDataset, split: Split) -> Result<()> {
    match ds.summary.splits.get(split.name()) {
        Some(s) if s.gt_triplets == 0 => Err(unannotated(ds, split)),
        _ => Ok(()),
    }
}

/// The error of an evaluation split without relationships, naming the splits that have them and
/// the flag that picks validation (3DSSG's evaluation split) when it is one.
fn unannotated(ds: &ksgn_pointcloud::cache::PreparedDataset, split: Split) -> TrainError {
    let annotated: Vec<&'static str> = Split::ALL
        .into_iter()
        .filter(|s| ds.summary.splits.get(s.name()).is_some_and(|c| c.gt_triplets > 0))
        .map(|s| s.name())
        .collect();
    let hint = if split != Split::Validation && annotated.contains(&Split::Validation.name()) {
        "; evaluate with `--split val` (3DSSG publishes no test annotations)".to_string()
    } else {
        String::new()
    };
    TrainError::UnannotatedSplit {
        split: split.name(),
        data: ds.dir.clone(),
        annotated: if annotated.is_empty() { "none".into() } else { annotated.join(", ") },
        hint,
    }
}
