//! From a model and whole scans to `ksgn_eval` predictions and metrics (validation during
//! training and `ksgn eval`), through the one inference function [`ksgn_model::infer`].

use crate::engine::Validator;
use crate::error::Result;
use ksgn_eval::{EvalConfig, Metrics, ScenePrediction};
use ksgn_model::SceneGraphModel;
use ksgn_vocab::{LabelSet, SceneSample};

/// The model's probabilities on one whole scan, with the scan's ground truth.
pub fn predict_scene(model: &dyn SceneGraphModel, scan: &SceneSample, n_classes: usize) -> Result<ScenePrediction> {
    let probs = ksgn_model::infer(model, scan, n_classes)?;
    Ok(ScenePrediction {
        scan_id: scan.scan_id.clone(),
        n_classes,
        n_predicates: scan.n_predicates,
        object_probs: probs.objects,
        object_labels: scan.object_labels.clone(),
        edges: scan.edges.clone(),
        predicate_probs: probs.predicates,
        predicate_targets: scan.predicate_targets.clone(),
        gt_triplets: scan.gt_triplets.clone(),
    })
}

/// The model's predictions on whole scans (scans without objects are skipped).
pub fn predict_scans(
    model: &dyn SceneGraphModel,
    scans: &[SceneSample],
    n_classes: usize,
) -> Result<Vec<ScenePrediction>> {
    scans.iter().filter(|s| s.n_objects() > 0).map(|s| predict_scene(model, s, n_classes)).collect()
}

/// Predicts and evaluates whole scans (scans without objects are skipped).
pub fn evaluate_scans(
    model: &dyn SceneGraphModel,
    scans: &[SceneSample],
    labels: &LabelSet,
    cfg: &EvalConfig,
) -> Result<Metrics> {
    let preds = predict_scans(model, scans, labels.n_classes())?;
    Ok(ksgn_eval::evaluate(&preds, labels, cfg)?)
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
