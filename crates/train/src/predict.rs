//! From a model and whole scans to `ksgn_eval` predictions and metrics.

use crate::engine::Validator;
use crate::error::{Result, TrainError};
use ksgn_eval::{EvalConfig, Metrics, ScenePrediction};
use ksgn_model::{SceneBatch, SceneGraphModel};
use ksgn_vocab::{LabelSet, SceneSample};
use tch::{Device, Kind, Tensor};

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).contiguous().view(-1)).expect("float tensor converts")
}

/// Runs the model in eval mode on one whole scan: softmax object probabilities `[N, C]` and
/// sigmoid predicate probabilities `[E, R]`, with the scan's ground truth.
pub fn predict_scene(model: &dyn SceneGraphModel, scan: &SceneSample, n_classes: usize) -> Result<ScenePrediction> {
    scan.check_shapes().map_err(|msg| TrainError::BadSample { scan_id: scan.scan_id.clone(), msg })?;
    let batch = SceneBatch::from_sample(scan, Device::Cpu);
    let out = tch::no_grad(|| model.forward_t(&batch, false));
    let object_probs = to_vec(&out.object_logits.softmax(-1, Kind::Float));
    let predicate_probs = if scan.n_edges() == 0 { Vec::new() } else { to_vec(&out.predicate_logits.sigmoid()) };
    Ok(ScenePrediction {
        scan_id: scan.scan_id.clone(),
        n_classes,
        n_predicates: scan.n_predicates,
        object_probs,
        object_labels: scan.object_labels.clone(),
        edges: scan.edges.clone(),
        predicate_probs,
        predicate_targets: scan.predicate_targets.clone(),
        gt_triplets: scan.gt_triplets.clone(),
    })
}

/// Predicts and evaluates whole scans (scans without objects are skipped).
pub fn evaluate_scans(
    model: &dyn SceneGraphModel,
    scans: &[SceneSample],
    labels: &LabelSet,
    cfg: &EvalConfig,
) -> Result<Metrics> {
    let preds = scans
        .iter()
        .filter(|s| s.n_objects() > 0)
        .map(|s| predict_scene(model, s, labels.n_classes()))
        .collect::<Result<Vec<_>>>()?;
    ksgn_eval::evaluate(&preds, labels, cfg).map_err(|e| TrainError::stage("evaluation", e))
}

/// The validator of real runs: every scalar of [`Metrics::scalars`] except the constant counts.
pub struct EvalValidator<'a> {
    pub labels: &'a LabelSet,
    pub config: EvalConfig,
}

impl Validator for EvalValidator<'_> {
    fn validate(&self, model: &dyn SceneGraphModel, scans: &[SceneSample]) -> Result<Vec<(String, f64)>> {
        let m = evaluate_scans(model, scans, self.labels, &self.config)?;
        Ok(m.scalars().into_iter().filter(|(k, _)| !k.starts_with("count_")).map(|(k, v)| (k.to_string(), v)).collect())
    }
}
