//! From model outputs to a scene graph: softmax over classes per object, one sigmoid per
//! predicate per candidate edge, triplets kept at score ≥ threshold.

use crate::error::{PredictError, Result};
use crate::graph::{Aabb, ClassScore, GraphMetadata, GraphObject, GraphRelationship, SceneGraph, SCHEMA_VERSION};
use ksgn_model::{SceneGraphModel, SceneProbabilities};
use ksgn_pointcloud::parts::ObjectGeometry;
use ksgn_pointcloud::prep::PreparedScan;
use ksgn_vocab::{LabelSet, SceneSample};

/// Settings of one prediction (recorded in the graph's metadata).
#[derive(Debug, Clone, PartialEq)]
pub struct PredictConfig {
    /// `sgpn`, `sgfn` or `ksgn`.
    pub model_name: String,
    /// Where the weights came from (`None`: untrained).
    pub checkpoint: Option<String>,
    pub predicate_threshold: f32,
    /// Class alternatives per object (at most 5 by the schema).
    pub top_k: usize,
    /// Recorded for the reader; enforced by [`ksgn_pointcloud::config::PrepConfig`].
    pub min_points_per_object: usize,
}

impl Default for PredictConfig {
    fn default() -> Self {
        PredictConfig {
            model_name: "ksgn".into(),
            checkpoint: None,
            predicate_threshold: 0.5,
            top_k: 5,
            min_points_per_object: 10,
        }
    }
}

/// Runs the model (inference mode, no gradients) and returns its probabilities.
pub fn run_model(model: &dyn SceneGraphModel, sample: &SceneSample, labels: &LabelSet) -> Result<SceneProbabilities> {
    Ok(ksgn_model::infer(model, sample, labels.n_classes())?)
}

/// Geometry estimated from a sample alone (when the raw points are not at hand): centroid =
/// mean of the sampled points, box = centroid ± half the sampled box size, `n_points` = P.
pub fn geometry_from_sample(sample: &SceneSample) -> Vec<ObjectGeometry> {
    let d = ksgn_vocab::CONTEXT_DIM;
    sample
        .object_ids
        .iter()
        .enumerate()
        .map(|(i, &id)| {
            let ctx = &sample.object_context[i * d..(i + 1) * d];
            let centroid = [ctx[0], ctx[1], ctx[2]];
            ObjectGeometry {
                id,
                n_points: sample.points_per_object,
                centroid,
                min: [0, 1, 2].map(|k| centroid[k] - ctx[6 + k] / 2.0),
                max: [0, 1, 2].map(|k| centroid[k] + ctx[6 + k] / 2.0),
            }
        })
        .collect()
}

/// Builds the graph from probabilities (pure; the model is not involved).
pub fn graph_from_probabilities(
    sample: &SceneSample,
    geometry: &[ObjectGeometry],
    probs: &SceneProbabilities,
    labels: &LabelSet,
    cfg: &PredictConfig,
) -> SceneGraph {
    let c = labels.n_classes();
    let r = labels.n_predicates();
    let k = cfg.top_k.clamp(1, 5).min(c);
    let objects: Vec<GraphObject> = sample
        .object_ids
        .iter()
        .enumerate()
        .map(|(i, &id)| {
            let p = &probs.objects[i * c..(i + 1) * c];
            let mut order: Vec<usize> = (0..c).collect();
            // Ties broken by class index, so the order is deterministic.
            order.sort_by(|&a, &b| p[b].total_cmp(&p[a]).then(a.cmp(&b)));
            let top5: Vec<ClassScore> = order[..k]
                .iter()
                .map(|&j| ClassScore { class: labels.classes[j].clone(), probability: p[j] })
                .collect();
            let g = geometry[i];
            GraphObject {
                id,
                class: labels.classes[order[0]].clone(),
                class_index: order[0],
                probability: p[order[0]],
                top5,
                centroid: g.centroid,
                aabb: Aabb { min: g.min, max: g.max },
                n_points: g.n_points,
            }
        })
        .collect();
    let mut relationships = Vec::new();
    for (e, [s, o]) in sample.edges.iter().enumerate() {
        for q in 0..r {
            let score = probs.predicates[e * r + q];
            if score >= cfg.predicate_threshold {
                relationships.push(GraphRelationship {
                    subject: sample.object_ids[*s as usize],
                    predicate: labels.predicate_name(q).to_string(),
                    predicate_id: labels.predicate_ids[q],
                    object: sample.object_ids[*o as usize],
                    score,
                });
            }
        }
    }
    relationships.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.subject.cmp(&b.subject))
            .then(a.object.cmp(&b.object))
            .then(a.predicate_id.cmp(&b.predicate_id))
    });
    SceneGraph {
        schema: SCHEMA_VERSION.to_string(),
        scan_id: sample.scan_id.clone(),
        metadata: GraphMetadata {
            model: cfg.model_name.clone(),
            setting: labels.setting,
            checkpoint: cfg.checkpoint.clone(),
            predicate_threshold: cfg.predicate_threshold,
            top_k: k,
            min_points_per_object: cfg.min_points_per_object,
            n_candidate_edges: sample.n_edges(),
        },
        objects,
        relationships,
    }
}

/// Predicts the scene graph of a sample; object geometry is estimated from the sample
/// ([`geometry_from_sample`]). Use [`predict_prepared`] when the raw points are known.
pub fn predict_scene(
    model: &dyn SceneGraphModel,
    sample: &SceneSample,
    labels: &LabelSet,
    cfg: &PredictConfig,
) -> Result<SceneGraph> {
    check_sample(sample, labels)?;
    let probs = run_model(model, sample, labels)?;
    Ok(graph_from_probabilities(sample, &geometry_from_sample(sample), &probs, labels, cfg))
}

/// Predicts the scene graph of a prepared scan (exact centroids, boxes and point counts).
pub fn predict_prepared(
    model: &dyn SceneGraphModel,
    prepared: &PreparedScan,
    labels: &LabelSet,
    cfg: &PredictConfig,
) -> Result<SceneGraph> {
    check_sample(&prepared.sample, labels)?;
    let probs = run_model(model, &prepared.sample, labels)?;
    Ok(graph_from_probabilities(&prepared.sample, &prepared.geometry, &probs, labels, cfg))
}

pub(crate) fn check_sample(sample: &SceneSample, labels: &LabelSet) -> Result<()> {
    let err = |msg: String| PredictError::Sample { scan: sample.scan_id.clone(), msg };
    sample.check_shapes().map_err(err)?;
    if sample.n_predicates != labels.n_predicates() {
        return Err(err(format!(
            "sample has {} predicate outputs, setting {} has {}",
            sample.n_predicates,
            labels.setting,
            labels.n_predicates()
        )));
    }
    if sample.n_objects() == 0 {
        return Err(PredictError::NoObjects { scan: sample.scan_id.clone() });
    }
    Ok(())
}
