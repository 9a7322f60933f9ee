//! A model from a training run directory (`ksgn train` layout): `config.toml` (the resolved
//! `ksgn_train::config::TrainConfig`) and `checkpoints/{best,last}.json` pointing at a checkpoint
//! directory with `weights.safetensors`.

use crate::error::{PredictError, Result};
use ksgn_kg_build::KnowledgeGraph;
use ksgn_model::{build_model, KgMode, ModelConfig, ModelKind, SceneGraphModel};
use ksgn_pointcloud::config::PrepConfig;
use ksgn_train::checkpoint::{current, CheckpointKind, WEIGHTS_FILE};
use ksgn_train::config::TrainConfig;
use ksgn_vocab::Setting;
use std::path::{Path, PathBuf};

/// The run's saved configuration file.
pub const CONFIG_FILE: &str = "config.toml";

/// What the caller expects the checkpoint to be (`None`: anything).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expect {
    pub setting: Option<Setting>,
    pub model: Option<ModelKind>,
}

/// A loaded model with everything prediction needs to know about it.
pub struct LoadedModel {
    pub model: Box<dyn SceneGraphModel>,
    /// Holds the weights; must outlive `model`.
    pub vs: tch::nn::VarStore,
    pub config: TrainConfig,
    pub setting: Setting,
    pub kind: ModelKind,
    /// The weights file that was loaded.
    pub weights: PathBuf,
    /// The training preprocessing (its resource limits and instance property are the defaults).
    pub prep: PrepConfig,
}

/// `sgpn`, `sgfn` or `ksgn` (the JSON metadata spelling).
pub fn model_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Sgpn => "sgpn",
        ModelKind::Sgfn => "sgfn",
        ModelKind::Ksgn => "ksgn",
    }
}

/// Resolves the knowledge-graph path of a run: as written, else relative to the run directory.
fn resolve_kg(run_dir: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        path.to_path_buf()
    } else {
        run_dir.join(path)
    }
}

/// Loads the best checkpoint of a run (the last one when the run never validated).
pub fn load_run(run_dir: &Path, expect: &Expect) -> Result<LoadedModel> {
    let bad = |msg: String| PredictError::Checkpoint { path: run_dir.to_path_buf(), msg };
    let config_path = run_dir.join(CONFIG_FILE);
    if !config_path.is_file() {
        return Err(bad(format!("no {CONFIG_FILE}: not a training run directory")));
    }
    let config = TrainConfig::load(&config_path).map_err(|e| bad(e.to_string()))?;
    let kind = config.model.kind();
    if let Some(want) = expect.setting.filter(|s| *s != config.setting) {
        return Err(PredictError::CheckpointMismatch {
            path: config_path,
            expected: format!("setting {want}"),
            found: format!("setting {}", config.setting),
        });
    }
    if let Some(want) = expect.model.filter(|m| *m != kind) {
        return Err(PredictError::CheckpointMismatch {
            path: config_path,
            expected: format!("model {}", model_name(want)),
            found: format!("model {}", model_name(kind)),
        });
    }
    let dir = match current(run_dir, CheckpointKind::Best).map_err(|e| bad(e.to_string()))? {
        Some(d) => d,
        None => current(run_dir, CheckpointKind::Last)
            .map_err(|e| bad(e.to_string()))?
            .ok_or_else(|| bad("no checkpoint (checkpoints/best.json or last.json)".into()))?,
    };
    let weights = dir.join(WEIGHTS_FILE);
    let kg = match &config.model {
        ModelConfig::Ksgn(c) if c.kg_mode != KgMode::None => {
            let path = config.knowledge_graph.as_ref().ok_or_else(|| {
                bad(format!("{CONFIG_FILE} has no knowledge_graph, which KSGN with kg_mode {:?} needs", c.kg_mode))
            })?;
            let path = resolve_kg(run_dir, path);
            if !path.is_file() {
                return Err(PredictError::MissingKnowledgeGraph { path });
            }
            let kg = KnowledgeGraph::load(&path)
                .map_err(|e| PredictError::Checkpoint { path: path.clone(), msg: e.to_string() })?;
            if kg.setting != config.setting {
                return Err(PredictError::CheckpointMismatch {
                    path,
                    expected: format!("a knowledge graph of setting {}", config.setting),
                    found: format!("setting {}", kg.setting),
                });
            }
            Some(kg)
        }
        _ => None,
    };
    let labels = config.setting.labels();
    let prep = config.prep.prep_config(config.setting);
    let channels = prep.channels();
    let mut vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let model = build_model(
        &vs.root(),
        &config.model,
        labels.n_classes() as i64,
        labels.n_predicates() as i64,
        channels as i64,
        kg.as_ref(),
    )
    .map_err(|e| bad(e.to_string()))?;
    vs.load(&weights).map_err(|e| PredictError::Checkpoint {
        path: weights.clone(),
        msg: format!("weights do not fit a {} model of setting {} ({e})", model_name(kind), config.setting),
    })?;
    Ok(LoadedModel { model, vs, setting: config.setting, kind, weights, prep, config })
}
