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

/// A path of a run's config, and where it was looked for when it exists nowhere.
///
/// Paths in a saved `config.toml` are absolute, or relative to the directory the run was created
/// from: the directory that `out` is relative to (the working directory of `ksgn train` and of
/// the study, which store them so; committed runs too). A reader recovers that directory from the
/// run directory's own path (`run_dir` without `out` at its end), so the paths resolve from any
/// working directory. Looked for in order, the first that exists wins: as written (relative to
/// the working directory), relative to where the run was created, relative to the run directory
/// (a run moved together with what it names).
fn resolve(run_dir: &Path, out: &Path, path: &Path) -> std::result::Result<PathBuf, Unresolved> {
    if path.is_absolute() || path.exists() {
        return if path.exists() { Ok(path.to_path_buf()) } else { Err(Unresolved { tried: vec![path.into()] }) };
    }
    let cwd = std::env::current_dir().unwrap_or_default();
    let created_in = out.is_relative().then(|| strip_suffix(run_dir, out)).flatten();
    let mut tried = vec![cwd.join(path)];
    for base in created_in.into_iter().chain([run_dir.to_path_buf()]) {
        let p = base.join(path);
        if p.exists() {
            return Ok(p);
        }
        let abs = if p.is_absolute() { p } else { cwd.join(p) };
        if !tried.contains(&abs) {
            tried.push(abs);
        }
    }
    Err(Unresolved { tried })
}

/// Where a config's path was looked for: every candidate, the likeliest first.
struct Unresolved {
    tried: Vec<PathBuf>,
}

impl Unresolved {
    /// The candidates, comma-separated.
    fn describe(&self) -> String {
        self.tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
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
    let path = resolve(run_dir, &cfg.out, path)
        .map_err(|u| RunError::MissingKnowledgeGraph { path: path.clone(), tried: u.describe() })?;
    if !path.is_file() {
        return Err(RunError::MissingKnowledgeGraph { path, tried: String::new() });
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

/// The run's `data` resolved as its other paths are (see [`resolve`]); `run_dir` is where the
/// run is (its `config.toml`). A path that exists nowhere is an error naming where it was looked.
pub fn resolve_data(cfg: &TrainConfig, run_dir: &Path) -> Result<PathBuf> {
    resolve(run_dir, &cfg.out, &cfg.data)
        .map_err(|u| RunError::MissingData { path: cfg.data.clone(), tried: u.describe() })
}

/// A path of the config saved in `run_dir` (its `data`, its knowledge graph) as the run's readers
/// find it (see [`resolve`]); `None` where it exists nowhere.
pub fn resolve_run_path(run_dir: &Path, cfg: &TrainConfig, path: &Path) -> Option<PathBuf> {
    resolve(run_dir, &cfg.out, path).ok()
}

/// The prepared scans of a run: `data` (resolved by [`resolve_data`]) is a prep cache directory
/// (with `manifest.json`) or a dataset root, prepared into `<data>/.ksgn-cache` (reused while
/// nothing changes). A prep cache must have been prepared as the run's `[prep]` says: a run
/// trained on other samples than its config states is refused ([`check_prep`]).
pub fn open_dataset(cfg: &TrainConfig, run_dir: &Path, progress: bool) -> Result<PreparedDataset> {
    let data = resolve_data(cfg, run_dir)?;
    let prep_err = |source| RunError::Prep { data: data.clone(), source };
    let wanted = cfg.prep.prep_config(cfg.setting);
    if data.join("manifest.json").exists() {
        let ds = PreparedDataset::open(&data).map_err(prep_err)?;
        if ds.config.setting != cfg.setting {
            return Err(RunError::Mismatch {
                path: data.clone(),
                expected: format!("a prep cache of setting {}", cfg.setting),
                found: format!("setting {}", ds.config.setting),
            });
        }
        check_prep(&data, &ds.config, &wanted)?;
        return Ok(ds);
    }
    let cache = data.join(".ksgn-cache");
    ksgn_pointcloud::cache::prepare(&data, &wanted, &cache, progress).map_err(prep_err)
}

/// Refuses a prep cache whose samples differ from what the run's `[prep]` states, naming each
/// difference with both values and the `ksgn prep` flags that prepare a matching cache.
fn check_prep(cache: &Path, found: &PrepConfig, wanted: &PrepConfig) -> Result<()> {
    let rule = |r: &ksgn_pointcloud::config::EdgeRule| format!("{} {} m", r.name(), r.metres());
    let edges = |n: Option<usize>| n.map_or("no cap".to_string(), |n| n.to_string());
    let fields = [
        ("points per object", found.points_per_object.to_string(), wanted.points_per_object.to_string()),
        ("points per union", found.points_per_union.to_string(), wanted.points_per_union.to_string()),
        ("candidate-edge rule", rule(&found.edge_rule), rule(&wanted.edge_rule)),
        ("rgb channels", found.use_rgb.to_string(), wanted.use_rgb.to_string()),
        ("edges per scan", edges(found.max_edges_per_scan), edges(wanted.max_edges_per_scan)),
    ];
    let differ: Vec<String> = fields
        .iter()
        .filter(|(_, a, b)| a != b)
        .map(|(what, a, b)| format!("{what}: the cache has {a}, the run's config {b}"))
        .collect();
    if differ.is_empty() {
        return Ok(());
    }
    let mut flags = format!(
        "--setting {} --points {} --union-points {} --edge-rule {} --edge-m {}",
        wanted.setting,
        wanted.points_per_object,
        wanted.points_per_union,
        wanted.edge_rule.name(),
        wanted.edge_rule.metres()
    );
    if wanted.use_rgb {
        flags.push_str(" --rgb");
    }
    Err(RunError::PrepMismatch { cache: cache.to_path_buf(), differ: differ.join("; "), flags })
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
    /// (moved) looks beside itself; a path found nowhere names every place it was looked for.
    #[test]
    fn relative_paths_resolve_from_where_the_run_was_created() {
        let t = tempfile::tempdir().unwrap();
        let repo = t.path().join("repo");
        std::fs::create_dir_all(repo.join("results/kg")).unwrap();
        std::fs::create_dir_all(repo.join("sub")).unwrap();
        std::fs::write(repo.join("results/kg/g.safetensors"), b"").unwrap();
        let run = repo.join("sub/../results/runs/x");
        let (out, kg) = (Path::new("results/runs/x"), Path::new("results/kg/g.safetensors"));
        assert!(super::resolve(&run, out, kg).ok().unwrap().exists());
        let moved = t.path().join("elsewhere/run");
        std::fs::create_dir_all(moved.join("results/kg")).unwrap();
        std::fs::write(moved.join(kg), b"").unwrap();
        assert_eq!(super::resolve(&moved, out, kg).ok(), Some(moved.join(kg)));
        let missing = super::resolve(&run, out, Path::new("data/d")).err().unwrap().describe();
        assert!(missing.contains(&repo.join("sub/../results/runs/x/data/d").display().to_string()), "{missing}");
        assert!(missing.contains(&repo.join("sub/../data/d").display().to_string()), "{missing}");
        assert_eq!(super::strip_suffix(Path::new("/a/b/c"), Path::new("./b/c")), Some("/a".into()));
        assert_eq!(super::strip_suffix(Path::new("/a/b/c"), Path::new("x/c")), None);
    }
}
