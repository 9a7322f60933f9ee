//! Training and evaluation of one run of SGPN, SGFN or KSGN. The run directory format (config,
//! checkpoints, metrics.csv, the model loader) is `ksgn_run`'s; the Table II study is
//! `ksgn_study`'s.
//!
//! * [`engine::train_loop`]: the model-agnostic loop (own [`adam::Adam`] so its state can be
//!   checkpointed, atomic checkpoints, one fsynced `metrics.csv` row per validation, exact
//!   `--resume`).
//! * [`run::train`] / [`run::evaluate_checkpoint`]: a run from a config; a run's best checkpoint on
//!   whole scans through `ksgn_eval`.
//! * [`validate`]: whole scans → predictions → metrics, through [`ksgn_model::infer`].

pub mod adam;
pub mod engine;
pub mod error;
pub mod run;
pub mod testing;
pub mod validate;

pub use engine::Progress;
pub use error::{Result, TrainError};
pub use run::{evaluate_checkpoint, evaluate_run, train, EvalPictures, Evaluation, RunOptions, RunSummary};
