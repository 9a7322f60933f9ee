//! The one inference function: a model and a whole scene → its class and predicate
//! probabilities. Training's validation, `ksgn eval` and `ksgn predict` all call [`infer`].

use crate::{ModelError, SceneBatch, SceneGraphModel, SceneOutput};
use ksgn_vocab::SceneSample;
use tch::{Device, Kind, Tensor};

/// Model probabilities of one scene, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneProbabilities {
    /// `[N, n_classes]` softmax over classes per object.
    pub objects: Vec<f32>,
    /// `[E, n_predicates]` one sigmoid per predicate per candidate edge.
    pub predicates: Vec<f32>,
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(Device::Cpu).contiguous().view(-1))
        .expect("float tensor converts")
}

/// Runs `model` in eval mode without gradients on the whole scene `sample` and checks the output
/// shapes against `n_classes` and the sample's predicate count.
pub fn infer(
    model: &dyn SceneGraphModel,
    sample: &SceneSample,
    n_classes: usize,
) -> Result<SceneProbabilities, ModelError> {
    sample.check_shapes().map_err(|msg| ModelError::Sample { scan: sample.scan_id.clone(), msg })?;
    let batch = SceneBatch::from_sample(sample, model.device());
    let out = tch::no_grad(|| model.forward_t(&batch, false));
    probabilities(&out, sample, n_classes)
}

/// The probabilities of a whole-scene output `out` of `sample` (softmax, sigmoid), its shapes
/// checked against `n_classes` and the sample's counts: [`infer`]'s last half, for a caller that
/// ran the forward itself (the online mode's reused encodings).
pub fn probabilities(
    out: &SceneOutput,
    sample: &SceneSample,
    n_classes: usize,
) -> Result<SceneProbabilities, ModelError> {
    let (n, e) = (sample.n_objects() as i64, sample.n_edges() as i64);
    let (c, r) = (n_classes as i64, sample.n_predicates as i64);
    let shape_err = |what, got: Vec<i64>, expected: Vec<i64>| ModelError::OutputShape {
        scan: sample.scan_id.clone(),
        what,
        got,
        expected,
    };
    if out.object_logits.size() != [n, c] {
        return Err(shape_err("object logits", out.object_logits.size(), vec![n, c]));
    }
    if out.predicate_logits.size() != [e, r] {
        return Err(shape_err("predicate logits", out.predicate_logits.size(), vec![e, r]));
    }
    Ok(SceneProbabilities {
        objects: to_vec(&out.object_logits.softmax(-1, Kind::Float)),
        predicates: to_vec(&out.predicate_logits.sigmoid()),
    })
}
