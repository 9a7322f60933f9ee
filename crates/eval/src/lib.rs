//! Scene-graph evaluation for ksgn: metrics, Table II rendering and convergence plots.
//!
//! * [`metrics`]: [`evaluate`] turns per-scan predictions ([`ScenePrediction`]: softmax object
//!   probabilities, sigmoid predicate probabilities, ground truth) into [`Metrics`]: the paper's
//!   Obj@1/Obj@5, RE and RE_single, the 3DSSG recall protocol (docs/reference-implementations.md
//!   §4.1) with and without `none` edges, mean recall over classes, per-class recall and the top
//!   confusions; RE per predicate group ([`groups`]), a recall-style triplet recall, and the
//!   per-scene hits and totals ([`SceneCounts`]) every ratio metric ([`RatioMetric`]) is recomputed
//!   from.
//! * [`stats`]: mean ± SD over seeds and the paired bootstrap of a metric's difference between
//!   two models, over test scenes, or over training seeds and test scenes.
//! * [`calibration`]: whether the predicate scores depend on the pair (mean score of positive
//!   and negative edges, recall at the threshold, ROC AUC per predicate).
//! * [`tables`]: Table II (Markdown, LaTeX booktabs, CSV) and the ablation table from
//!   [`RunResult`]s, with the paper's published numbers as reference rows.
//! * [`plot`]: convergence curves (validation RE / training loss against iteration) as PNG and SVG,
//!   rendered with an embedded font so they work on a machine without installed fonts.
//!
//! Pure Rust over `f32` arrays; no tensors.

pub mod calibration;
pub mod confusion;
pub mod groups;
pub mod heatmap;
pub mod metrics;
pub mod plot;
pub mod stats;
pub mod tables;

mod serde_nan;

pub use confusion::ObjectConfusion;
pub use groups::{PredicateGroup, GROUP_RE_DEFINITION};
pub use metrics::{
    evaluate, ClassObjectCounts, ClassRecall, Confusion, Counts, EvalConfig, GroupRe, HitCount, Metrics, RatioMetric,
    SceneCounts, ScenePrediction,
};
pub use plot::{convergence_plot, seed_band, CurvePoint};
pub use stats::{
    bootstrap_se, mean_sd, paired_bootstrap, percentile, seeded_paired_bootstrap, BootstrapConfig, MeanSd,
    PairedDifference,
};
pub use tables::{
    ablation_markdown, paper_reference_rows, parse_paper_table2, table2_csv, table2_latex, table2_markdown,
    ReferenceRow, RunResult, PAPER_TABLE2_CSV,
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
    #[error("{path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    #[error("{path}: {source}")]
    Csv { path: PathBuf, source: csv::Error },
    #[error("{path}: plotting failed: {msg}")]
    Plot { path: PathBuf, msg: String },
    /// The two models' per-scene results cannot be paired, or the bootstrap settings are bad.
    #[error("paired bootstrap: {msg}")]
    Bootstrap { msg: String },
    /// A line of the paper's Table II CSV does not have the expected form.
    #[error("paper Table II, line {line}: {msg}")]
    PaperTable { line: u64, msg: String },
}

impl From<ksgn_plumbing::IoError> for EvalError {
    fn from(e: ksgn_plumbing::IoError) -> EvalError {
        EvalError::Io { path: e.path, source: e.source }
    }
}

pub type Result<T> = std::result::Result<T, EvalError>;
