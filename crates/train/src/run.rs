//! One training run from a [`TrainConfig`], and the evaluation of a finished run's checkpoint.

use crate::checkpoint::{self, CheckpointKind, TrainState};
use crate::config::TrainConfig;
use crate::engine::{self, LoopHooks, ModelFactory, SceneSampler};
use crate::error::{Result, TrainError};
use crate::predict::{evaluate_scans, EvalValidator};
use ksgn_eval::{EvalConfig, Metrics};
use ksgn_kg_build::KnowledgeGraph;
use ksgn_model::{build_model, KgMode, ModelConfig, SceneGraphModel};
use ksgn_pointcloud::cache::PreparedDataset;
use ksgn_vocab::formats::Split;
use ksgn_vocab::SceneSample;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use tch::nn;

/// Options of a run besides its config.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub resume: bool,
    pub progress: bool,
}

/// What a finished (or already finished) run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub run_dir: PathBuf,
    pub state: TrainState,
    pub parameters: i64,
}

impl RunSummary {
    pub fn describe(&self) -> String {
        let s = &self.state;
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

/// The prepared scans of a run: `data` is a prep cache directory (with `manifest.json`) or a
/// dataset root, prepared into `<data>/.ksgn-cache` (reused while nothing changes).
pub fn open_dataset(cfg: &TrainConfig, progress: bool) -> Result<PreparedDataset> {
    if cfg.data.join("manifest.json").exists() {
        let ds = PreparedDataset::open(&cfg.data).map_err(|e| TrainError::stage("prep cache", e))?;
        if ds.config.setting != cfg.setting {
            return Err(TrainError::Config {
                path: cfg.data.clone(),
                msg: format!("the prep cache is for {}, the run is {}", ds.config.setting, cfg.setting),
            });
        }
        return Ok(ds);
    }
    let cache = cfg.data.join(".ksgn-cache");
    ksgn_pointcloud::cache::prepare(&cfg.data, &cfg.prep.prep_config(cfg.setting), &cache, progress)
        .map_err(|e| TrainError::stage("prep", e))
}

fn load_split(ds: &PreparedDataset, split: Split) -> Result<Vec<SceneSample>> {
    ds.load_split(split).map_err(|e| TrainError::stage(format!("loading the {} split", split.name()), e))
}

/// The knowledge graph the model config needs, if any.
pub fn load_knowledge_graph(cfg: &TrainConfig) -> Result<Option<KnowledgeGraph>> {
    let needs = matches!(&cfg.model, ModelConfig::Ksgn(c) if c.kg_mode != KgMode::None);
    if !needs {
        return Ok(None);
    }
    let path = cfg.knowledge_graph.as_ref().ok_or_else(|| TrainError::Config {
        path: cfg.out.join("config.toml"),
        msg: "KSGN needs `knowledge_graph = <file>` (built by `ksgn kg` or `ksgn reproduce`) unless kg_mode is none"
            .into(),
    })?;
    KnowledgeGraph::load(path).map(Some).map_err(|e| TrainError::stage(format!("loading {}", path.display()), e))
}

fn model_factory<'a>(cfg: &'a TrainConfig, kg: Option<&'a KnowledgeGraph>, channels: usize) -> Box<ModelFactory<'a>> {
    let labels = cfg.setting.labels();
    Box::new(move |p: &nn::Path| {
        build_model(p, &cfg.model, labels.n_classes() as i64, labels.n_predicates() as i64, channels as i64, kg)
            .map_err(|e| TrainError::Model(e.to_string()))
    })
}

/// Trains one run: writes `config.toml`, `metrics.csv` and `checkpoints/` into `cfg.out`. A
/// finished run is returned as is; an unfinished one needs `resume`.
pub fn train(cfg: &TrainConfig, opts: &RunOptions) -> Result<RunSummary> {
    tch::set_num_threads(cfg.threads.max(1) as i32);
    crate::fsutil::create_dir_all(&cfg.out)?;
    let _lock = crate::fsutil::lock_run_dir(&cfg.out)?;
    let config_path = cfg.out.join("config.toml");
    if opts.resume && config_path.exists() {
        let saved = TrainConfig::load(&config_path)?;
        if saved.model != cfg.model
            || saved.optim != cfg.optim
            || saved.seed != cfg.seed
            || saved.setting != cfg.setting
        {
            return Err(TrainError::Config {
                path: config_path,
                msg: "--resume with a config that differs from the run's saved config.toml (model, optim, seed or setting)".into(),
            });
        }
    }
    cfg.save(&config_path)?;
    let ds = open_dataset(cfg, opts.progress)?;
    let train_scans = load_split(&ds, Split::Train)?;
    let val_scans = load_split(&ds, Split::Validation)?;
    let kg = load_knowledge_graph(cfg)?;
    let factory = model_factory(cfg, kg.as_ref(), ds.config.channels());
    let sub = cfg.subgraph.sampler.clone();
    let sampler_fn =
        move |s: &SceneSample, rng: &mut ChaCha8Rng| ksgn_pointcloud::subgraph::sample_subgraph(s, &sub, rng);
    let sampler: Option<&SceneSampler> = if cfg.subgraph.enabled { Some(&sampler_fn) } else { None };
    let labels = cfg.setting.labels();
    let validator = EvalValidator { labels, config: EvalConfig::default() };
    let hooks = LoopHooks { resume: opts.resume, stop_after: None, progress: opts.progress };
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
    let vs = nn::VarStore::new(tch::Device::Cpu);
    let _m = factory(&vs.root())?;
    Ok(RunSummary { run_dir: cfg.out.clone(), state: out.state, parameters: ksgn_model::parameter_count(&vs) })
}

/// Loads a run's best checkpoint into a fresh model of its saved config.
pub fn load_best_model(
    run_dir: &Path,
) -> Result<(TrainConfig, Box<dyn SceneGraphModel>, nn::VarStore, PreparedDataset)> {
    let cfg = TrainConfig::load(&run_dir.join("config.toml"))?;
    let dir = checkpoint::current(run_dir, CheckpointKind::Best)?.ok_or_else(|| TrainError::Format {
        path: run_dir.to_path_buf(),
        msg: "no best checkpoint (has the run validated at least once?)".into(),
    })?;
    let ds = open_dataset(&cfg, false)?;
    let kg = load_knowledge_graph(&cfg)?;
    let mut vs = nn::VarStore::new(tch::Device::Cpu);
    let model = model_factory(&cfg, kg.as_ref(), ds.config.channels())(&vs.root())?;
    let w = dir.join(checkpoint::WEIGHTS_FILE);
    vs.load(&w).map_err(|e| TrainError::torch(format!("loading {}", w.display()), e))?;
    Ok((cfg, model, vs, ds))
}

/// Evaluates a run's best checkpoint on whole scans of `split` (all objects of the setting, the
/// run's candidate-edge rule) and writes `metrics.json`, `metrics.csv` and `per_class.csv` to `out`.
pub fn evaluate_checkpoint(run_dir: &Path, split: Split, out: &Path) -> Result<Metrics> {
    let (cfg, model, _vs, ds) = load_best_model(run_dir)?;
    tch::set_num_threads(cfg.threads.max(1) as i32);
    let scans = load_split(&ds, split)?;
    let m = evaluate_scans(model.as_ref(), &scans, cfg.setting.labels(), &EvalConfig::default())?;
    crate::fsutil::create_dir_all(out)?;
    let wrap = |e: ksgn_eval::EvalError| TrainError::stage("writing metrics", e);
    m.write_csv(out.join("metrics.csv")).map_err(wrap)?;
    m.write_per_class_csv(out.join("per_class.csv")).map_err(wrap)?;
    // Last: `ksgn reproduce` takes metrics.json as the mark of a finished evaluation.
    m.write_json(out.join("metrics.json")).map_err(wrap)?;
    Ok(m)
}
