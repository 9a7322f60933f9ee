//! Training configuration: presets, TOML files (unknown keys rejected) and the resolved copy
//! saved as `config.toml` in every run directory.

use serde::{Deserialize, Serialize};

/// Class weighting of the losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ClassWeighting {
    /// Plain means.
    #[default]
    None,
    /// The references' weights (SGFN, docs/reference-implementations.md §3.5): objects
    /// `(n_min+1)/(n_c+1)` over the training scans, predicates `1/(ln(n_r+1)+1)` per scene.
    Reference,
}

/// Optimisation: Adam, loss `λ·L_obj + L_pred`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Training iterations (one scene or sub-graph each).
    pub iterations: u64,
    /// Adam learning rate (the paper: 0.001).
    pub learning_rate: f64,
    /// λ, the weight of the object loss (the paper: 0.5).
    pub lambda_obj: f64,
    #[serde(default)]
    pub class_weighting: ClassWeighting,
}

impl Default for OptimConfig {
    fn default() -> Self {
        OptimConfig { iterations: 100_000, learning_rate: 1e-3, lambda_obj: 0.5, class_weighting: ClassWeighting::None }
    }
}

/// Validation, best checkpoint and early stopping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationConfig {
    /// Validate (and checkpoint) every this many iterations, and at the end.
    pub interval: u64,
    /// The validation metric that picks the best checkpoint (higher is better unless its name
    /// contains "loss"). Default: `re`.
    pub best_metric: String,
    /// Stop after this many validations without a new best.
    #[serde(default)]
    pub patience: Option<u32>,
    /// Also checkpoint (without validating) every this many iterations, so a run killed without
    /// warning loses at most these; Ctrl-C and SIGTERM save at once whatever this is. Default:
    /// at validations only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_interval: Option<u64>,
}

impl Default for ValidationConfig {
    fn default() -> Self {
        ValidationConfig { interval: 5_000, best_metric: "re".into(), patience: None, checkpoint_interval: None }
    }
}

/// Runtime sub-graph sampling of training scans (docs/reference-implementations.md §2.3), done by
/// `ksgn_pointcloud::subgraph::sample_subgraph` with `sampler`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubgraphOptions {
    pub enabled: bool,
    pub sampler: ksgn_pointcloud::subgraph::SubgraphConfig,
}

impl Default for SubgraphOptions {
    fn default() -> Self {
        SubgraphOptions { enabled: true, sampler: Default::default() }
    }
}

/// Preprocessing options (used when `data` is a dataset root rather than a prep cache); the
/// setting and seed come from the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrepOptions {
    pub points_per_object: usize,
    pub points_per_union: usize,
    /// Candidate edges; default the paper's rule: closest points within 0.5 m.
    pub edge_rule: ksgn_pointcloud::config::EdgeRule,
    /// Six point channels (xyz + rgb) instead of three.
    pub use_rgb: bool,
    /// Cap on directed candidate edges per scan (ground-truth pairs kept first).
    #[serde(default)]
    pub max_edges_per_scan: Option<usize>,
}

impl Default for PrepOptions {
    fn default() -> Self {
        PrepOptions {
            points_per_object: 256,
            points_per_union: 512,
            edge_rule: ksgn_pointcloud::config::EdgeRule::Distance { max_m: 0.5 },
            use_rgb: false,
            max_edges_per_scan: None,
        }
    }
}

impl PrepOptions {
    /// The preprocessing config of a setting. The prep seed is fixed (0), not the run seed, so
    /// runs with different seeds share one cache and one set of sampled points.
    pub fn prep_config(&self, setting: ksgn_vocab::Setting) -> ksgn_pointcloud::config::PrepConfig {
        ksgn_pointcloud::config::PrepConfig {
            setting,
            points_per_object: self.points_per_object,
            points_per_union: self.points_per_union,
            edge_rule: self.edge_rule,
            use_rgb: self.use_rgb,
            max_edges_per_scan: self.max_edges_per_scan,
            ..Default::default()
        }
    }
}

/// Named recipes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's recipe: reference widths, Adam 1e-3, λ = 0.5, 100K iterations for KSGN and
    /// 300K for SGPN and SGFN.
    Paper,
    /// Sized for the embedded synthetic default dataset on a 2-core CPU: quick widths,
    /// [`QUICK_ITERATIONS`] for every model, Adam 1e-3, λ = 0.5.
    Quick,
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Quick => "quick",
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Preset::Paper),
            "quick" => Ok(Preset::Quick),
            _ => Err(format!("unknown preset '{s}' (expected quick or paper)")),
        }
    }
}

/// Everything a training run needs; saved resolved as `config.toml` in the run directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub preset: Preset,
    pub setting: ksgn_vocab::Setting,
    /// A dataset root (3RScan + 3DSSG layout, or the synthetic dataset) or a prep cache.
    pub data: std::path::PathBuf,
    pub seed: u64,
    /// libtorch intra-op threads.
    pub threads: usize,
    /// The run directory.
    pub out: std::path::PathBuf,
    pub model: ksgn_model::ModelConfig,
    /// The knowledge-graph file KSGN loads (`KnowledgeGraph::save` format); required unless the
    /// model is not KSGN or its `kg_mode` is `none`.
    #[serde(default)]
    pub knowledge_graph: Option<std::path::PathBuf>,
    pub optim: OptimConfig,
    pub validation: ValidationConfig,
    pub subgraph: SubgraphOptions,
    pub prep: PrepOptions,
}

/// The quick preset's iteration budget, the same for every model so that a study compares
/// models trained equally long. Chosen so that doubling it moves no Table II row beyond its
/// confidence interval (the study's plateau check, `ksgn reproduce --plateau-check`).
pub const QUICK_ITERATIONS: u64 = 5000;

impl TrainConfig {
    /// A preset for one model (`kg` applies to KSGN only).
    pub fn preset(
        preset: Preset,
        kind: ksgn_model::ModelKind,
        kg: Option<ksgn_model::KgMode>,
        setting: ksgn_vocab::Setting,
    ) -> TrainConfig {
        use ksgn_model::ModelConfig;
        let mut model = match preset {
            Preset::Paper => ModelConfig::reference(kind),
            Preset::Quick => ModelConfig::quick(kind),
        };
        if let (ModelConfig::Ksgn(c), Some(mode)) = (&mut model, kg) {
            c.kg_mode = mode;
        }
        let (optim, validation, prep) = match preset {
            Preset::Paper => (
                OptimConfig { iterations: model.paper_iterations(), ..OptimConfig::default() },
                // A checkpoint every 1,000 iterations (about 20 min at reference widths here):
                // a run killed without warning loses at most these.
                ValidationConfig { interval: 5_000, checkpoint_interval: Some(1000), ..ValidationConfig::default() },
                PrepOptions::default(),
            ),
            Preset::Quick => (
                OptimConfig { iterations: QUICK_ITERATIONS, ..OptimConfig::default() },
                // Every 1,000: a validation pass over the 112 validation scans costs about as much
                // as 100–300 training steps.
                ValidationConfig { interval: 1000, ..ValidationConfig::default() },
                PrepOptions { points_per_object: 128, points_per_union: 256, ..PrepOptions::default() },
            ),
        };
        TrainConfig {
            preset,
            setting,
            data: "data/synth-default".into(),
            seed: 1,
            threads: 1,
            out: "runs/run".into(),
            model,
            knowledge_graph: None,
            optim,
            validation,
            subgraph: SubgraphOptions::default(),
            prep,
        }
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a TrainConfig serialises to TOML")
    }

    /// Parses a TOML config. Unknown keys anywhere are rejected, including inside `[model]`
    /// (whose tagged structs default missing keys): every key of the input must survive a
    /// parse + serialise round trip.
    pub fn from_toml(text: &str, origin: &std::path::Path) -> crate::Result<TrainConfig> {
        let err = |msg: String| crate::RunError::Config { path: origin.into(), msg };
        let cfg: TrainConfig = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let input: toml::Value = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let back = toml::Value::try_from(&cfg).map_err(|e| err(e.to_string()))?;
        if let Some(key) = first_unknown_key(&input, &back, "") {
            return Err(err(format!("unknown key '{key}'")));
        }
        Ok(cfg)
    }

    pub fn load(path: &std::path::Path) -> crate::Result<TrainConfig> {
        TrainConfig::from_toml(&ksgn_plumbing::read_to_string(path)?, path)
    }

    /// Writes the config atomically.
    pub fn save(&self, path: &std::path::Path) -> crate::Result<()> {
        Ok(ksgn_plumbing::write_atomic(path, self.to_toml().as_bytes())?)
    }
}

fn first_unknown_key(input: &toml::Value, known: &toml::Value, prefix: &str) -> Option<String> {
    let (toml::Value::Table(a), toml::Value::Table(b)) = (input, known) else {
        return None;
    };
    for (k, v) in a {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match b.get(k) {
            None => return Some(path),
            Some(w) => {
                if let Some(bad) = first_unknown_key(v, w, &path) {
                    return Some(bad);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_model::{KgMode, ModelKind};
    use ksgn_vocab::Setting;

    #[test]
    fn toml_round_trip_and_unknown_keys() {
        let p = std::path::Path::new("test.toml");
        for kind in ModelKind::ALL {
            for preset in [Preset::Quick, Preset::Paper] {
                let cfg = TrainConfig::preset(preset, kind, Some(KgMode::Internal), Setting::O27R7);
                let text = cfg.to_toml();
                assert_eq!(TrainConfig::from_toml(&text, p).unwrap(), cfg, "{text}");
            }
        }
        let text = TrainConfig::preset(Preset::Quick, ModelKind::Ksgn, None, Setting::O160R26).to_toml();
        let top = text.replacen("seed = 1", "seed = 1\nsede = 2", 1);
        let e = TrainConfig::from_toml(&top, p).unwrap_err().to_string();
        assert!(e.contains("sede"), "{e}");
        let inner = text.replacen("[optim]", "[optim]\nlearning_rat = 0.1", 1);
        assert!(TrainConfig::from_toml(&inner, p).unwrap_err().to_string().contains("learning_rat"));
        let model = text.replacen("[model]", "[model]\nhiden = 12", 1);
        let e = TrainConfig::from_toml(&model, p).unwrap_err().to_string();
        assert!(e.contains("model.hiden"), "{e}");
    }

    #[test]
    fn quick_preset_gives_every_model_the_same_budget() {
        let budgets: Vec<u64> = ModelKind::ALL
            .iter()
            .map(|&k| TrainConfig::preset(Preset::Quick, k, None, Setting::O160R26).optim.iterations)
            .collect();
        assert!(budgets.iter().all(|&b| b == QUICK_ITERATIONS), "{budgets:?}");
    }

    #[test]
    fn paper_preset_budgets() {
        let k = TrainConfig::preset(Preset::Paper, ModelKind::Ksgn, None, Setting::O160R26);
        let s = TrainConfig::preset(Preset::Paper, ModelKind::Sgpn, None, Setting::O160R26);
        assert_eq!((k.optim.iterations, s.optim.iterations), (100_000, 300_000));
        assert_eq!((k.optim.learning_rate, k.optim.lambda_obj), (1e-3, 0.5));
        assert_eq!(k.prep.edge_rule, ksgn_pointcloud::config::EdgeRule::Distance { max_m: 0.5 });
    }
}
