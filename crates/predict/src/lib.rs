//! Scene-graph prediction for one scan, its pictures and the online mode.
//!
//! * [`input`]: a 3RScan scan folder or a bare PLY (x, y, z, per-vertex instance id) →
//!   [`ksgn_pointcloud::PointCloud`]; its sample comes from [`ksgn_pointcloud::prep::SampleBuilder`]
//!   (the training preprocessing's builder, without the subsampling caps).
//! * [`infer::predict_scene`]: a model and a sample → [`graph::SceneGraph`] (softmax objects,
//!   sigmoid predicates, threshold).
//! * [`render`] (DOT, SVG), [`ply_io`] (class-coloured PLY), [`output::write_outputs`] (all files,
//!   atomically), [`schema`] (the documented JSON Schema and a validator).
//! * [`online`]: growing partial scans of one scene, one graph per frame, parts reused and
//!   (through [`reuse`]) the model encodings of unchanged objects and edges.
//!
//! The model comes from a training run directory through `ksgn_run::load_model`.

pub mod error;
pub mod graph;
pub mod infer;
pub mod input;
pub mod layout;
pub mod online;
pub mod output;
pub mod pipeline;
pub mod ply_io;
pub mod render;
pub mod reuse;
pub mod schema;

pub use error::{PredictError, Result};
pub use graph::{Aabb, ClassScore, GraphMetadata, GraphObject, GraphRelationship, SceneGraph};

#[cfg(test)]
mod tests;
