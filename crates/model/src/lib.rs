//! Scene-graph networks in tch: PointNet, SGPN, SGFN and KSGN.
//!
//! Every model consumes one [`SceneBatch`] (a scene or sub-graph) and returns a
//! [`SceneOutput`]: object logits `[N, n_classes]` (softmax) and predicate logits
//! `[E, n_predicates]` (one sigmoid each). [`build_model`] builds any of them from a
//! [`ModelConfig`] on the device of the given `nn::Path`.

pub mod batch;
mod device;
mod infer;
pub mod ksgn;
pub mod layers;
mod precision;
pub mod profile;
pub mod sgfn;
pub mod sgpn;
pub use batch::{
    AuxiliaryReadout, EncodedForward, SceneBatch, SceneGraphModel, SceneInputs, SceneOutput, SceneShape,
    TrainingOutputs,
};
pub use device::{device_name, DeviceChoice};
pub use infer::{infer, probabilities, SceneProbabilities};
pub use precision::{AtPrecision, Precision};

use ksgn_kg_build::{KgVariant, KnowledgeGraph};
use serde::{Deserialize, Serialize};

/// Width of the context vectors and edge descriptors (11).
pub const CONTEXT_DIM: i64 = ksgn_vocab::CONTEXT_DIM as i64;

/// Which network, with its layer sizes. Serialised with a `"model"` tag:
/// `{"model": "ksgn", "hidden": 1024, ...}`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "model", rename_all = "lowercase")]
pub enum ModelConfig {
    Sgpn(sgpn::Config),
    Sgfn(sgfn::Config),
    Ksgn(ksgn::Config),
}

/// The model registry: every network of the workspace, with its one spelling (`id`, used by
/// configs, CLI flags, run names and JSON) and its table label (`name`). Adding a model means a
/// variant here, a file with its `Config`/`new`/`forward`, and an arm in [`ModelConfig`] and
/// [`build_model`]; everything else (flags, presets, tables, the study) goes through this enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ModelKind {
    Sgpn,
    Sgfn,
    Ksgn,
}

impl ModelKind {
    pub const ALL: [ModelKind; 3] = [ModelKind::Sgpn, ModelKind::Sgfn, ModelKind::Ksgn];

    /// The lowercase spelling: `sgpn`, `sgfn`, `ksgn`.
    pub fn id(self) -> &'static str {
        match self {
            ModelKind::Sgpn => "sgpn",
            ModelKind::Sgfn => "sgfn",
            ModelKind::Ksgn => "ksgn",
        }
    }

    /// The table label: `SGPN`, `SGFN`, `KSGN`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Sgpn => "SGPN",
            ModelKind::Sgfn => "SGFN",
            ModelKind::Ksgn => "KSGN",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ModelKind::ALL.into_iter().find(|k| k.id() == s).ok_or_else(|| {
            let ids: Vec<&str> = ModelKind::ALL.iter().map(|k| k.id()).collect();
            format!("unknown model '{s}' (expected one of {})", ids.join(", "))
        })
    }
}

/// Which commonsense graph KSGN uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum KgMode {
    /// The kg-build graph (VG, ConceptNet, WordNet), fixed adjacency buffers.
    External,
    /// Zero-initialised learnable adjacencies of the external graph's shapes (paper's internal KG).
    Internal,
    /// The dataset-statistics graph, fixed.
    Stats,
    /// No commonsense nodes: the scene graph alone (ablation).
    None,
}

impl ModelConfig {
    /// The references' / paper's layer sizes (each model's `Config::default`: 3DSSG
    /// `config_example.json` for SGPN and SGFN, GB-Net's paper runs for KSGN).
    pub fn reference(kind: ModelKind) -> Self {
        match kind {
            ModelKind::Sgpn => ModelConfig::Sgpn(sgpn::Config::default()),
            ModelKind::Sgfn => ModelConfig::Sgfn(sgfn::Config::default()),
            ModelKind::Ksgn => ModelConfig::Ksgn(ksgn::Config::default()),
        }
    }

    /// Small widths for CPU experiments (each model's `Config::quick`).
    pub fn quick(kind: ModelKind) -> Self {
        match kind {
            ModelKind::Sgpn => ModelConfig::Sgpn(sgpn::Config::quick()),
            ModelKind::Sgfn => ModelConfig::Sgfn(sgfn::Config::quick()),
            ModelKind::Ksgn => ModelConfig::Ksgn(ksgn::Config::quick()),
        }
    }

    /// The paper preset's iteration budget of this model (its `Config::PAPER_ITERATIONS`).
    pub fn paper_iterations(&self) -> u64 {
        match self {
            ModelConfig::Sgpn(_) => sgpn::Config::PAPER_ITERATIONS,
            ModelConfig::Sgfn(_) => sgfn::Config::PAPER_ITERATIONS,
            ModelConfig::Ksgn(_) => ksgn::Config::PAPER_ITERATIONS,
        }
    }

    pub fn kind(&self) -> ModelKind {
        match self {
            ModelConfig::Sgpn(_) => ModelKind::Sgpn,
            ModelConfig::Sgfn(_) => ModelKind::Sgfn,
            ModelConfig::Ksgn(_) => ModelKind::Ksgn,
        }
    }
}

/// Why a model could not be built or a batch is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid model config: {0}")]
    Config(String),
    #[error("--device {requested}: {reason}")]
    Device { requested: DeviceChoice, reason: String },
    #[error("invalid scene batch: {0}")]
    Batch(String),
    #[error("{scan}: bad scene sample: {msg}")]
    Sample { scan: String, msg: String },
    #[error("{scan}: model output has shape {got:?}, expected {expected:?} ({what})")]
    OutputShape { scan: String, what: &'static str, got: Vec<i64>, expected: Vec<i64> },
    #[error("ksgn: knowledge-graph mode {mode:?} needs a knowledge graph, none was given")]
    MissingKnowledgeGraph { mode: KgMode },
    #[error("ksgn: knowledge-graph mode {mode:?} cannot use a graph of variant {variant:?}")]
    KgVariant { mode: KgMode, variant: KgVariant },
    #[error("ksgn: knowledge-graph block {block} has shape {got:?}, expected {expected:?} for this setting")]
    KgShape { block: &'static str, got: [usize; 3], expected: [usize; 3] },
    #[error("ksgn: knowledge-graph block {block} holds {len} values, its shape needs {expected}")]
    KgData { block: &'static str, len: usize, expected: usize },
    #[error("ksgn: knowledge-graph block {block} lists {types} edge types for {k} matrices")]
    KgTypes { block: &'static str, types: usize, k: usize },
    #[error("ksgn: knowledge-graph {which} holds {len} values, expected {expected}")]
    KgEmbedding { which: &'static str, len: usize, expected: usize },
}

/// Builds the configured model with its parameters under `path` (on `path`'s device).
/// `n_predicates` = R sigmoid outputs, `point_channels` = C of `object_points` (the unions have
/// C + 1). KSGN needs `kg` unless its mode is `none` (`internal` uses only its shapes, edge types
/// and GloVe features).
pub fn build_model(
    path: &tch::nn::Path,
    cfg: &ModelConfig,
    n_classes: i64,
    n_predicates: i64,
    point_channels: i64,
    kg: Option<&KnowledgeGraph>,
) -> Result<Box<dyn SceneGraphModel>, ModelError> {
    if n_classes < 1 || n_predicates < 1 || point_channels < 1 {
        return Err(ModelError::Config(format!(
            "n_classes {n_classes}, n_predicates {n_predicates}, point_channels {point_channels} must be positive"
        )));
    }
    Ok(match cfg {
        ModelConfig::Sgpn(c) => Box::new(sgpn::Sgpn::new(path, c, n_classes, n_predicates, point_channels)),
        ModelConfig::Sgfn(c) => {
            c.check().map_err(ModelError::Config)?;
            Box::new(sgfn::Sgfn::new(path, c, n_classes, n_predicates, point_channels))
        }
        ModelConfig::Ksgn(c) => Box::new(ksgn::Ksgn::new(path, c, n_classes, n_predicates, point_channels, kg)?),
    })
}

/// Number of trainable scalars in `vs` (fixed KG adjacencies and GloVe features are buffers and
/// do not count; `internal` adjacencies do).
pub fn parameter_count(vs: &tch::nn::VarStore) -> i64 {
    vs.trainable_variables().iter().map(|t| t.numel() as i64).sum()
}

#[cfg(test)]
mod test_util;

#[cfg(test)]
mod tests {
    use tch::{nn, nn::Module, nn::OptimizerConfig, Device, Kind, Tensor};

    /// The libtorch path works end to end: a tiny MLP trained for a few Adam steps on CPU
    /// lowers its loss.
    #[test]
    fn libtorch_trains_a_tiny_model() {
        let _rng = crate::test_util::rng_lock();
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root();
        let net = nn::seq().add(nn::linear(&p / "l1", 4, 16, Default::default())).add_fn(|x| x.relu()).add(nn::linear(
            &p / "l2",
            16,
            3,
            Default::default(),
        ));
        let x = Tensor::randn([64, 4], (Kind::Float, Device::Cpu));
        let y = x.argmax(1, false).clamp(0, 2);
        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
        let loss0 = net.forward(&x).cross_entropy_for_logits(&y).double_value(&[]);
        for _ in 0..50 {
            let loss = net.forward(&x).cross_entropy_for_logits(&y);
            opt.backward_step(&loss);
        }
        let loss1 = net.forward(&x).cross_entropy_for_logits(&y).double_value(&[]);
        assert!(loss1 < 0.5 * loss0, "loss {loss0} -> {loss1}");
    }
}
