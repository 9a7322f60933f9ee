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
    /// Drawing a learned knowledge graph.
    #[error(transparent)]
    Kg(#[from] ksgn_kg_build::KgError),
    #[error("{} already holds a checkpoint ({}); pass --resume to continue it or choose another --out", run_dir.display(), checkpoint.display())]
    AlreadyTrained { run_dir: PathBuf, checkpoint: PathBuf },
    /// A resumed run asked for a budget it cannot take: fewer iterations than its own, or more
    /// without `extend`. `trained`: iterations its last checkpoint holds.
    #[error(
        "{}: the run's budget (optim.iterations) is {saved} iterations ({trained} trained{}) and {requested} were requested: {}",
        run_dir.display(),
        if *finished { ", finished" } else { "" },
        if requested < saved { "a run's budget can grow, never shrink" } else { "training beyond a run's budget is an extension, which must be asked for" }
    )]
    BudgetChange { run_dir: PathBuf, saved: u64, trained: u64, finished: bool, requested: u64 },
    /// A resumed run given a config that differs from its saved one where a run cannot change.
    #[error("{}: the run's {field} is {saved} and {requested} was requested: a resumed run keeps its {field}", run_dir.display())]
    ResumeConflict { run_dir: PathBuf, field: &'static str, saved: String, requested: String },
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
