//! Inference precision: a model whose weights were cast to bf16 computes on bf16 inputs and
//! hands back f32 logits, so everything after the forward pass (softmax, metrics, graphs) is
//! unchanged. [`AtPrecision::cast`] is the one place that does it (the run loader calls it).
//!
//! bf16 pays only where libtorch has a bf16 GEMM (oneDNN on AVX-512-BF16 or AMX); on a CPU
//! without one libtorch falls back to a scalar loop (measured by `cargo run --release -p ksgn-model --example bf16_matmul`).

use crate::{EncodedForward, SceneBatch, SceneGraphModel, SceneInputs, SceneOutput, SceneShape};
use serde::{Deserialize, Serialize};
use tch::{nn::VarStore, Kind, Tensor};

/// The floating-point type of weights and activations during inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Precision {
    /// 32-bit floats, as trained.
    #[default]
    Fp32,
    /// bfloat16 weights and activations (8-bit mantissa; GEMMs accumulate in f32).
    Bf16,
}

impl Precision {
    pub fn kind(self) -> Kind {
        match self {
            Precision::Fp32 => Kind::Float,
            Precision::Bf16 => Kind::BFloat16,
        }
    }

    /// `fp32`, `bf16`.
    pub fn id(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

/// A model run at a precision: the batch's float inputs are cast to it, the logits back to f32.
pub struct AtPrecision {
    model: Box<dyn SceneGraphModel>,
    precision: Precision,
}

impl AtPrecision {
    /// Casts every floating-point variable of `vs` (the weights of `model`) to `precision` and
    /// wraps `model`; at fp32 the model is returned as it is. KSGN's fixed buffers (adjacencies,
    /// GloVe features) are outside the VarStore and follow its weights' kind in the forward.
    pub fn cast(vs: &mut VarStore, model: Box<dyn SceneGraphModel>, precision: Precision) -> Box<dyn SceneGraphModel> {
        match precision {
            Precision::Fp32 => model,
            Precision::Bf16 => {
                vs.bfloat16();
                Box::new(AtPrecision { model, precision })
            }
        }
    }
}

impl SceneGraphModel for AtPrecision {
    fn device(&self) -> tch::Device {
        self.model.device()
    }

    fn forward_t(&self, batch: &SceneBatch, train: bool) -> SceneOutput {
        let out = self.model.forward_t(&batch.to_float_kind(self.precision.kind()), train);
        SceneOutput {
            object_logits: out.object_logits.to_kind(Kind::Float),
            predicate_logits: out.predicate_logits.to_kind(Kind::Float),
        }
    }

    /// The wrapped model's supervised readouts, computed at the cast precision and returned in
    /// f32 as [`SceneGraphModel::forward_t`]'s.
    fn training_outputs(&self, batch: &SceneBatch, train: bool) -> crate::TrainingOutputs {
        let t = self.model.training_outputs(&batch.to_float_kind(self.precision.kind()), train);
        let f32 = |x: tch::Tensor| x.to_kind(Kind::Float);
        crate::TrainingOutputs {
            output: SceneOutput {
                object_logits: f32(t.output.object_logits),
                predicate_logits: f32(t.output.predicate_logits),
            },
            auxiliary: t
                .auxiliary
                .into_iter()
                .map(|a| crate::AuxiliaryReadout {
                    object_logits: f32(a.object_logits),
                    predicate_logits: a.predicate_logits.map(f32),
                })
                .collect(),
        }
    }

    fn encoded(&self) -> Option<&dyn EncodedForward> {
        self.model.encoded().map(|_| self as &dyn EncodedForward)
    }
}

/// The wrapped model's split at the cast precision: inputs cast to it, encodings stay in it,
/// logits come back in f32 (as [`AtPrecision::forward_t`]).
impl EncodedForward for AtPrecision {
    fn encode_objects(&self, object_points: &Tensor) -> Tensor {
        self.inner().encode_objects(&object_points.to_kind(self.precision.kind()))
    }

    fn encode_edges(&self, union_points: &Tensor) -> Tensor {
        self.inner().encode_edges(&union_points.to_kind(self.precision.kind()))
    }

    fn forward_encoded(&self, objects: &Tensor, edges: &Tensor, inputs: SceneInputs, train: bool) -> SceneOutput {
        let k = self.precision.kind();
        let (object_context, union_context, edge_descriptor) =
            (inputs.object_context.to_kind(k), inputs.union_context.to_kind(k), inputs.edge_descriptor.to_kind(k));
        let inputs = SceneInputs {
            object_context: &object_context,
            union_context: &union_context,
            edge_descriptor: &edge_descriptor,
            edge_index: inputs.edge_index,
        };
        let out = self.inner().forward_encoded(objects, edges, inputs, train);
        SceneOutput {
            object_logits: out.object_logits.to_kind(Kind::Float),
            predicate_logits: out.predicate_logits.to_kind(Kind::Float),
        }
    }

    fn forward_flops(&self, shape: SceneShape) -> Vec<(&'static str, f64)> {
        self.inner().forward_flops(shape)
    }
}

impl AtPrecision {
    /// The wrapped model's split; [`SceneGraphModel::encoded`] offers this wrapper's only when
    /// the wrapped model has one.
    fn inner(&self) -> &dyn EncodedForward {
        self.model.encoded().expect("AtPrecision::encoded is Some only when the wrapped model has the split")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::*;
    use crate::{ModelConfig, ModelKind};
    use tch::nn::OptimizerConfig;

    /// A tiny model of each kind, trained deterministically on a few random scenes (so its
    /// logits are not those of the initialisation), predicts the same in bf16 as in fp32:
    /// object argmax agrees on ≥ 90 % of the objects, predicate decisions (sigmoid ≥ 0.5) on
    /// ≥ 95 % of the outputs, and logits lie within 0.05 + 2 % of the scene's fp32 logit range
    /// (bf16 keeps 8 mantissa bits, ~0.4 % per rounding, compounded over the layers): all of them
    /// for SGPN and SGFN, ≥ 95 % for KSGN, whose top-k bridges are discontinuous (a near-tie that
    /// flips moves some logits of the next step by a large step; measured up to 30 % of the range).
    #[test]
    fn bf16_predictions_agree_with_fp32() {
        let _rng = rng_lock();
        for kind in ModelKind::ALL {
            let cfg = small_config(kind);
            let kg = (kind == ModelKind::Ksgn).then(|| test_kg(ksgn_kg_build::KgVariant::External, 100));
            let (mut vs, model) = make(&cfg, kg.as_ref(), 11);
            let train: Vec<SceneBatch> = (0..4).map(|i| random_batch(6, 20, 32, 32, 40 + i)).collect();
            let mut opt = tch::nn::Adam::default().build(&vs, 3e-3).unwrap();
            for i in 0..60 {
                opt.backward_step(&loss(model.as_ref(), &train[i % train.len()], true));
            }
            let test: Vec<SceneBatch> = (0..6).map(|i| random_batch(8, 30, 32, 32, 60 + i)).collect();
            let fp32: Vec<SceneOutput> = test.iter().map(|b| tch::no_grad(|| model.forward_t(b, false))).collect();
            let model = AtPrecision::cast(&mut vs, model, Precision::Bf16);
            assert!(vs.trainable_variables().iter().all(|t| t.kind() == Kind::BFloat16));
            let (mut objects, mut objects_same, mut preds, mut preds_same) = (0i64, 0i64, 0i64, 0i64);
            let (mut logits, mut logits_close, mut worst) = (0i64, 0i64, 0f64);
            for (b, want) in test.iter().zip(&fp32) {
                let got = tch::no_grad(|| model.forward_t(b, false));
                assert_eq!(got.object_logits.kind(), Kind::Float, "{kind}: logits come back as f32");
                for (g, w) in
                    [(&got.object_logits, &want.object_logits), (&got.predicate_logits, &want.predicate_logits)]
                {
                    let range = (w.max() - w.min()).double_value(&[]);
                    let diff = (g - w).abs();
                    worst = worst.max(diff.max().double_value(&[]) / range);
                    logits += w.numel() as i64;
                    logits_close += diff.le(0.05 + 0.02 * range).sum(Kind::Int64).int64_value(&[]);
                }
                objects += want.object_logits.size()[0];
                objects_same += got
                    .object_logits
                    .argmax(1, false)
                    .eq_tensor(&want.object_logits.argmax(1, false))
                    .sum(Kind::Int64)
                    .int64_value(&[]);
                preds += want.predicate_logits.numel() as i64;
                preds_same += got
                    .predicate_logits
                    .ge(0.0)
                    .eq_tensor(&want.predicate_logits.ge(0.0))
                    .sum(Kind::Int64)
                    .int64_value(&[]);
            }
            let (obj_agree, pred_agree) = (objects_same as f64 / objects as f64, preds_same as f64 / preds as f64);
            let close = logits_close as f64 / logits as f64;
            eprintln!(
                "{kind}: bf16 vs fp32 object argmax agreement {obj_agree:.3}, predicate decisions {pred_agree:.3}, \
                 logits within tolerance {close:.3}, largest difference {worst:.3} of the range"
            );
            let need = if kind == ModelKind::Ksgn { 0.95 } else { 1.0 };
            assert!(close >= need, "{kind}: {close} of the logits within tolerance, need {need}");
            assert!(obj_agree >= 0.9, "{kind}: object argmax agreement {obj_agree}");
            assert!(pred_agree >= 0.95, "{kind}: predicate decision agreement {pred_agree}");
        }
    }

    /// Small widths of each model for the precision test.
    fn small_config(kind: ModelKind) -> ModelConfig {
        match kind {
            ModelKind::Sgpn => ModelConfig::Sgpn(crate::sgpn::Config::quick()),
            ModelKind::Sgfn => ModelConfig::Sgfn(crate::sgfn::Config::quick()),
            ModelKind::Ksgn => ModelConfig::Ksgn(crate::ksgn::Config {
                point_widths: vec![16, 32],
                point_dim: 32,
                hidden: 32,
                steps: 2,
                top_k: 2,
                ..crate::ksgn::Config::quick()
            }),
        }
    }
}
