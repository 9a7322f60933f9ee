//! SGFN (Wu et al., CVPR 2021, "SceneGraphFusion") as in 3DSSG `cvpr21` `src/model_SGFN.py`
//! (docs/reference-implementations.md §3.2–3.3): object PointNet + 8 spatial context features, an
//! edge-descriptor encoder, FAN (feature-wise attention) layers with max aggregation at the
//! subject, and the §3.1 classifier heads on the GNN node and edge features.

use crate::layers::{scatter_max, ClassifierHead, Mlp, PointNet};
use crate::{profile, EncodedForward, SceneBatch, SceneGraphModel, SceneInputs, SceneOutput, SceneShape};
use serde::{Deserialize, Serialize};
use tch::{nn, Tensor};

/// Layer sizes; [`Config::default`] is `[C]`'s `config_example.json` (2.94 M parameters for
/// 160 classes, 26 predicates, xyz input).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct Config {
    /// Hidden widths of the object PointNet.
    pub point_widths: Vec<i64>,
    /// Node feature width dn = PointNet output + 8 context features.
    pub node_dim: i64,
    /// Hidden widths of the edge-descriptor encoder (11 → widths → edge_dim).
    pub edge_widths: Vec<i64>,
    /// Edge feature width de.
    pub edge_dim: i64,
    /// Attention (value) width da.
    pub atten_dim: i64,
    /// Attention heads H (dn, de, da divisible by H).
    pub heads: i64,
    /// Number of FAN layers.
    pub gnn_layers: usize,
    /// Dropout inside the attention MLP (`DROP_OUT_ATTEN`).
    pub atten_dropout: f64,
    /// Dropout on node and edge features between FAN layers.
    pub gnn_dropout: f64,
    /// Hidden widths of the classifier heads.
    pub classifier_widths: [i64; 2],
    /// Dropout inside the classifier heads.
    pub classifier_dropout: f64,
}

impl Config {
    /// The paper preset's iteration budget: SGPN and SGFN are trained for 300K iterations in the paper
    /// (Section V-C, "Implementation details").
    pub const PAPER_ITERATIONS: u64 = 300_000;

    /// Small widths for CPU experiments: ~1500 training steps on 9-object / 72-edge sub-graphs
    /// take a few minutes on 2 cores (see the benchmark's "quick" rows). Without dropout: at the
    /// quick budget (5,000 iterations against the reference's 300,000) the reference's dropout
    /// keeps SGFN at the predicate prior, with no viewpoint predicate ever predicted; the
    /// validation grid selects dropout 0 (docs/findings.md, "Why the baselines missed viewpoint").
    pub fn quick() -> Self {
        Config {
            point_widths: vec![32, 64],
            node_dim: 128,
            edge_widths: vec![32, 64],
            edge_dim: 128,
            atten_dim: 128,
            classifier_widths: [128, 64],
            atten_dropout: 0.0,
            gnn_dropout: 0.0,
            classifier_dropout: 0.0,
            ..Config::default()
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            point_widths: vec![64, 128],
            node_dim: 256,
            edge_widths: vec![64, 128],
            edge_dim: 256,
            atten_dim: 256,
            heads: 4,
            gnn_layers: 2,
            atten_dropout: 0.5,
            gnn_dropout: 0.5,
            classifier_widths: [512, 256],
            classifier_dropout: 0.3,
        }
    }
}

impl Config {
    pub(crate) fn check(&self) -> Result<(), String> {
        let h = self.heads;
        if h <= 0 || self.node_dim % h != 0 || self.edge_dim % h != 0 || self.atten_dim % h != 0 {
            return Err(format!(
                "sgfn: node_dim {}, edge_dim {}, atten_dim {} must be divisible by heads {}",
                self.node_dim, self.edge_dim, self.atten_dim, h
            ));
        }
        if self.node_dim <= 8 {
            return Err(format!("sgfn: node_dim {} must exceed the 8 context features", self.node_dim));
        }
        Ok(())
    }
}

/// One FAN layer (docs/reference-implementations.md §3.3, `[C]` variant with dropout inside the
/// attention MLP).
#[derive(Debug)]
struct Fan {
    edge_update: Mlp,
    query: nn::Linear,
    key: nn::Linear,
    value: nn::Linear,
    att0: nn::Linear,
    att1: nn::Linear,
    node_update: Mlp,
    heads: i64,
    atten_dropout: f64,
}

impl Fan {
    fn new(p: &nn::Path, dn: i64, de: i64, da: i64, heads: i64, atten_dropout: f64) -> Self {
        let dqk = (dn + de) / heads;
        Fan {
            edge_update: Mlp::new(&(p / "edge_update"), &[2 * dn + de, dn + de, de], false, false),
            query: nn::linear(p / "query", dn, dn, Default::default()),
            key: nn::linear(p / "key", de, de, Default::default()),
            value: nn::linear(p / "value", dn, da, Default::default()),
            att0: nn::linear(p / "att0", dqk, dqk, Default::default()),
            att1: nn::linear(p / "att1", dqk, da / heads, Default::default()),
            node_update: Mlp::new(&(p / "node_update"), &[dn + da, dn + da, dn], false, false),
            heads,
            atten_dropout,
        }
    }

    /// `x [N, dn]`, `f [E, de]`; messages aggregate at the subject (flow `target_to_source`).
    fn forward_t(&self, x: &Tensor, f: &Tensor, subj: &Tensor, obj: &Tensor, train: bool) -> (Tensor, Tensor) {
        let (n, e, h) = (x.size()[0], f.size()[0], self.heads);
        // Explicit sizes: a view with -1 is undefined on a scene without edges.
        let (dn, de, da) = (x.size()[1], f.size()[1], self.value.ws.size()[0]);
        let xi = x.index_select(0, subj);
        let xj = x.index_select(0, obj);
        let f_new = self.edge_update.forward(&Tensor::cat(&[&xi, f, &xj], 1));
        let q = xi.apply(&self.query).view([e, dn / h, h]);
        let k = f.apply(&self.key).view([e, de / h, h]);
        let v = xj.apply(&self.value);
        // Strided heads: channel c·H + h belongs to head h; the attention MLP is shared by heads.
        let qk = Tensor::cat(&[q, k], 1).transpose(1, 2); // [E, H, (dn+de)/H]
        let logits = qk.apply(&self.att0).relu().dropout(self.atten_dropout, train).apply(&self.att1);
        let prob = logits.softmax(-1, logits.kind()).transpose(1, 2).reshape([e, da]); // [E, da]
        let msg = prob * v;
        let agg = scatter_max(&msg, subj, n);
        let x_new = self.node_update.forward(&Tensor::cat(&[x, &agg], 1));
        (x_new, f_new)
    }
}

/// The SGFN network.
#[derive(Debug)]
pub struct Sgfn {
    object_encoder: PointNet,
    edge_encoder: Mlp,
    gnn: Vec<Fan>,
    object_head: ClassifierHead,
    predicate_head: ClassifierHead,
    gnn_dropout: f64,
}

impl Sgfn {
    /// Parameters under `p`: `object_encoder`, `edge_encoder`, `gnn/<i>/…`, `object_head`,
    /// `predicate_head`. Call [`Config`] validation through `crate::build_model`.
    pub fn new(p: &nn::Path, cfg: &Config, n_classes: i64, n_predicates: i64, point_channels: i64) -> Self {
        let (dn, de) = (cfg.node_dim, cfg.edge_dim);
        let mut edge_dims = vec![crate::CONTEXT_DIM];
        edge_dims.extend_from_slice(&cfg.edge_widths);
        edge_dims.push(de);
        let gp = p / "gnn";
        Sgfn {
            object_encoder: PointNet::new(&(p / "object_encoder"), point_channels, &cfg.point_widths, dn - 8),
            // PointNetfeat on the descriptor as a single point = an MLP with ReLU after each layer.
            edge_encoder: Mlp::new(&(p / "edge_encoder"), &edge_dims, true, true),
            gnn: (0..cfg.gnn_layers)
                .map(|i| Fan::new(&(&gp / i), dn, de, cfg.atten_dim, cfg.heads, cfg.atten_dropout))
                .collect(),
            object_head: ClassifierHead::new(
                &(p / "object_head"),
                dn,
                cfg.classifier_widths,
                n_classes,
                cfg.classifier_dropout,
            ),
            predicate_head: ClassifierHead::new(
                &(p / "predicate_head"),
                de,
                cfg.classifier_widths,
                n_predicates,
                cfg.classifier_dropout,
            ),
            gnn_dropout: cfg.gnn_dropout,
        }
    }

    /// The object PointNet (for the benchmark's FLOP counts).
    pub fn encoders(&self) -> [&PointNet; 1] {
        [&self.object_encoder]
    }
}

/// `[N, 11]` context → `[N, 8]` SGFN spatial features: std (3), box size (3, raw), ln volume,
/// ln max length (docs/reference-implementations.md §3.2; the centroid is not used). Volume/length
/// are floored at 1e-6 so degenerate segments give a finite log.
pub fn spatial_features(context: &Tensor) -> Tensor {
    let std_dims = context.narrow(1, 3, 6);
    let logs = context.narrow(1, 9, 2).clamp_min(1e-6).log();
    Tensor::cat(&[std_dims, logs], 1)
}

impl SceneGraphModel for Sgfn {
    fn device(&self) -> tch::Device {
        self.object_encoder.device()
    }

    fn forward_t(&self, batch: &SceneBatch, train: bool) -> SceneOutput {
        batch.forward_with(self, train)
    }

    fn encoded(&self) -> Option<&dyn EncodedForward> {
        Some(self)
    }
}

impl EncodedForward for Sgfn {
    fn encode_objects(&self, object_points: &Tensor) -> Tensor {
        profile::span(profile::POINTNETS, || self.object_encoder.forward(object_points))
    }

    /// SGFN has no union encoder: `[E, 0]`.
    fn encode_edges(&self, union_points: &Tensor) -> Tensor {
        Tensor::zeros([union_points.size()[0], 0], (union_points.kind(), union_points.device()))
    }

    fn forward_encoded(&self, objects: &Tensor, _edges: &Tensor, inputs: SceneInputs, train: bool) -> SceneOutput {
        let enc = profile::Span::start(profile::ENCODERS);
        let subj = inputs.edge_index.get(0);
        let obj = inputs.edge_index.get(1);
        let mut x = Tensor::cat(&[objects, &spatial_features(inputs.object_context)], 1);
        let mut f = self.edge_encoder.forward(inputs.edge_descriptor);
        enc.end();
        let mp = profile::Span::start(profile::MESSAGE_PASSING);
        let last = self.gnn.len().saturating_sub(1);
        for (i, layer) in self.gnn.iter().enumerate() {
            let (x2, f2) = layer.forward_t(&x, &f, &subj, &obj, train);
            (x, f) = if i < last || self.gnn.len() == 1 {
                (x2.relu().dropout(self.gnn_dropout, train), f2.relu().dropout(self.gnn_dropout, train))
            } else {
                (x2, f2)
            };
        }
        mp.end();
        profile::span(profile::READOUT, || SceneOutput {
            object_logits: self.object_head.forward_t(&x, train),
            predicate_logits: self.predicate_head.forward_t(&f, train),
        })
    }

    fn forward_flops(&self, s: SceneShape) -> Vec<(&'static str, f64)> {
        let lin = |l: &nn::Linear| 2 * l.ws.size()[0] * l.ws.size()[1];
        let h = self.gnn.first().map_or(1, |l| l.heads);
        let fan: i64 = self
            .gnn
            .iter()
            .map(|l| {
                let per_edge = l.edge_update.flops_per_row() + lin(&l.query) + lin(&l.key) + lin(&l.value);
                s.e * per_edge + s.e * h * (lin(&l.att0) + lin(&l.att1)) + s.n * l.node_update.flops_per_row()
            })
            .sum();
        vec![
            (profile::POINTNETS, self.object_encoder.flops(s.n, s.p) as f64),
            (profile::ENCODERS, (s.e * self.edge_encoder.flops_per_row()) as f64),
            (profile::MESSAGE_PASSING, fan as f64),
            (
                profile::READOUT,
                (s.n * self.object_head.flops_per_row() + s.e * self.predicate_head.flops_per_row()) as f64,
            ),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::Config;
    use crate::test_util::*;
    use crate::ModelConfig;

    model_contract_tests!([(cfg(), None::<ksgn_kg_build::KnowledgeGraph>)]);

    fn cfg() -> ModelConfig {
        ModelConfig::Sgfn(Config {
            point_widths: vec![8, 16],
            node_dim: 24,
            edge_widths: vec![8, 16],
            edge_dim: 16,
            atten_dim: 16,
            heads: 4,
            gnn_layers: 2,
            atten_dropout: 0.2,
            gnn_dropout: 0.1,
            classifier_widths: [16, 16],
            classifier_dropout: 0.1,
        })
    }

    /// The reference widths give the reference's 2.94 M parameters (160 classes, 26 predicates).
    #[test]
    fn reference_parameter_count() {
        let _rng = rng_lock();
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        crate::build_model(&vs.root(), &ModelConfig::reference(crate::ModelKind::Sgfn), 160, 26, 3, None).unwrap();
        assert_eq!(crate::parameter_count(&vs), 2_938_674);
    }

    #[test]
    fn heads_must_divide_widths() {
        // build_model may create layers (drawing from libtorch's global generator) before it
        // rejects the config, which would disturb a concurrently running seeded test.
        let _rng = rng_lock();
        let ModelConfig::Sgfn(mut c) = cfg() else { unreachable!() };
        c.heads = 5;
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let r = crate::build_model(&vs.root(), &ModelConfig::Sgfn(c), 5, 4, 3, None);
        assert!(matches!(r, Err(crate::ModelError::Config(_))));
    }

    /// Max aggregation at the subject with zero fill for nodes without outgoing edges.
    #[test]
    fn scatter_max_zero_fills() {
        let src = tch::Tensor::from_slice(&[1.0f32, -2.0, 3.0, -4.0, -5.0, -6.0]).reshape([3i64, 2]);
        let idx = tch::Tensor::from_slice(&[0i64, 0, 2]);
        let out = crate::layers::scatter_max(&src, &idx, 4);
        let want = tch::Tensor::from_slice(&[3.0f32, -2.0, 0.0, 0.0, -5.0, -6.0, 0.0, 0.0]).reshape([4i64, 2]);
        assert!(out.equal(&want), "{out}");
    }
}
