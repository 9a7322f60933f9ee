//! Typed errors of reading and writing a run directory.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Io(#[from] ksgn_plumbing::IoError),
    #[error(transparent)]
    Lock(#[from] ksgn_plumbing::LockError),
    /// A weights or optimizer file whose safetensors layout is broken, named with the byte.
    #[error(transparent)]
    Safetensors(#[from] ksgn_plumbing::SafetensorsFileError),
    #[error("{}: {msg}", path.display())]
    Format { path: PathBuf, msg: String },
    #[error("config {}: {msg}", path.display())]
    Config { path: PathBuf, msg: String },
    #[error("libtorch: {context}")]
    Torch {
        context: String,
        #[source]
        source: tch::TchError,
    },
    #[error("{}: expected {expected}, found {found}", path.display())]
    Mismatch { path: PathBuf, expected: String, found: String },
    /// A checkpoint of another run: `field` is model, setting, label set or knowledge graph.
    #[error("checkpoint {}: {field} {found}, the run expects {expected}", dir.display())]
    CheckpointMismatch { dir: PathBuf, field: &'static str, found: String, expected: String },
    #[error("checkpoint {}: tensor {name} has shape {found:?}, the model expects {expected:?}", file.display())]
    TensorShape { file: PathBuf, name: String, found: Vec<i64>, expected: Vec<i64> },
    #[error("checkpoint {}: no tensor {name}, which the model expects", file.display())]
    MissingTensor { file: PathBuf, name: String },
    #[error("checkpoint {}: tensor {name} is not one of the model's", file.display())]
    UnexpectedTensor { file: PathBuf, name: String },
    /// `tried`: where a relative path was looked for (empty: it is there but not a file).
    #[error("knowledge graph {} does not exist{} (build it with `ksgn kg`, or fix `knowledge_graph` in the run's config.toml)", path.display(), if tried.is_empty() { String::new() } else { format!(" (resolved from: {tried})") })]
    MissingKnowledgeGraph { path: PathBuf, tried: String },
    #[error("data {} does not exist (resolved from: {tried}); pass `--data <dataset root or prep cache>`", path.display())]
    MissingData { path: PathBuf, tried: String },
    #[error("prep cache {} was prepared otherwise than the run's [prep] states ({differ}); prepare a matching cache with `ksgn prep {flags} …`, or pass the dataset root as --data (prepared to match)", cache.display())]
    PrepMismatch { cache: PathBuf, differ: String, flags: String },
    #[error("knowledge graph {}", path.display())]
    KnowledgeGraph {
        path: PathBuf,
        #[source]
        source: ksgn_kg_build::KgError,
    },
    #[error(transparent)]
    Model(#[from] ksgn_model::ModelError),
    #[error("prep of {}", data.display())]
    Prep {
        data: PathBuf,
        #[source]
        source: ksgn_pointcloud::PrepError,
    },
}

impl RunError {
    pub fn torch(context: impl Into<String>, source: tch::TchError) -> RunError {
        RunError::Torch { context: context.into(), source }
    }
}

pub type Result<T> = std::result::Result<T, RunError>;
