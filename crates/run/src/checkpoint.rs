//! Checkpoints: a directory per checkpoint (`weights.safetensors`, `optimizer.safetensors`,
//! `state.json`, `meta.json`), made complete under a temp name, renamed into place, and only then
//! made current by atomically replacing the pointer file `checkpoints/<kind>.json`. A kill at any
//! moment leaves the previous checkpoint intact.
//!
//! `meta.json` ([`CheckpointMeta`]) says what the weights were trained as (model, setting, label
//! set, knowledge graph) and the shape of every layer, so that [`load_weights`] can refuse weights
//! of another run instead of computing with them: a KSGN's parameters do not depend on the number
//! of classes, so weights of another setting would otherwise load without complaint.

use crate::error::{Result, RunError};
use ksgn_model::ModelKind;
use ksgn_plumbing::{create_dir_all, read_to_string, write_atomic, IoError};
use ksgn_vocab::Setting;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::nn::VarStore;

pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
pub const STATE_FILE: &str = "state.json";
pub const META_FILE: &str = "meta.json";

/// What a run's weights are: written into each of its checkpoints and compared, field by field,
/// with the run that loads them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunIdentity {
    pub model: ModelKind,
    pub setting: Setting,
    /// [`label_set_hash`] of the setting: the name alone does not pin the class and predicate lists.
    pub label_set: String,
    /// SHA-256 of the knowledge-graph file (hex); `None` for a model without one.
    pub knowledge_graph: Option<String>,
}

impl RunIdentity {
    /// `(field, value)` in the order they are compared (the first that differs is reported).
    fn fields(&self) -> [(&'static str, String); 4] {
        [
            ("model", self.model.id().to_string()),
            ("setting", self.setting.name().to_string()),
            ("label set", format!("sha256 {}", self.label_set)),
            (
                "knowledge graph",
                self.knowledge_graph.as_deref().map(|h| format!("sha256 {h}")).unwrap_or_else(|| "none".into()),
            ),
        ]
    }
}

/// SHA-256 (hex) of a setting's class and predicate names, in output order.
pub fn label_set_hash(setting: Setting) -> String {
    let labels = setting.labels();
    let mut h = Sha256::new();
    for name in labels.classes.iter().map(String::as_str).chain([""]).chain(labels.kg_predicate_names()) {
        h.update(name.as_bytes());
        h.update([0u8]);
    }
    hex::encode(h.finalize())
}

/// `meta.json` of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// `None` when the writer did not know the run (the training loop's own tests).
    pub run: Option<RunIdentity>,
    /// Parameter name → shape, of the VarStore that was saved.
    pub shapes: BTreeMap<String, Vec<i64>>,
}

/// Parameter name → shape of a VarStore.
fn shapes_of(vs: &VarStore) -> BTreeMap<String, Vec<i64>> {
    vs.variables().into_iter().map(|(name, t)| (name, t.size())).collect()
}

/// The checkpoint's `meta.json`; `None` for a checkpoint written before it existed.
pub fn read_meta(dir: &Path) -> Result<Option<CheckpointMeta>> {
    let path = dir.join(META_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = read_to_string(&path)?;
    serde_json::from_str(&text).map(Some).map_err(|e| json_error(path, "checkpoint metadata", &e))
}

/// The first field in which the checkpoint's run differs from the expected one.
fn check_identity(dir: &Path, found: &RunIdentity, expected: &RunIdentity) -> Result<()> {
    for ((field, f), (_, e)) in found.fields().into_iter().zip(expected.fields()) {
        if f != e {
            return Err(RunError::CheckpointMismatch { dir: dir.to_path_buf(), field, found: f, expected: e });
        }
    }
    Ok(())
}

/// Every tensor the model expects is in `found` with its shape, and `found` has no other.
fn check_shapes(file: &Path, found: &BTreeMap<String, Vec<i64>>, expected: &BTreeMap<String, Vec<i64>>) -> Result<()> {
    for (name, want) in expected {
        match found.get(name) {
            None => return Err(RunError::MissingTensor { file: file.to_path_buf(), name: name.clone() }),
            Some(have) if have != want => {
                return Err(RunError::TensorShape {
                    file: file.to_path_buf(),
                    name: name.clone(),
                    found: have.clone(),
                    expected: want.clone(),
                })
            }
            Some(_) => {}
        }
    }
    match found.keys().find(|n| !expected.contains_key(*n)) {
        Some(name) => Err(RunError::UnexpectedTensor { file: file.to_path_buf(), name: name.clone() }),
        None => Ok(()),
    }
}

/// Loads the weights of checkpoint `dir` into `vs` after checking them: the run recorded in
/// `meta.json` against `expected` (when both are known), the recorded layer shapes and then the
/// name and shape of every tensor of the weights file against `vs`. A checkpoint written before
/// `meta.json` existed gets only the tensor check (names and shapes), which cannot tell two
/// settings of a KSGN apart.
pub fn load_weights(dir: &Path, vs: &mut VarStore, expected: Option<&RunIdentity>) -> Result<()> {
    let model_shapes = shapes_of(vs);
    if let Some(meta) = read_meta(dir)? {
        if let (Some(found), Some(expected)) = (&meta.run, expected) {
            check_identity(dir, found, expected)?;
        }
        check_shapes(&dir.join(META_FILE), &meta.shapes, &model_shapes)?;
    }
    let path = dir.join(WEIGHTS_FILE);
    // libtorch's reader says only `MetadataIncompleteBuffer` on a truncated file.
    ksgn_plumbing::check_safetensors_file(&path)?;
    let tensors: BTreeMap<String, tch::Tensor> = tch::Tensor::read_safetensors(&path)
        .map_err(|e| RunError::torch(format!("reading the weights {}", path.display()), e))?
        .into_iter()
        .collect();
    let file_shapes = tensors.iter().map(|(n, t)| (n.clone(), t.size())).collect();
    check_shapes(&path, &file_shapes, &model_shapes)?;
    // As `VarStore::load`: each variable takes the file's precision, then its values.
    for (name, mut var) in vs.variables() {
        let src = &tensors[&name];
        tch::no_grad(|| {
            var.set_data(&var.to_kind(src.kind()));
            var.f_copy_(src)
        })
        .map_err(|e| RunError::torch(format!("loading tensor {name} of {}", path.display()), e))?;
    }
    Ok(())
}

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
/// with `(seed, i)` (see `engine`), so the iteration count is the RNG state. The default is
/// a fresh run's state.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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
    /// Sums of the training losses (total, object, predicate) since the last `metrics.csv` row
    /// and how many iterations they sum, so a checkpoint between validations resumes exactly.
    #[serde(default)]
    pub loss_sums: [f64; 3],
    #[serde(default)]
    pub losses_since_row: u64,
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
        .map_err(|e| json_error(pointer.clone(), "checkpoint pointer {\"dir\": \"<checkpoint folder>\"}", &e))?;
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
    serde_json::from_str(&read_to_string(&path)?).map_err(|e| json_error(path, "training state", &e))
}

/// A JSON file of a checkpoint that does not parse: where, what was expected and what was found.
/// A cut file (a copy that stopped, a disk that filled) is the common case, so it is named.
fn json_error(path: PathBuf, expected: &str, e: &serde_json::Error) -> RunError {
    let text = e.to_string();
    // serde_json appends the position; it is given once, in front.
    let found = text.rsplit_once(" at line ").map_or(text.as_str(), |(m, _)| m);
    let at = format!("line {} column {}", e.line(), e.column());
    let msg = match e.classify() {
        serde_json::error::Category::Eof => {
            format!("{at}: truncated: the file ends inside its JSON, expected the whole {expected} (incomplete copy?)")
        }
        serde_json::error::Category::Data => format!("{at}: expected the {expected}, found: {found}"),
        _ => format!("{at}: expected JSON (the {expected}), found: {found}"),
    };
    RunError::Format { path, msg }
}

/// An optimizer whose state a checkpoint carries (the trainer's Adam).
pub trait OptimizerState {
    /// Writes the state to `path` (a file of its own format).
    fn save(&self, path: &Path) -> Result<()>;
}

/// The files of a checkpoint, into the (new) directory `tmp`.
fn write_files(
    tmp: &Path,
    vs: &VarStore,
    optimizer: Option<&dyn OptimizerState>,
    state: &TrainState,
    run: Option<&RunIdentity>,
) -> Result<()> {
    create_dir_all(tmp)?;
    let weights = tmp.join(WEIGHTS_FILE);
    vs.save(&weights).map_err(|e| RunError::torch(format!("writing {}", weights.display()), e))?;
    if let Some(optimizer) = optimizer {
        optimizer.save(&tmp.join(OPTIMIZER_FILE))?;
    }
    let json = serde_json::to_string_pretty(state).expect("train state serialises");
    write_atomic(&tmp.join(STATE_FILE), json.as_bytes())?;
    let meta = CheckpointMeta { run: run.cloned(), shapes: shapes_of(vs) };
    let json = serde_json::to_string_pretty(&meta).expect("checkpoint meta serialises");
    write_atomic(&tmp.join(META_FILE), json.as_bytes())?;
    Ok(())
}

/// Test-only fault injection (the CLI's crash tests): `KSGN_FAULT=after-checkpoint-dir:<kind>:<iteration>`
/// aborts the process between a checkpoint directory's rename and its pointer write.
fn fault_after_dir(kind: CheckpointKind, iteration: u64) -> bool {
    std::env::var("KSGN_FAULT").is_ok_and(|f| f == format!("after-checkpoint-dir:{}:{iteration}", kind.name()))
}

/// Writes a checkpoint and makes it current; older checkpoints of the same kind are deleted.
/// `run` goes into `meta.json` with the layer shapes of `vs`.
pub fn save(
    run_dir: &Path,
    kind: CheckpointKind,
    vs: &VarStore,
    optimizer: Option<&dyn OptimizerState>,
    state: &TrainState,
    run: Option<&RunIdentity>,
) -> Result<PathBuf> {
    let root = checkpoints_dir(run_dir);
    create_dir_all(&root)?;
    // unique name: a rerun after a resume may checkpoint the same iteration again
    let nonce = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let name = format!("{}-{:09}-{nonce}", kind.name(), state.iteration);
    let tmp = root.join(format!(".{name}.tmp"));
    let written = write_files(&tmp, vs, optimizer, state, run);
    if written.is_err() {
        // a full disk should not stay full of half a checkpoint
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written?;
    let dir = root.join(&name);
    std::fs::rename(&tmp, &dir).map_err(IoError::at(&dir))?;
    if fault_after_dir(kind, state.iteration) {
        std::process::abort();
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn;

    fn state() -> TrainState {
        TrainState { iteration: 3, adam_step: 3, metrics_rows: 1, finished: true, ..TrainState::default() }
    }

    /// Two linear layers `a` (4 → `width`) and `b`; `with_b` false leaves `b` out.
    fn store(width: i64, with_b: bool) -> VarStore {
        let vs = VarStore::new(tch::Device::Cpu);
        let _a = nn::linear(vs.root() / "a", 4, width, Default::default());
        if with_b {
            let _b = nn::linear(vs.root() / "b", width, 2, Default::default());
        }
        vs
    }

    fn identity(knowledge_graph: Option<&str>) -> RunIdentity {
        RunIdentity {
            model: ModelKind::Ksgn,
            setting: Setting::O27R7,
            label_set: label_set_hash(Setting::O27R7),
            knowledge_graph: knowledge_graph.map(str::to_string),
        }
    }

    /// The saved weights come back; every field of the identity and every tensor is checked,
    /// each difference named once with both values.
    #[test]
    fn load_weights_checks_identity_names_and_shapes() {
        let tmp = tempfile::tempdir().unwrap();
        let saved = store(3, true);
        let dir = save(tmp.path(), CheckpointKind::Last, &saved, None, &state(), Some(&identity(Some("ab")))).unwrap();
        let mut vs = store(3, true);
        load_weights(&dir, &mut vs, Some(&identity(Some("ab")))).unwrap();
        let (want, got) = (saved.variables(), vs.variables());
        assert!(want.iter().all(|(name, t)| t.equal(&got[name])), "the loaded weights are the saved ones");

        let e = load_weights(&dir, &mut vs, Some(&identity(Some("cd")))).unwrap_err().to_string();
        assert!(e.ends_with("knowledge graph sha256 ab, the run expects sha256 cd"), "{e}");
        let e = load_weights(&dir, &mut vs, Some(&identity(None))).unwrap_err().to_string();
        assert!(e.ends_with("knowledge graph sha256 ab, the run expects none"), "{e}");
        let other = RunIdentity { label_set: "00".into(), ..identity(Some("ab")) };
        let e = load_weights(&dir, &mut vs, Some(&other)).unwrap_err().to_string();
        assert!(e.contains("label set sha256 ") && e.ends_with("the run expects sha256 00"), "{e}");

        let e = load_weights(&dir, &mut store(5, true), None).unwrap_err().to_string();
        assert!(e.contains("meta.json: tensor a.bias has shape [3], the model expects [5]"), "{e}");
        let e = load_weights(&dir, &mut store(3, false), None).unwrap_err().to_string();
        assert!(e.ends_with("tensor b.bias is not one of the model's"), "{e}");
        // without meta.json (an older checkpoint) the weights file is checked
        std::fs::remove_file(dir.join(META_FILE)).unwrap();
        let e = load_weights(&dir, &mut store(5, true), Some(&identity(None))).unwrap_err().to_string();
        assert!(e.contains("weights.safetensors: tensor a.bias has shape [3], the model expects [5]"), "{e}");
        let mut wider = store(3, true);
        let _c = nn::linear(wider.root() / "c", 1, 1, Default::default());
        let e = load_weights(&dir, &mut wider, None).unwrap_err().to_string();
        assert_eq!(e.matches("c.bias").count(), 1, "{e}");
        assert!(e.ends_with("no tensor c.bias, which the model expects"), "{e}");
        load_weights(&dir, &mut vs, Some(&identity(None))).unwrap();
    }
}
