//! The one model loader, and the data and knowledge graph a run's config names.

use crate::checkpoint::{current, label_set_hash, load_weights, CheckpointKind, RunIdentity, WEIGHTS_FILE};
use crate::config::TrainConfig;
use crate::error::{Result, RunError};
use ksgn_kg_build::KnowledgeGraph;
use ksgn_model::{build_model, AtPrecision, KgMode, ModelConfig, ModelKind, Precision, SceneGraphModel};
use ksgn_pointcloud::cache::PreparedDataset;
use ksgn_pointcloud::config::PrepConfig;
use ksgn_vocab::Setting;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The run's saved configuration file.
pub const CONFIG_FILE: &str = "config.toml";

/// What the caller expects the run to be (`None`: anything).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expect {
    pub setting: Option<Setting>,
    pub model: Option<ModelKind>,
}

/// A trained model with everything its users need to know about it.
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
    /// What the weights and the forward pass compute in (fp32 as loaded).
    pub precision: Precision,
}

impl LoadedModel {
    /// The model for inference at `precision` (`ksgn predict`, `ksgn eval`): its weights cast in
    /// place and its forward wrapped to take f32 batches and return f32 logits
    /// ([`AtPrecision::cast`]). Not for training or saving: the weights are no longer the run's.
    /// A model already cast stays as it is (the fp32 weights are gone).
    pub fn at_precision(mut self, precision: Precision) -> LoadedModel {
        if self.precision == Precision::Fp32 && precision != Precision::Fp32 {
            self.model = AtPrecision::cast(&mut self.vs, self.model, precision);
            self.precision = precision;
        }
        self
    }
}

/// A path of a run's config: as written when it exists (or is absolute); else relative to where
/// the run was created — `run_dir` without the config's own relative `out` at its end — so the
/// committed runs work from any working directory; else relative to the run directory, so a run
/// directory can be moved together with what it names.
fn resolve(run_dir: &Path, out: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let created_in = out.is_relative().then(|| strip_suffix(run_dir, out)).flatten();
    match created_in.map(|base| base.join(path)) {
        Some(p) if p.exists() => p,
        _ => run_dir.join(path),
    }
}

/// `path` without `suffix` at its end (compared component by component).
fn strip_suffix(path: &Path, suffix: &Path) -> Option<PathBuf> {
    let (mut p, mut s): (Vec<_>, Vec<_>) = (path.components().collect(), suffix.components().collect());
    while let Some(last) = s.pop() {
        if last == std::path::Component::CurDir {
            continue;
        }
        if p.pop()? != last {
            return None;
        }
    }
    Some(p.iter().collect())
}

/// The knowledge-graph file the config's model needs, if any (it must exist). `run_dir`
/// resolves a relative path (see [`load_model`]).
fn knowledge_graph_file(cfg: &TrainConfig, run_dir: &Path) -> Result<Option<PathBuf>> {
    let mode = match &cfg.model {
        ModelConfig::Ksgn(c) if c.kg_mode != KgMode::None => c.kg_mode,
        _ => return Ok(None),
    };
    let path = cfg.knowledge_graph.as_ref().ok_or_else(|| RunError::Config {
        path: run_dir.join(CONFIG_FILE),
        msg: format!(
            "KSGN with kg_mode {mode:?} needs a knowledge graph: `--knowledge-graph <file>` or `knowledge_graph = <file>` in the config (built by `ksgn kg` or `ksgn reproduce`)"
        ),
    })?;
    let path = resolve(run_dir, &cfg.out, path);
    if !path.is_file() {
        return Err(RunError::MissingKnowledgeGraph { path });
    }
    Ok(Some(path))
}

/// The knowledge graph the config's model needs, if any, checked against the run's setting.
/// `run_dir` resolves a relative path (see [`load_model`]).
pub fn load_knowledge_graph(cfg: &TrainConfig, run_dir: &Path) -> Result<Option<KnowledgeGraph>> {
    let Some(path) = knowledge_graph_file(cfg, run_dir)? else {
        return Ok(None);
    };
    let kg = KnowledgeGraph::load(&path).map_err(|source| match source {
        // The layout error names the file and the byte already: say the path once.
        ksgn_kg_build::KgError::SafetensorsFile(e) => RunError::Safetensors(e),
        source => RunError::KnowledgeGraph { path: path.clone(), source },
    })?;
    if kg.setting != cfg.setting {
        return Err(RunError::Mismatch {
            path,
            expected: format!("a knowledge graph of setting {}", cfg.setting),
            found: format!("setting {}", kg.setting),
        });
    }
    Ok(Some(kg))
}

/// What the config's checkpoints are: recorded in each of them, checked when they are loaded.
pub fn run_identity(cfg: &TrainConfig, run_dir: &Path) -> Result<RunIdentity> {
    let knowledge_graph = match knowledge_graph_file(cfg, run_dir)? {
        Some(path) => {
            let bytes = std::fs::read(&path).map_err(ksgn_plumbing::IoError::at(&path))?;
            Some(hex::encode(Sha256::digest(bytes)))
        }
        None => None,
    };
    Ok(RunIdentity {
        model: cfg.model.kind(),
        setting: cfg.setting,
        label_set: label_set_hash(cfg.setting),
        knowledge_graph,
    })
}

/// The prepared scans of a run: `data` is a prep cache directory (with `manifest.json`) or a
/// dataset root, prepared into `<data>/.ksgn-cache` (reused while nothing changes).
pub fn open_dataset(cfg: &TrainConfig, progress: bool) -> Result<PreparedDataset> {
    let prep_err = |source| RunError::Prep { data: cfg.data.clone(), source };
    if cfg.data.join("manifest.json").exists() {
        let ds = PreparedDataset::open(&cfg.data).map_err(prep_err)?;
        if ds.config.setting != cfg.setting {
            return Err(RunError::Mismatch {
                path: cfg.data.clone(),
                expected: format!("a prep cache of setting {}", cfg.setting),
                found: format!("setting {}", ds.config.setting),
            });
        }
        return Ok(ds);
    }
    let cache = cfg.data.join(".ksgn-cache");
    ksgn_pointcloud::cache::prepare(&cfg.data, &cfg.prep.prep_config(cfg.setting), &cache, progress).map_err(prep_err)
}

/// Builds the config's model under `vs` (KSGN gets its knowledge graph).
pub fn build_run_model(
    cfg: &TrainConfig,
    kg: Option<&KnowledgeGraph>,
    vs: &tch::nn::Path,
) -> Result<Box<dyn SceneGraphModel>> {
    let labels = cfg.setting.labels();
    let channels = cfg.prep.prep_config(cfg.setting).channels();
    Ok(build_model(vs, &cfg.model, labels.n_classes() as i64, labels.n_predicates() as i64, channels as i64, kg)?)
}

/// The checkpoint directory [`load_model`] loads: the best one, or the last one when the run
/// never validated.
pub fn model_checkpoint(run_dir: &Path) -> Result<PathBuf> {
    match current(run_dir, CheckpointKind::Best)? {
        Some(d) => Ok(d),
        None => current(run_dir, CheckpointKind::Last)?.ok_or_else(|| RunError::Format {
            path: run_dir.to_path_buf(),
            msg: "no checkpoint (checkpoints/best.json or last.json)".into(),
        }),
    }
}

/// Loads the best checkpoint of a run (the last one when the run never validated) into a fresh
/// model of its saved config on `device`, refusing a checkpoint of another run ([`load_weights`]).
/// The model is built there (KSGN's fixed graph buffers are not VarStore variables, so a later
/// move of the VarStore would leave them behind).
pub fn load_model(run_dir: &Path, expect: &Expect, device: tch::Device) -> Result<LoadedModel> {
    let bad = |msg: String| RunError::Format { path: run_dir.to_path_buf(), msg };
    let config_path = run_dir.join(CONFIG_FILE);
    if !config_path.is_file() {
        return Err(bad(format!("no {CONFIG_FILE}: not a training run directory")));
    }
    let config = TrainConfig::load(&config_path)?;
    let kind = config.model.kind();
    if let Some(want) = expect.setting.filter(|s| *s != config.setting) {
        return Err(RunError::Mismatch {
            path: config_path,
            expected: format!("setting {want}"),
            found: format!("setting {}", config.setting),
        });
    }
    if let Some(want) = expect.model.filter(|m| *m != kind) {
        return Err(RunError::Mismatch {
            path: config_path,
            expected: format!("model {}", want.id()),
            found: format!("model {}", kind.id()),
        });
    }
    let dir = model_checkpoint(run_dir)?;
    let weights = dir.join(WEIGHTS_FILE);
    let kg = load_knowledge_graph(&config, run_dir)?;
    let identity = run_identity(&config, run_dir)?;
    let mut vs = tch::nn::VarStore::new(device);
    let model = build_run_model(&config, kg.as_ref(), &vs.root())?;
    load_weights(&dir, &mut vs, Some(&identity))?;
    let prep = config.prep.prep_config(config.setting);
    Ok(LoadedModel { model, vs, setting: config.setting, kind, weights, prep, config, precision: Precision::Fp32 })
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// A run created as `results/runs/x` from `/repo` and opened as `/repo/sub/../results/runs/x`
    /// from elsewhere finds `/repo`'s files; a run directory whose path does not end in its `out`
    /// (moved) looks beside itself.
    #[test]
    fn relative_paths_resolve_from_where_the_run_was_created() {
        let t = tempfile::tempdir().unwrap();
        let repo = t.path().join("repo");
        std::fs::create_dir_all(repo.join("results/kg")).unwrap();
        std::fs::create_dir_all(repo.join("sub")).unwrap();
        std::fs::write(repo.join("results/kg/g.safetensors"), b"").unwrap();
        let run = repo.join("sub/../results/runs/x");
        let (out, kg) = (Path::new("results/runs/x"), Path::new("results/kg/g.safetensors"));
        assert!(super::resolve(&run, out, kg).exists());
        let moved = t.path().join("elsewhere/run");
        assert_eq!(super::resolve(&moved, out, kg), moved.join(kg));
        assert_eq!(super::strip_suffix(Path::new("/a/b/c"), Path::new("./b/c")), Some("/a".into()));
        assert_eq!(super::strip_suffix(Path::new("/a/b/c"), Path::new("x/c")), None);
    }
}
