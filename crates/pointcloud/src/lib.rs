//! 3RScan / 3DSSG readers and preprocessing into [`ksgn_vocab::SceneSample`]s.
//!
//! * [`ply`]: labelled PLY writer and reader (ascii, binary little / big endian).
//! * [`readers`]: semseg.v2.json, objects.json, relationships*.json, 3RScan.json, split files.
//! * [`geometry`]: the 11-d context vector, the edge descriptor, boxes, neighbour tests.
//! * [`PointCloud`]: the one in-memory point cloud (positions, colours, instance ids, labels).
//! * [`config`]: [`config::PrepConfig`], [`config::EdgeRule`], [`config::ResourceLimits`].
//! * [`parts`]: the per-object and per-edge pieces of a sample, each seeded on its own ids.
//! * [`prep`]: one scan → one sample ([`prep::SampleBuilder`], every sample's source).
//! * [`part_cache`]: parts reused between the scans of one builder (the online mode).
//! * [`drops`]: dropped input records named by file and position, the prep report, `--strict`.
//! * [`cache`]: the dataset → a reusable cache of samples ([`cache::prepare`]).
//! * [`subgraph`]: training-time 3DSSG sub-graph sampling of a sample.
//! * `fixture` (feature `fixtures`): small synthetic scans in the real file formats (tests and
//!   benchmarks).

pub mod cache;
pub mod check;
mod cloud;
pub mod config;
pub mod drops;
mod error;
#[cfg(any(test, feature = "fixtures"))]
pub mod fixture;
pub mod geometry;
pub mod part_cache;
pub mod parts;
pub mod ply;
pub mod prep;
pub mod readers;
pub mod subgraph;

pub use cloud::PointCloud;
pub use error::PrepError;

#[cfg(test)]
mod tests;
