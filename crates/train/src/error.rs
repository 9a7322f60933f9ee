//! Typed errors of training and evaluating a run.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Io(#[from] ksgn_plumbing::IoError),
    /// The run directory: config, checkpoints, metrics.csv, the lock, the model loader.
    #[error(transparent)]
    Run(#[from] ksgn_run::RunError),
    #[error(transparent)]
    Model(#[from] ksgn_model::ModelError),
    #[error(transparent)]
    Prep(#[from] ksgn_pointcloud::PrepError),
    #[error(transparent)]
    Eval(#[from] ksgn_eval::EvalError),
    #[error("{} already holds a checkpoint ({}); pass --resume to continue it or choose another --out", run_dir.display(), checkpoint.display())]
    AlreadyTrained { run_dir: PathBuf, checkpoint: PathBuf },
    /// `--resume` of a run that finished with fewer iterations than now requested.
    #[error("{} finished after {iterations} iterations and {requested} were requested: pass --extend to train it further", run_dir.display())]
    FinishedShort { run_dir: PathBuf, iterations: u64, requested: u64 },
    #[error("non-finite loss {loss} at iteration {iteration} (scan {scan_id}): the run stopped; lower the learning rate or check this scan's inputs")]
    NonFiniteLoss { iteration: u64, scan_id: String, loss: f64 },
    #[error("scan {scan_id}: {msg}")]
    BadSample { scan_id: String, msg: String },
    #[error("the validation metrics have no '{name}' (available: {available})")]
    UnknownMetric { name: String, available: String },
    /// An evaluation split without ground-truth relationships (3DSSG publishes none for its test
    /// scans): its RE would be NaN and its predicate recalls would score "none" edges only.
    #[error("split {split} of {} has no annotated relationships, so nothing to evaluate (splits with relationships: {annotated}){hint}", data.display())]
    UnannotatedSplit { split: &'static str, data: PathBuf, annotated: String, hint: String },
    /// A headline metric came out NaN: there was nothing to score.
    #[error("{metric} is NaN on split {split} of {}: no ground truth to score", data.display())]
    NanMetric { metric: &'static str, split: &'static str, data: PathBuf },
    #[error("no training scans")]
    NoTrainingScans,
}

pub type Result<T> = std::result::Result<T, TrainError>;
