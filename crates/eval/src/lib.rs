//! Scene-graph evaluation for ksgn: metrics, Table II rendering and convergence plots.
//!
//! * [`metrics`]: [`evaluate`] turns per-scan predictions ([`ScenePrediction`]: softmax object
//!   probabilities, sigmoid predicate probabilities, ground truth) into [`Metrics`]: the paper's
//!   Obj@1/Obj@5, RE and RE_single, the 3DSSG recall protocol (reference §4.1) with and without
//!   `none` edges, mean recall over classes, per-class recall and the top confusions.
//! * [`tables`]: Table II (Markdown, LaTeX booktabs, CSV) and the ablation table from
//!   [`RunResult`]s, with the paper's published numbers as reference rows.
//! * [`plot`]: convergence curves (validation RE / training loss against iteration) as PNG and SVG,
//!   rendered with an embedded font so they work on a machine without installed fonts.
//!
//! Pure Rust over `f32` arrays; no tensors.

pub mod metrics;
pub mod plot;
pub mod tables;

mod serde_nan;

pub use metrics::{evaluate, ClassRecall, Confusion, Counts, EvalConfig, Metrics, ScenePrediction};
pub use plot::{convergence_plot, CurvePoint};
pub use tables::{
    ablation_markdown, paper_reference_rows, table2_csv, table2_latex, table2_markdown, ReferenceRow, RunResult,
};

use std::path::PathBuf;

/// Errors of this crate. Every variant names the scan / file and position it concerns.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A scene's arrays do not fit together (lengths, indices, non-finite probabilities).
    #[error("scan {scan_id}: {msg}")]
    BadScene { scan_id: String, msg: String },
    /// The scenes do not match the label set (class / predicate counts).
    #[error("scan {scan_id}: {msg}")]
    LabelSetMismatch { scan_id: String, msg: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    #[error("{path}: {source}")]
    Csv { path: PathBuf, source: csv::Error },
    #[error("{path}: plotting failed: {msg}")]
    Plot { path: PathBuf, msg: String },
}

impl From<ksgn_plumbing::IoError> for EvalError {
    fn from(e: ksgn_plumbing::IoError) -> EvalError {
        EvalError::Io { path: e.path, source: e.source }
    }
}

pub type Result<T> = std::result::Result<T, EvalError>;
