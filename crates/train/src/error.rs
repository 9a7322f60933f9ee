//! Typed errors of training, evaluation and the reproduction study.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
    #[error("config {path}: {msg}")]
    Config { path: PathBuf, msg: String },
    #[error("libtorch: {context}: {source}")]
    Torch { context: String, source: tch::TchError },
    #[error("non-finite loss {loss} at iteration {iteration} (scan {scan_id}): the run stopped; lower the learning rate or check this scan's inputs")]
    NonFiniteLoss { iteration: u64, scan_id: String, loss: f64 },
    #[error("scan {scan_id}: {msg}")]
    BadSample { scan_id: String, msg: String },
    #[error("the validation metrics have no '{name}' (available: {available})")]
    UnknownMetric { name: String, available: String },
    #[error("{0}")]
    Model(String),
    #[error("{stage}: {msg}")]
    Stage { stage: String, msg: String },
    #[error("no training scans")]
    NoTrainingScans,
}

impl TrainError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> TrainError {
        TrainError::Io { path: path.into(), source }
    }
    pub fn torch(context: impl Into<String>, source: tch::TchError) -> TrainError {
        TrainError::Torch { context: context.into(), source }
    }
    pub fn stage(stage: impl Into<String>, msg: impl std::fmt::Display) -> TrainError {
        TrainError::Stage { stage: stage.into(), msg: msg.to_string() }
    }
}

pub type Result<T> = std::result::Result<T, TrainError>;
