//! Where the knowledge comes from and the record of it: the user's dump paths ([`KgSources`]),
//! the provenance of every file read ([`SourceRecord`]: size, sha256, version) and the manifest
//! of a built graph ([`KgManifest`]).
//!
//! A source not given by path falls back to its default: the embedded tables in `data/` (each
//! read by its block: `blocks::visual_genome`, `blocks::conceptnet`), the WordNet installed by
//! `scripts/setup.sh` (`load_wordnet`, here because three blocks share it) and GloVe
//! (`embedding::load_glove`: the installed full table, else the embedded token subset).

use crate::error::{KgError, Result};
use crate::graph::{EdgeType, KgVariant};
use crate::wordnet::{self, WordNet};
use ksgn_vocab::Setting;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Paths of real dumps; `None` = embedded or installed default.
#[derive(Debug, Clone, Default)]
pub struct KgSources {
    pub vg_relationships: Option<PathBuf>,
    pub vg_objects: Option<PathBuf>,
    pub conceptnet: Option<PathBuf>,
    pub wordnet: Option<PathBuf>,
    pub glove_text: Option<PathBuf>,
    pub glove_npy: Option<PathBuf>,
    pub glove_words: Option<PathBuf>,
    /// Leave out the ConceptNet block's WordNet fallback (the ablation of what the embedded
    /// ConceptNet sample does not cover; see `blocks::conceptnet`).
    pub no_wordnet_fallback: bool,
    /// Show progress bars while streaming large dumps.
    pub progress: bool,
}

/// One source used for a graph.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceRecord {
    /// `visual_genome`, `conceptnet`, `wordnet`, `glove`, `3dssg`.
    pub source: String,
    /// `file` (user-supplied), `embedded` (committed in this crate) or `installed` (scripts/setup.sh).
    pub kind: String,
    pub path: Option<String>,
    pub bytes: u64,
    pub sha256: String,
    pub version: String,
    pub note: String,
}

/// Name, shape and meaning of one saved tensor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TensorInfo {
    pub name: String,
    pub shape: Vec<usize>,
    pub doc: String,
}

/// What was built from what.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KgManifest {
    pub crate_version: String,
    pub setting: Setting,
    pub variant: KgVariant,
    pub n_classes: usize,
    pub n_predicate_nodes: usize,
    pub embedding_dim: usize,
    pub class_names: Vec<String>,
    pub predicate_names: Vec<String>,
    pub tensors: Vec<TensorInfo>,
    pub edge_types: BTreeMap<String, Vec<EdgeType>>,
    pub sources: Vec<SourceRecord>,
    pub nonzeros: BTreeMap<String, Vec<usize>>,
}

fn sha256_file(path: &Path) -> Result<(u64, String)> {
    let mut f = std::fs::File::open(path).map_err(|e| KgError::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).map_err(|e| KgError::io(path, e))?;
        if k == 0 {
            break;
        }
        n += k as u64;
        h.update(&buf[..k]);
    }
    Ok((n, hex::encode(h.finalize())))
}

/// The record of a file read from disk (`kind` = `file` or `installed`).
pub(crate) fn file_record(source: &str, kind: &str, path: &Path, version: &str, note: &str) -> Result<SourceRecord> {
    let (bytes, sha256) = sha256_file(path)?;
    Ok(SourceRecord {
        source: source.into(),
        kind: kind.into(),
        path: Some(path.display().to_string()),
        bytes,
        sha256,
        version: version.into(),
        note: note.into(),
    })
}

/// The record of a table embedded from `crates/kg-build/data/<file>`.
pub(crate) fn embedded_record(source: &str, file: &str, text: &str, version: &str, note: &str) -> SourceRecord {
    SourceRecord {
        source: source.into(),
        kind: "embedded".into(),
        path: Some(format!("crates/kg-build/data/{file}")),
        bytes: text.len() as u64,
        sha256: hex::encode(Sha256::digest(text.as_bytes())),
        version: version.into(),
        note: note.into(),
    }
}

/// The given WordNet directory, else the installed one.
pub(crate) fn load_wordnet(sources: &KgSources) -> Result<(WordNet, SourceRecord)> {
    let (dir, kind) = match &sources.wordnet {
        Some(d) => (d.clone(), "file"),
        None => (wordnet::default_dir(), "installed"),
    };
    let wn = WordNet::load(&dir)?;
    let mut rec =
        file_record("wordnet", kind, &dir.join("data.noun"), "WordNet 3.0 (Debian wordnet-base when installed)", "")?;
    rec.path = Some(dir.display().to_string());
    rec.note = format!("sha256 of data.noun; {} synsets", wn.n_synsets());
    Ok((wn, rec))
}

/// A spinner while a large dump streams (hidden unless `show`).
pub(crate) fn progress(show: bool, what: &str) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new_spinner();
    b.set_message(format!("{what}: images"));
    b
}
