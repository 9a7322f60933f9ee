//! [`PrepError`]: every way preparing a scan or a dataset can fail.

use crate::ply::PlyError;
use crate::readers::ReadError;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PrepError {
    #[error(transparent)]
    Ply(#[from] PlyError),
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("scan {scan}: {msg}")]
    Input { scan: String, msg: String },
    /// An object below `min_object_points` when the builder refuses them
    /// ([`crate::prep::TooFewPoints::Error`]).
    #[error("{scan}: object {object_id} has {n_points} points, at least {min_points} are needed")]
    TooFewPoints { scan: String, object_id: u32, n_points: usize, min_points: usize },
    /// A split file naming a scan that the dataset root has no folder of.
    #[error("{listing}: scan {scan} does not exist (no folder {})", dir.display())]
    MissingScan { listing: crate::readers::Listing, scan: String, dir: PathBuf },
    /// A split that a command needs (to train, validate or evaluate on) without a usable scan.
    #[error("{}: the {split} split has no usable scan ({listed} listed), and this command needs it", file.display())]
    EmptySplit { file: PathBuf, split: &'static str, listed: usize },
    #[error("dataset {}: {msg}", root.display())]
    Dataset { root: PathBuf, msg: String },
    #[error("cache {}: {msg}", path.display())]
    Cache { path: PathBuf, msg: String },
    /// Strict mode ([`crate::drops::DropPolicy::strict`]) and at least one dropped record.
    #[error("{count} input record(s) would be dropped and strict mode refuses any; the first: {first}")]
    Dropped { count: usize, first: Box<crate::drops::DroppedRecord> },
    /// A scan losing more than half of its relationships, refused by default.
    #[error(
        "scan {} loses {} of its {} relationships (more than half; {} such scan(s) in all); the first: {}",
        .scan.scan, .scan.lost, .scan.total, .n_lossy, .scan.first
    )]
    LossyScan { scan: Box<crate::drops::LossyScan>, n_lossy: usize },
    #[error("invalid preprocessing config: {0}")]
    Config(String),
    #[error(
        "scan {scan}: {count} {what} exceed the cap of {cap} (raise it with {flag} if the machine has the memory)"
    )]
    Limit { scan: String, what: &'static str, count: usize, cap: usize, flag: &'static str },
}

impl From<ksgn_plumbing::IoError> for PrepError {
    fn from(e: ksgn_plumbing::IoError) -> PrepError {
        PrepError::Io { path: e.path, source: e.source }
    }
}
