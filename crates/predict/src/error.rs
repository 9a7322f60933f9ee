//! Typed errors of prediction: every variant names the file, position or object that is wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    #[error("{}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A scan PLY the workspace reader (`ksgn_pointcloud::ply`) rejected; the message names the
    /// file, position and, for a missing instance property, the property.
    #[error("{0}")]
    ScanPly(#[from] ksgn_pointcloud::ply::PlyError),
    /// A preprocessing refusal, e.g. a scan over a [`ksgn_pointcloud::config::ResourceLimits`] cap
    /// or an object with too few points.
    #[error(transparent)]
    Prep(#[from] ksgn_pointcloud::PrepError),
    #[error("{path}: line {line}: {msg}")]
    PlyLine { path: PathBuf, line: usize, msg: String },
    #[error("{scan}: no object left after dropping instance 0 and objects with too few points")]
    NoObjects { scan: String },
    #[error("{path}: not a scan folder (no {ply}) and not a .ply file")]
    NotAScan { path: PathBuf, ply: &'static str },
    /// The training run: its config, checkpoint, knowledge graph (`ksgn_run::load_model`).
    #[error(transparent)]
    Run(#[from] ksgn_run::RunError),
    /// The model refused the sample or returned outputs of the wrong shape.
    #[error(transparent)]
    Model(#[from] ksgn_model::ModelError),
    #[error("{scan}: bad scene sample: {msg}")]
    Sample { scan: String, msg: String },
    #[error("{dir}: no frame files (frame-*.ply) found")]
    NoFrames { dir: PathBuf },
    #[error("`dot` failed on {path}: {msg}")]
    Dot { path: PathBuf, msg: String },
    #[error("drawing {path}: {msg}")]
    Plot { path: PathBuf, msg: String },
    #[error("{what}: {msg}")]
    Other { what: String, msg: String },
}

impl From<ksgn_plumbing::IoError> for PredictError {
    fn from(e: ksgn_plumbing::IoError) -> PredictError {
        PredictError::Io { path: e.path, source: e.source }
    }
}

pub type Result<T> = std::result::Result<T, PredictError>;

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> PredictError {
    let path = path.into();
    move |source| PredictError::Io { path, source }
}
