//! One preprocessed scene (a whole scan or a sub-graph of it), the unit every model consumes.
//!
//! Produced by `ksgn-pointcloud` (prep), turned into tensors by `ksgn-model::SceneBatch`.
//! All arrays are flat, row-major, `f32` / `i64`, with the shapes given on each field
//! (N objects, E candidate edges, C point channels, P points per object, Pu union points,
//! R predicate outputs of the setting, D = [`crate::CONTEXT_DIM`] = 11).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneSample {
    pub scan_id: String,
    /// Instance ids (`objectId`) of the N objects, in node order.
    pub object_ids: Vec<u32>,
    /// Point channels C of `object_points` (3 = xyz, 6 = xyz + rgb in [−1, 1]).
    pub channels: usize,
    /// Points per object P.
    pub points_per_object: usize,
    /// Points per union Pu.
    pub points_per_union: usize,
    /// `[N, C, P]`: sampled object points, centred and scaled to the unit sphere.
    pub object_points: Vec<f32>,
    /// `[N, 11]`: centroid, std (unbiased), box size, volume, max length of the raw sampled points.
    pub object_context: Vec<f32>,
    /// `[E]` pairs `(subject, object)` of node indices: the candidate edges, both directions.
    pub edges: Vec<[u32; 2]>,
    /// `[E, C + 1, Pu]`: union points of subject and object, channel C = mask
    /// (1 subject, 2 object, 0 other scene points inside the union box), xyz zero-mean.
    pub union_points: Vec<f32>,
    /// `[E, 11]`: the 11-d context vector of the union points.
    pub union_context: Vec<f32>,
    /// `[E, 11]`: SGFN edge descriptor, subject − object convention
    /// (docs/reference-implementations.md §2.6).
    pub edge_descriptor: Vec<f32>,
    /// `[N]`: class index of every object in the setting; −1 = unknown (a scan prepared for
    /// prediction without semseg labels).
    pub object_labels: Vec<i64>,
    /// `[E, R]`: multi-hot predicate targets of every candidate edge (all zero = none).
    pub predicate_targets: Vec<f32>,
    /// Number of predicate outputs R.
    pub n_predicates: usize,
    /// Every ground-truth `(subject, object, predicate output)` among the N objects, including
    /// pairs that are not candidate edges (they count as misses in RE).
    pub gt_triplets: Vec<[u32; 3]>,
}

impl SceneSample {
    pub fn n_objects(&self) -> usize {
        self.object_ids.len()
    }

    pub fn n_edges(&self) -> usize {
        self.edges.len()
    }

    /// Checks that every array has the length its shape implies.
    pub fn check_shapes(&self) -> Result<(), String> {
        let (n, e, c, r) = (self.n_objects(), self.n_edges(), self.channels, self.n_predicates);
        let d = crate::CONTEXT_DIM;
        let want = [
            ("object_points", self.object_points.len(), n * c * self.points_per_object),
            ("object_context", self.object_context.len(), n * d),
            ("union_points", self.union_points.len(), e * (c + 1) * self.points_per_union),
            ("union_context", self.union_context.len(), e * d),
            ("edge_descriptor", self.edge_descriptor.len(), e * d),
            ("object_labels", self.object_labels.len(), n),
            ("predicate_targets", self.predicate_targets.len(), e * r),
        ];
        for (name, got, expected) in want {
            if got != expected {
                return Err(format!("{}: {name} has {got} values, expected {expected}", self.scan_id));
            }
        }
        if let Some(bad) = self.edges.iter().find(|[s, o]| *s as usize >= n || *o as usize >= n || s == o) {
            return Err(format!("{}: edge {bad:?} is out of range or a self-loop (N = {n})", self.scan_id));
        }
        if let Some(bad) =
            self.gt_triplets.iter().find(|t| t[0] as usize >= n || t[1] as usize >= n || t[2] as usize >= r)
        {
            return Err(format!("{}: ground-truth triplet {bad:?} is out of range", self.scan_id));
        }
        Ok(())
    }
}
