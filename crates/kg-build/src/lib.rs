//! The commonsense knowledge graph of KSGN (the paper's Table I) and its file format.
//!
//! * Parsers, each usable alone and streaming where the dump is large: [`vg`] (Visual Genome
//!   `relationships.json` / `objects.json`), [`conceptnet`] (ConceptNet 5.7 assertions csv.gz),
//!   [`wordnet`] (WordNet 3.0 database, morphy, NLTK Wu-Palmer), [`glove`] (text and npy).
//! * [`mapping`]: the reviewed name table (3DSSG classes/predicates → WordNet, VG, ConceptNet).
//! * [`build`]: [`build_external`], [`build_stats`], [`KnowledgeGraph::internal`].
//! * [`io`]: safetensors save/load and `.npy` export; [`report`]: Markdown report + heatmaps.

pub mod build;
pub mod conceptnet;
pub mod error;
pub mod glove;
pub mod graph;
pub mod io;
pub mod mapping;
pub mod report;
pub mod stats;
pub mod vg;
pub mod wordnet;

pub use build::{build_external, build_stats, build_stats_with, CoverageReport, KgManifest, KgSources, SourceRecord};
pub use error::KgError;
pub use graph::{EdgeSource, EdgeType, KgVariant, KnowledgeGraph, Matrix3};
pub use report::write_report;
