//! The one batch type every model consumes: a [`SceneSample`] as tensors.

use ksgn_vocab::{SceneSample, CONTEXT_DIM};
use tch::{Device, Kind, Tensor};

/// One scene (scan or sub-graph) as tensors. N objects, E edges, C channels, R predicates.
#[derive(Debug)]
pub struct SceneBatch {
    /// `[N, C, P]` object points (unit sphere).
    pub object_points: Tensor,
    /// `[N, 11]` object context vectors.
    pub object_context: Tensor,
    /// `[2, E]` int64: row 0 subject, row 1 object.
    pub edge_index: Tensor,
    /// `[E, C + 1, Pu]` union points with the subject/object mask channel.
    pub union_points: Tensor,
    /// `[E, 11]` union context vectors.
    pub union_context: Tensor,
    /// `[E, 11]` SGFN edge descriptors.
    pub edge_descriptor: Tensor,
    /// `[N]` int64 class targets.
    pub object_labels: Tensor,
    /// `[E, R]` multi-hot predicate targets.
    pub predicate_targets: Tensor,
}

impl SceneBatch {
    pub fn from_sample(s: &SceneSample, device: Device) -> SceneBatch {
        let (n, e) = (s.n_objects() as i64, s.n_edges() as i64);
        let (c, p, pu) = (s.channels as i64, s.points_per_object as i64, s.points_per_union as i64);
        let d = CONTEXT_DIM as i64;
        let f = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).reshape(shape).to_device(device);
        let (subj, obj): (Vec<i64>, Vec<i64>) = s.edges.iter().map(|[a, b]| (*a as i64, *b as i64)).unzip();
        let edge_index = Tensor::stack(&[Tensor::from_slice(&subj), Tensor::from_slice(&obj)], 0)
            .to_kind(Kind::Int64)
            .reshape([2, e])
            .to_device(device);
        SceneBatch {
            object_points: f(&s.object_points, &[n, c, p]),
            object_context: f(&s.object_context, &[n, d]),
            edge_index,
            union_points: f(&s.union_points, &[e, c + 1, pu]),
            union_context: f(&s.union_context, &[e, d]),
            edge_descriptor: f(&s.edge_descriptor, &[e, d]),
            object_labels: Tensor::from_slice(&s.object_labels).to_device(device),
            predicate_targets: f(&s.predicate_targets, &[e, s.n_predicates as i64]),
        }
    }

    /// The same scene on `device` (every tensor moved; a no-op on the device it is on).
    pub fn to_device(&self, device: Device) -> SceneBatch {
        SceneBatch {
            object_points: self.object_points.to_device(device),
            object_context: self.object_context.to_device(device),
            edge_index: self.edge_index.to_device(device),
            union_points: self.union_points.to_device(device),
            union_context: self.union_context.to_device(device),
            edge_descriptor: self.edge_descriptor.to_device(device),
            object_labels: self.object_labels.to_device(device),
            predicate_targets: self.predicate_targets.to_device(device),
        }
    }

    /// The same scene with its float inputs (points, contexts, edge descriptors) in `kind`, for
    /// a model whose weights are in `kind` ([`crate::AtPrecision`]); labels and targets stay.
    pub fn to_float_kind(&self, kind: Kind) -> SceneBatch {
        SceneBatch {
            object_points: self.object_points.to_kind(kind),
            object_context: self.object_context.to_kind(kind),
            edge_index: self.edge_index.shallow_clone(),
            union_points: self.union_points.to_kind(kind),
            union_context: self.union_context.to_kind(kind),
            edge_descriptor: self.edge_descriptor.to_kind(kind),
            object_labels: self.object_labels.shallow_clone(),
            predicate_targets: self.predicate_targets.shallow_clone(),
        }
    }

    pub fn n_objects(&self) -> i64 {
        self.object_points.size()[0]
    }

    pub fn n_edges(&self) -> i64 {
        self.edge_index.size()[1]
    }

    /// Checks that all shapes agree with each other and with `point_channels` C, and that every
    /// edge index lies in `0..N`; the models assume a checked batch.
    pub fn check(&self, point_channels: i64) -> Result<(), crate::ModelError> {
        let bad = |what: &str, got: Vec<i64>, want: String| -> Result<(), crate::ModelError> {
            Err(crate::ModelError::Batch(format!("{what} has shape {got:?}, expected {want}")))
        };
        let op = self.object_points.size();
        if op.len() != 3 || op[1] != point_channels {
            return bad("object_points", op, format!("[N, {point_channels}, P]"));
        }
        let n = op[0];
        let ei = self.edge_index.size();
        if ei.len() != 2 || ei[0] != 2 || self.edge_index.kind() != Kind::Int64 {
            return bad("edge_index", ei, "[2, E] int64".into());
        }
        let e = ei[1];
        let d = CONTEXT_DIM as i64;
        let up = self.union_points.size();
        if up.len() != 3 || up[0] != e || up[1] != point_channels + 1 {
            return bad("union_points", up, format!("[{e}, {}, Pu]", point_channels + 1));
        }
        for (what, t, rows) in [
            ("object_context", &self.object_context, n),
            ("union_context", &self.union_context, e),
            ("edge_descriptor", &self.edge_descriptor, e),
        ] {
            if t.size() != [rows, d] {
                return bad(what, t.size(), format!("[{rows}, {d}]"));
            }
        }
        if self.object_labels.size() != [n] {
            return bad("object_labels", self.object_labels.size(), format!("[{n}]"));
        }
        let pt = self.predicate_targets.size();
        if pt.len() != 2 || pt[0] != e {
            return bad("predicate_targets", pt, format!("[{e}, R]"));
        }
        if e > 0 {
            let (lo, hi) = (self.edge_index.min().int64_value(&[]), self.edge_index.max().int64_value(&[]));
            if lo < 0 || hi >= n {
                return Err(crate::ModelError::Batch(format!(
                    "edge_index has node index {} outside 0..{n}",
                    if lo < 0 { lo } else { hi }
                )));
            }
        }
        Ok(())
    }
}

/// What every model returns.
#[derive(Debug)]
pub struct SceneOutput {
    /// `[N, n_classes]` object logits (softmax over classes).
    pub object_logits: Tensor,
    /// `[E, n_predicates]` predicate logits (one sigmoid per predicate).
    pub predicate_logits: Tensor,
}

/// A scene-graph network: SGPN, SGFN or KSGN.
pub trait SceneGraphModel {
    /// `train` switches dropout on. Expects a batch that passes [`SceneBatch::check`].
    fn forward_t(&self, batch: &SceneBatch, train: bool) -> SceneOutput;

    /// Where the weights are: batches for [`SceneGraphModel::forward_t`] go there.
    fn device(&self) -> tch::Device;

    /// What training supervises for one batch: the output and the model's other supervised
    /// readouts (none by default). The trainer adds each readout's loss to the output's, in the
    /// order given; models that supervise more than their output (KSGN's deep supervision) say
    /// so here, so the trainer knows no model by name.
    fn training_outputs(&self, batch: &SceneBatch, train: bool) -> TrainingOutputs {
        TrainingOutputs { output: self.forward_t(batch, train), auxiliary: Vec::new() }
    }

    /// The model as per-row encoders and the rest ([`EncodedForward`]), for callers that reuse
    /// encodings (the online mode) or time the parts; `None` for a model without the split.
    fn encoded(&self) -> Option<&dyn EncodedForward> {
        None
    }
}

/// The sizes of one scene, for FLOP counts: N objects, E edges, P and Pu points per object and
/// union.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneShape {
    pub n: i64,
    pub e: i64,
    pub p: i64,
    pub pu: i64,
}

/// The inputs of a scene other than its points.
#[derive(Debug, Clone, Copy)]
pub struct SceneInputs<'a> {
    /// `[N, 11]`.
    pub object_context: &'a Tensor,
    /// `[E, 11]`.
    pub union_context: &'a Tensor,
    /// `[E, 11]`.
    pub edge_descriptor: &'a Tensor,
    /// `[2, E]` int64.
    pub edge_index: &'a Tensor,
}

/// A model whose forward pass is `forward_encoded(encode_objects(..), encode_edges(..), ..)`
/// (its `forward_t` is exactly that): the PointNets of the object and union points, then the
/// rest. Row i of a PointNet's output depends only on the points of set i, so an object (or
/// edge) whose points did not change keeps its encoding. Everything else, the small projections
/// of the encodings included, runs in [`EncodedForward::forward_encoded`] on every row: a GEMM
/// of a few rows need not give the bits the same rows give inside a larger one (measured: it
/// differs in the last bit for KSGN's projections), while the PointNets' GEMMs have at least P
/// rows per set.
pub trait EncodedForward {
    /// `[N, C, P]` object points → `[N, D]` object encodings.
    fn encode_objects(&self, object_points: &Tensor) -> Tensor;
    /// `[E, C + 1, Pu]` union points → `[E, D']` edge encodings (`D'` = 0 for a model without
    /// a union encoder).
    fn encode_edges(&self, union_points: &Tensor) -> Tensor;
    /// The rest of the forward pass from the encodings and the scene's other inputs.
    fn forward_encoded(&self, objects: &Tensor, edges: &Tensor, inputs: SceneInputs, train: bool) -> SceneOutput;
    /// Multiply-add FLOPs (2 per multiply-add) of one forward pass, per component of
    /// [`crate::profile`], counted from the layer shapes: every matmul as executed (dense, zeros
    /// included); element-wise ops, scatters and gathers are not counted.
    fn forward_flops(&self, shape: SceneShape) -> Vec<(&'static str, f64)>;
}

impl SceneBatch {
    /// `encoded.forward_encoded` of this batch's encodings: what `forward_t` of such a model is.
    pub fn forward_with(&self, encoded: &dyn EncodedForward, train: bool) -> SceneOutput {
        let objects = encoded.encode_objects(&self.object_points);
        let edges = encoded.encode_edges(&self.union_points);
        encoded.forward_encoded(&objects, &edges, self.inputs(), train)
    }

    /// The inputs other than the points.
    pub fn inputs(&self) -> SceneInputs<'_> {
        SceneInputs {
            object_context: &self.object_context,
            union_context: &self.union_context,
            edge_descriptor: &self.edge_descriptor,
            edge_index: &self.edge_index,
        }
    }
}

/// The readouts one training step supervises ([`SceneGraphModel::training_outputs`]).
#[derive(Debug)]
pub struct TrainingOutputs {
    /// The model's output (what [`SceneGraphModel::forward_t`] returns).
    pub output: SceneOutput,
    /// Further supervised readouts, in the order their losses are summed.
    pub auxiliary: Vec<AuxiliaryReadout>,
}

/// One further supervised readout. Its loss is weighted as the output's: `λ·L_obj`, plus
/// `L_pred` when it has predicate logits.
#[derive(Debug)]
pub struct AuxiliaryReadout {
    /// `[N, n_classes]`.
    pub object_logits: Tensor,
    /// `[E, n_predicates]`, or `None`: a readout of the objects only.
    pub predicate_logits: Option<Tensor>,
}
