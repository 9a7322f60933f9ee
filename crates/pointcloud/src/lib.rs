//! 3RScan / 3DSSG readers and preprocessing into [`ksgn_vocab::SceneSample`]s.
//!
//! * [`ply`]: labelled PLY writer and reader (ascii, binary little / big endian).
//! * [`readers`]: semseg.v2.json, objects.json, relationships*.json, 3RScan.json, split files.
//! * [`geometry`]: the 11-d context vector, the edge descriptor, boxes, neighbour tests.
//! * [`parts`]: the per-object and per-edge pieces of a sample, each seeded on its own ids.
//! * [`prep`]: one scan → one sample; the dataset → a reusable cache ([`prep::prepare`]).
//! * [`subgraph`]: training-time 3DSSG sub-graph sampling of a sample.
//! * `fixture` (feature `fixtures`): small synthetic scans in the real file formats (tests and
//!   benchmarks).

pub mod cache;
#[cfg(any(test, feature = "fixtures"))]
pub mod fixture;
pub mod geometry;
pub mod parts;
pub mod ply;
pub mod prep;
pub mod readers;
pub mod subgraph;

#[cfg(test)]
mod tests;
