//! The commonsense knowledge graph of KSGN (the paper's Table I) and its file format.
//!
//! * Parsers, each usable alone and streaming where the dump is large: [`vg`] (Visual Genome
//!   `relationships.json` / `objects.json`), [`conceptnet`] (ConceptNet 5.7 assertions csv.gz),
//!   [`wordnet`] (WordNet 3.0 database, morphy, NLTK Wu-Palmer), [`glove`] (text and npy).
//! * [`mapping`]: the reviewed name table (3DSSG classes/predicates → WordNet, VG, ConceptNet).
//! * [`build`]: [`build_external`], [`build_stats`] — the assembly of the graph from:
//!   * [`sources`]: the dumps given by path ([`KgSources`]), provenance ([`SourceRecord`]) and
//!     the [`KgManifest`];
//!   * [`blocks`]: one module per knowledge source and its adjacency types
//!     ([`blocks::visual_genome`], [`blocks::conceptnet`] with the WordNet fallback,
//!     [`blocks::wordnet`] Wu-Palmer, [`blocks::predicate_category`]);
//!   * [`embedding`]: the GloVe node features;
//!   * [`coverage`]: what each source covers and misses ([`CoverageReport`]);
//!   * [`stats`]: triplet counts and GB-Net's normalisations (raw VG dumps, the 3DSSG stats
//!     variant).
//! * [`probe`]: [`build_probe`], the knowledge probe's graph from a generator's rules.
//! * [`io`]: validation, safetensors save/load, `.npy` export, [`KnowledgeGraph::internal`];
//!   [`report`]: Markdown report + heatmaps.

pub mod blocks;
pub mod build;
pub mod conceptnet;
pub mod coverage;
pub mod embedding;
pub mod error;
pub mod glove;
pub mod graph;
pub mod io;
pub mod mapping;
pub mod probe;
pub mod report;
pub mod sources;
pub mod stats;
pub mod vg;
pub mod wordnet;

pub use build::{build_external, build_stats, build_stats_with, external_edge_types};
pub use coverage::CoverageReport;
pub use error::KgError;
pub use graph::{EdgeSource, EdgeType, KgVariant, KnowledgeGraph, Matrix3};
pub use probe::{build_probe, RuleTriplet};
pub use report::{declaration, write_heatmaps, write_report};
pub use sources::{KgManifest, KgSources, SourceRecord};
