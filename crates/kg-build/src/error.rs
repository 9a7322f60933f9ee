//! Errors of the knowledge-graph builder. Every variant names the file and, where there is one,
//! the position (1-based line, record index or byte offset), so a bad dump is easy to locate. A
//! lower error (I/O, JSON, safetensors, UTF-8) is the variant's `source`, not part of its text,
//! so a reporter that prints the chain (`anyhow`'s `{:#}`) says it once.

use ksgn_plumbing::IoError;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum KgError {
    /// Opening, reading or writing a file.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A read that fails partway through a text file; `line` = the 1-based line being read.
    #[error("{}:{line}: read error", file.display())]
    Read {
        file: PathBuf,
        line: usize,
        #[source]
        source: std::io::Error,
    },
    /// A line of a text dump that cannot be read (GloVe, WordNet, TSV tables).
    #[error("{}:{line}: {msg}", file.display())]
    Parse { file: PathBuf, line: usize, msg: String },
    /// A line that is not UTF-8 (WordNet database files).
    #[error("{}:{line}: not UTF-8", file.display())]
    Utf8 {
        file: PathBuf,
        line: usize,
        #[source]
        source: std::str::Utf8Error,
    },
    /// A gzip stream that ends early or is corrupt; `line` = lines read before the failure.
    #[error("{}: corrupt or truncated gzip stream after line {line}", file.display())]
    Gzip {
        file: PathBuf,
        line: usize,
        #[source]
        source: std::io::Error,
    },
    /// A JSON record of a Visual Genome or 3DSSG file that does not parse.
    #[error("{}:{line}:{column}: JSON record {record} (0-based array element)", file.display())]
    Json {
        file: PathBuf,
        record: usize,
        line: usize,
        column: usize,
        #[source]
        source: serde_json::Error,
    },
    /// A WordNet file with Windows line endings: synset offsets no longer point at their lines.
    #[error("{}:{line}: CRLF line ending; WordNet synset offsets are byte offsets and break with CRLF files (convert with `sed -i 's/\\r$//'`)", file.display())]
    Crlf { file: PathBuf, line: usize },
    /// A file with missing or inconsistent content (a saved graph, an npy header, a dump).
    #[error("{}: {msg}", file.display())]
    Format { file: PathBuf, msg: String },
    /// A safetensors file whose layout is broken (truncated, header not JSON, offsets outside the
    /// file): the message names the byte.
    #[error(transparent)]
    SafetensorsFile(#[from] ksgn_plumbing::SafetensorsFileError),
    /// A safetensors file that cannot be serialised or read; `what` = the step (`header`,
    /// `tensor 'obj_obj'`, ...).
    #[error("{}: safetensors {what}", file.display())]
    Safetensors {
        file: PathBuf,
        what: String,
        #[source]
        source: safetensors::SafeTensorError,
    },
    /// A JSON metadata entry of a saved knowledge graph that does not parse.
    #[error("{}: metadata '{key}'", file.display())]
    Metadata {
        file: PathBuf,
        key: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// The `setting` metadata of a saved knowledge graph names no known setting.
    #[error("{}: metadata 'setting'", file.display())]
    Setting {
        file: PathBuf,
        #[source]
        source: ksgn_vocab::VocabError,
    },
    /// A saved knowledge graph whose tensors fail [`crate::KnowledgeGraph::validate`].
    #[error("{}: inconsistent knowledge graph", file.display())]
    Inconsistent {
        file: PathBuf,
        #[source]
        source: Box<KgError>,
    },
    /// A JSON file (manifest, `kg_meta.json`) that cannot be serialised.
    #[error("{}: JSON serialisation", file.display())]
    JsonWrite {
        file: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// A heatmap PNG that cannot be drawn or encoded.
    #[error(transparent)]
    Heatmap(#[from] ksgn_eval::EvalError),
    /// A required source (e.g. the WordNet directory) is not available.
    #[error("missing source: {0}")]
    MissingSource(String),
    #[error("{0}")]
    Invalid(String),
}

impl KgError {
    /// The crate's one way to name the path of a `std::io::Error` (an [`IoError`] converts by `?`).
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        KgError::Io(IoError::new(path, source))
    }
    pub(crate) fn parse(file: &Path, line: usize, msg: impl Into<String>) -> Self {
        KgError::Parse { file: file.to_path_buf(), line, msg: msg.into() }
    }
}

pub type Result<T> = std::result::Result<T, KgError>;
