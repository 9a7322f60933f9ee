//! Errors of the knowledge-graph builder. Every variant names the file and, where there is one,
//! the position (1-based line, record index or byte offset), so a bad dump is easy to locate.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum KgError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A line of a text dump that cannot be read (GloVe, WordNet, TSV tables).
    #[error("{}:{line}: {msg}", file.display())]
    Parse { file: PathBuf, line: usize, msg: String },
    /// A gzip stream that ends early or is corrupt; `line` = lines read before the failure.
    #[error("{}: corrupt or truncated gzip stream after line {line}: {msg}", file.display())]
    Gzip { file: PathBuf, line: usize, msg: String },
    /// A JSON record of a Visual Genome or 3DSSG file that does not parse.
    #[error("{}:{line}:{column}: JSON record {record} (0-based array element): {msg}", file.display())]
    Json { file: PathBuf, record: usize, line: usize, column: usize, msg: String },
    /// A WordNet file with Windows line endings: synset offsets no longer point at their lines.
    #[error("{}:{line}: CRLF line ending; WordNet synset offsets are byte offsets and break with CRLF files (convert with `sed -i 's/\\r$//'`)", file.display())]
    Crlf { file: PathBuf, line: usize },
    /// A saved knowledge graph with missing or inconsistent tensors.
    #[error("{}: {msg}", file.display())]
    Format { file: PathBuf, msg: String },
    /// A required source (e.g. the WordNet directory) is not available.
    #[error("missing source: {0}")]
    MissingSource(String),
    #[error("{0}")]
    Invalid(String),
}

impl KgError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        KgError::Io { path: path.to_path_buf(), source }
    }
    pub(crate) fn parse(file: &Path, line: usize, msg: impl Into<String>) -> Self {
        KgError::Parse { file: file.to_path_buf(), line, msg: msg.into() }
    }
}

pub type Result<T> = std::result::Result<T, KgError>;
