//! Checkpoints: a directory per checkpoint (`weights.safetensors`, `optimizer.safetensors`,
//! `state.json`), made complete under a temp name, renamed into place, and only then made current
//! by atomically replacing the pointer file `checkpoints/<kind>.json`. A kill at any moment leaves
//! the previous checkpoint intact.

use crate::error::{Result, RunError};
use ksgn_plumbing::{create_dir_all, read_to_string, write_atomic, IoError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::nn::VarStore;

pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
pub const STATE_FILE: &str = "state.json";

/// Which checkpoint: the latest (for `--resume`) or the best by the validation metric (for eval).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckpointKind {
    Last,
    Best,
}

impl CheckpointKind {
    fn name(self) -> &'static str {
        match self {
            CheckpointKind::Last => "last",
            CheckpointKind::Best => "best",
        }
    }
}

/// Everything besides weights and optimizer moments needed to continue a run exactly. The
/// random state is not stored: every random draw of iteration `i` comes from generators seeded
/// with `(seed, i)` (see `engine`), so the iteration count is the RNG state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Iterations completed.
    pub iteration: u64,
    /// Adam's step count.
    pub adam_step: u64,
    /// Data rows of `metrics.csv` written up to this checkpoint.
    pub metrics_rows: u64,
    pub best_value: Option<f64>,
    pub best_iteration: Option<u64>,
    /// Validations since the best one (early stopping).
    pub validations_since_best: u32,
    /// Training wall time so far (seconds).
    pub wall_s: f64,
    /// True once the run reached its iteration budget or stopped early.
    pub finished: bool,
    pub stopped_early: bool,
    /// The validation metrics of the latest validation.
    pub last_metrics: Vec<(String, f64)>,
}

fn checkpoints_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoints")
}

#[derive(Serialize, Deserialize)]
struct Pointer {
    dir: String,
}

/// The directory of the current checkpoint of `kind`, if any.
pub fn current(run_dir: &Path, kind: CheckpointKind) -> Result<Option<PathBuf>> {
    let pointer = checkpoints_dir(run_dir).join(format!("{}.json", kind.name()));
    if !pointer.exists() {
        return Ok(None);
    }
    let p: Pointer = serde_json::from_str(&read_to_string(&pointer)?)
        .map_err(|e| RunError::Format { path: pointer.clone(), msg: e.to_string() })?;
    let dir = checkpoints_dir(run_dir).join(p.dir);
    if !dir.join(STATE_FILE).exists() {
        return Err(RunError::Format {
            path: pointer,
            msg: format!("points at {} which is incomplete", dir.display()),
        });
    }
    Ok(Some(dir))
}

pub fn read_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join(STATE_FILE);
    serde_json::from_str(&read_to_string(&path)?).map_err(|e| RunError::Format { path, msg: e.to_string() })
}

/// An optimizer whose state a checkpoint carries (the trainer's Adam).
pub trait OptimizerState {
    /// Writes the state to `path` (a file of its own format).
    fn save(&self, path: &Path) -> Result<()>;
}

/// Writes a checkpoint and makes it current; older checkpoints of the same kind are deleted.
pub fn save(
    run_dir: &Path,
    kind: CheckpointKind,
    vs: &VarStore,
    optimizer: Option<&dyn OptimizerState>,
    state: &TrainState,
) -> Result<PathBuf> {
    let root = checkpoints_dir(run_dir);
    create_dir_all(&root)?;
    // unique name: a rerun after a resume may checkpoint the same iteration again
    let nonce = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let name = format!("{}-{:09}-{nonce}", kind.name(), state.iteration);
    let tmp = root.join(format!(".{name}.tmp"));
    create_dir_all(&tmp)?;
    let weights = tmp.join(WEIGHTS_FILE);
    vs.save(&weights).map_err(|e| RunError::torch(format!("writing {}", weights.display()), e))?;
    if let Some(optimizer) = optimizer {
        optimizer.save(&tmp.join(OPTIMIZER_FILE))?;
    }
    let json = serde_json::to_string_pretty(state).expect("train state serialises");
    write_atomic(&tmp.join(STATE_FILE), json.as_bytes())?;
    let dir = root.join(&name);
    std::fs::rename(&tmp, &dir).map_err(IoError::at(&dir))?;
    let pointer = serde_json::to_string(&Pointer { dir: name.clone() }).expect("pointer serialises");
    write_atomic(&root.join(format!("{}.json", kind.name())), pointer.as_bytes())?;
    // housekeeping only: a failure here leaves extra directories, never a broken checkpoint
    if let Ok(entries) = std::fs::read_dir(&root) {
        for entry in entries.flatten() {
            let n = entry.file_name().to_string_lossy().into_owned();
            let stale_tmp = n.starts_with('.') && n.ends_with(".tmp");
            if n != name && (n.starts_with(&format!("{}-", kind.name())) || stale_tmp) && entry.path().is_dir() {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }
    Ok(dir)
}
