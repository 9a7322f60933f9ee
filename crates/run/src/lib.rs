//! The training run directory, the contract between `ksgn train` (which writes it) and `ksgn eval`,
//! `ksgn predict` and the study (which read it):
//!
//! ```text
//! <run>/config.toml          the resolved TrainConfig            (config)
//! <run>/metrics.csv          one fsynced row per validation      (metrics_log)
//! <run>/checkpoints/{best,last}.json -> <kind>-<iteration>-<nonce>/{weights,optimizer}.safetensors, state.json, meta.json
//!                                                                (checkpoint)
//! <run>/.lock                held by the process training into it (ksgn_plumbing::lock_run_dir)
//! ```
//!
//! [`load_model`] is the one way to get a trained model back: it reads the config, resolves the
//! knowledge graph (see `load::resolve`: relative paths resolve from where the run was created,
//! from any working directory), checks the graph's setting, builds the
//! model and loads the weights, checked against the run ([`checkpoint::load_weights`]).

pub mod checkpoint;
pub mod config;
pub mod error;
mod load;
pub mod metrics_log;
pub mod template;

pub use config::{Preset, TrainConfig};
pub use error::{Result, RunError};
pub use load::{
    build_run_model, load_knowledge_graph, load_model, model_checkpoint, open_dataset, resolve_data, resolve_run_path,
    run_identity, Expect, LoadedModel, CONFIG_FILE,
};
