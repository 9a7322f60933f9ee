//! Small hand-made inputs for tests of this crate and its users: random valid [`SceneSample`]s
//! and a tiny [`SceneGraphModel`] (a few linear layers with dropout), so a training run takes
//! milliseconds per iteration.

use ksgn_model::{SceneBatch, SceneGraphModel, SceneOutput};
use ksgn_vocab::{SceneSample, CONTEXT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::nn::{self, Module};
use tch::Tensor;

/// A random scan of `n_objects` objects, fully connected directed candidate edges, labels in
/// `0..n_classes`, multi-hot targets over `n_predicates`, with signal: each object's context
/// encodes its class and each edge's union context encodes its targets, so a model can learn.
pub fn random_scene(scan_id: &str, n_objects: usize, n_classes: usize, n_predicates: usize, seed: u64) -> SceneSample {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (c, p, pu, d) = (3usize, 8usize, 8usize, CONTEXT_DIM);
    let object_labels: Vec<i64> = (0..n_objects).map(|_| rng.gen_range(0..n_classes) as i64).collect();
    let mut object_context = Vec::with_capacity(n_objects * d);
    for &l in &object_labels {
        for k in 0..d {
            let signal = if k == (l as usize % d) { 2.0 } else { 0.0 };
            object_context.push(signal + rng.gen_range(-0.3f32..0.3));
        }
    }
    let edges: Vec<[u32; 2]> = (0..n_objects as u32)
        .flat_map(|s| (0..n_objects as u32).filter(move |&o| o != s).map(move |o| [s, o]))
        .collect();
    let e = edges.len();
    let mut predicate_targets = vec![0f32; e * n_predicates];
    let mut gt_triplets = Vec::new();
    let mut union_context = Vec::with_capacity(e * d);
    for (i, [s, o]) in edges.iter().enumerate() {
        for r in 0..n_predicates {
            if rng.gen_bool(0.15) {
                predicate_targets[i * n_predicates + r] = 1.0;
                gt_triplets.push([*s, *o, r as u32]);
            }
        }
        for k in 0..d {
            let on = k < n_predicates && predicate_targets[i * n_predicates + k] > 0.0;
            union_context.push(if on { 2.0 } else { 0.0 } + rng.gen_range(-0.3f32..0.3));
        }
    }
    let mut uniform = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.gen_range(-1.0f32..1.0)).collect() };
    SceneSample {
        scan_id: scan_id.to_string(),
        object_ids: (1..=n_objects as u32).collect(),
        channels: c,
        points_per_object: p,
        points_per_union: pu,
        object_points: uniform(n_objects * c * p),
        object_context,
        edges,
        union_points: uniform(e * (c + 1) * pu),
        union_context,
        edge_descriptor: uniform(e * d),
        object_labels,
        predicate_targets,
        n_predicates,
        gt_triplets,
    }
}

/// A tiny scene-graph model: objects from their context vectors, predicates from the union
/// context and both endpoint embeddings. Dropout makes training depend on libtorch's generator.
pub struct TinyModel {
    obj_embed: nn::Linear,
    obj_head: nn::Linear,
    edge_head: nn::Linear,
}

impl TinyModel {
    pub fn new(p: &nn::Path, n_classes: usize, n_predicates: usize) -> TinyModel {
        let (d, h) = (CONTEXT_DIM as i64, 16i64);
        TinyModel {
            obj_embed: nn::linear(p / "obj_embed", d, h, Default::default()),
            obj_head: nn::linear(p / "obj_head", h, n_classes as i64, Default::default()),
            edge_head: nn::linear(p / "edge_head", d + 2 * h, n_predicates as i64, Default::default()),
        }
    }
}

impl SceneGraphModel for TinyModel {
    fn device(&self) -> tch::Device {
        self.obj_embed.ws.device()
    }

    fn forward_t(&self, batch: &SceneBatch, train: bool) -> SceneOutput {
        let h = self.obj_embed.forward(&batch.object_context).relu().dropout(0.2, train);
        let object_logits = self.obj_head.forward(&h);
        let subj = h.index_select(0, &batch.edge_index.get(0));
        let obj = h.index_select(0, &batch.edge_index.get(1));
        let edge_in = Tensor::cat(&[&batch.union_context, &subj, &obj], 1);
        SceneOutput { object_logits, predicate_logits: self.edge_head.forward(&edge_in) }
    }
}

/// libtorch's random generator is process-global, so tests that train (dropout, initialisation)
/// and compare results hold this lock to take turns instead of reseeding each other.
pub fn torch_lock() -> std::sync::MutexGuard<'static, ()> {
    static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}
