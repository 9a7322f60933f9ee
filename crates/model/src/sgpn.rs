//! SGPN / 3DSSG (Wald et al., CVPR 2020) as re-implemented in 3DSSG `cvpr21` `src/model_SGPN.py`
//! (docs/reference-implementations.md §3.4): an object PointNet, a predicate PointNet on the union
//! point cloud with the subject/object mask channel, a stack of TripletGCN layers, and the §3.1
//! classifier heads.
//!
//! Choices: objects are classified from the GCN node features and predicates from the GCN edge
//! features (as `[C]`); the TripletGCN batch norm is left out (`[M]`'s `with_bn=false`; batch
//! norm over the edges of one scene has no clear inference statistics), aggregation is `add`
//! (`[C]`).
//!
//! The union cloud's mask channel (1 subject, 2 object, 0 other points, as the reference) can be
//! read as two indicator channels instead ([`MaskEncoding::OneHot`]). With the one value channel
//! the union PointNet (per-point linear layers and ReLU, then a max over points) must carve the
//! subject's points out of the middle value before it can compare where subject and object lie;
//! on a dataset where only that offset decides `left` it never does, and with the indicators it
//! does (`crates/train/tests/learns_geometry.rs`; the measurement is in `docs/findings.md`). On
//! the synthetic default the union encodings then tell `left` from `right`, but the TripletGCN
//! edge updates lose it in training (the `edge_direction` example of `ksgn-run` measures each stage).

use crate::layers::{scatter_add, ClassifierHead, Mlp, PointNet};
use crate::{profile, EncodedForward, SceneBatch, SceneGraphModel, SceneInputs, SceneOutput, SceneShape};
use serde::{Deserialize, Serialize};
use tch::{nn, Tensor};

/// Layer sizes; [`Config::default`] is `[C]`'s `config_example.json` (3.55 M parameters for
/// 160 classes, 26 predicates, xyz input).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct Config {
    /// Hidden widths of both PointNets' per-point MLPs.
    pub point_widths: Vec<i64>,
    /// Object feature width dn (object PointNet output).
    pub object_dim: i64,
    /// Edge feature width de (predicate PointNet output).
    pub edge_dim: i64,
    /// TripletGCN hidden width dh.
    pub gcn_hidden: i64,
    /// Number of TripletGCN layers.
    pub gcn_layers: usize,
    /// Hidden widths of the classifier heads.
    pub classifier_widths: [i64; 2],
    /// Dropout inside the classifier heads.
    pub classifier_dropout: f64,
    /// How the union encoder sees the subject/object mask channel (module doc). A config without
    /// it was trained with the reference's `value` (the [`Config::default`]).
    pub mask_encoding: MaskEncoding,
}

/// The union cloud's mask channel as the union PointNet reads it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskEncoding {
    /// The reference's one channel: 1 subject, 2 object, 0 other points.
    #[default]
    Value,
    /// Two indicator channels, subject and object, computed from that channel in the forward
    /// pass (no parameters, the cache unchanged).
    OneHot,
}

impl MaskEncoding {
    /// Channels the union PointNet reads for `point_channels` point channels.
    fn channels(self, point_channels: i64) -> i64 {
        match self {
            MaskEncoding::Value => point_channels + 1,
            MaskEncoding::OneHot => point_channels + 2,
        }
    }

    /// `[E, C + 1, P]` union points → what the union PointNet reads.
    fn encode(self, union_points: &Tensor) -> Tensor {
        match self {
            MaskEncoding::Value => union_points.shallow_clone(),
            MaskEncoding::OneHot => {
                let c = union_points.size()[1] - 1;
                let mask = union_points.narrow(1, c, 1);
                let kind = union_points.kind();
                Tensor::cat(&[union_points.narrow(1, 0, c), mask.eq(1.0).to_kind(kind), mask.eq(2.0).to_kind(kind)], 1)
            }
        }
    }
}

impl Config {
    /// The paper preset's iteration budget: SGPN and SGFN are trained for 300K iterations in the paper
    /// (Section V-C, "Implementation details").
    pub const PAPER_ITERATIONS: u64 = 300_000;

    /// Small widths for CPU experiments: ~1500 training steps on 9-object / 72-edge sub-graphs
    /// take a few minutes on 2 cores (see the benchmark's "quick" rows). The mask as two
    /// indicator channels: the validation grid's choice at this budget (docs/findings.md,
    /// "Baselines that learn what their inputs decide").
    pub fn quick() -> Self {
        Config {
            point_widths: vec![32, 64],
            object_dim: 128,
            edge_dim: 128,
            gcn_hidden: 128,
            gcn_layers: 2,
            classifier_widths: [128, 64],
            classifier_dropout: 0.3,
            mask_encoding: MaskEncoding::OneHot,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            point_widths: vec![64, 128],
            object_dim: 256,
            edge_dim: 256,
            gcn_hidden: 512,
            gcn_layers: 2,
            classifier_widths: [512, 256],
            classifier_dropout: 0.3,
            mask_encoding: MaskEncoding::Value,
        }
    }
}

/// One TripletGCN layer, flow `source_to_target` (x_i = object/target, x_j = subject/source):
/// t = nn1([x_i, f, x_j]) = [a, f', b]; node i' = i + nn2(Σ_{edges into i} (a + b)); edge out f'.
#[derive(Debug)]
struct TripletGcn {
    nn1: Mlp,
    nn2: Mlp,
    dh: i64,
    de: i64,
}

impl TripletGcn {
    fn new(p: &nn::Path, dn: i64, de: i64, dh: i64) -> Self {
        TripletGcn {
            nn1: Mlp::new(&(p / "nn1"), &[2 * dn + de, dh, 2 * dh + de], true, false),
            nn2: Mlp::new(&(p / "nn2"), &[dh, dh, dn], false, false),
            dh,
            de,
        }
    }

    /// `x [N, dn]`, `f [E, de]`, `subj`/`obj [E]` → (`[N, dn]`, `[E, de]`).
    fn forward(&self, x: &Tensor, f: &Tensor, subj: &Tensor, obj: &Tensor) -> (Tensor, Tensor) {
        let n = x.size()[0];
        let xi = x.index_select(0, obj);
        let xj = x.index_select(0, subj);
        let t = self.nn1.forward(&Tensor::cat(&[&xi, f, &xj], 1));
        let parts = t.split_with_sizes([self.dh, self.de, self.dh], 1);
        let msg = &parts[0] + &parts[2];
        // Messages are aggregated at the target (object) node only.
        let agg = scatter_add(&msg, obj, n);
        (x + self.nn2.forward(&agg), parts[1].shallow_clone())
    }
}

/// The SGPN network.
#[derive(Debug)]
pub struct Sgpn {
    object_encoder: PointNet,
    union_encoder: PointNet,
    mask_encoding: MaskEncoding,
    gcn: Vec<TripletGcn>,
    object_head: ClassifierHead,
    predicate_head: ClassifierHead,
}

impl Sgpn {
    /// Parameters under `p`: `object_encoder`, `union_encoder`, `gcn/<i>/{nn1,nn2}`,
    /// `object_head`, `predicate_head`. `point_channels` = C of `object_points`.
    pub fn new(p: &nn::Path, cfg: &Config, n_classes: i64, n_predicates: i64, point_channels: i64) -> Self {
        let (dn, de) = (cfg.object_dim, cfg.edge_dim);
        let gp = p / "gcn";
        Sgpn {
            object_encoder: PointNet::new(&(p / "object_encoder"), point_channels, &cfg.point_widths, dn),
            union_encoder: PointNet::new(
                &(p / "union_encoder"),
                cfg.mask_encoding.channels(point_channels),
                &cfg.point_widths,
                de,
            ),
            mask_encoding: cfg.mask_encoding,
            gcn: (0..cfg.gcn_layers).map(|i| TripletGcn::new(&(&gp / i), dn, de, cfg.gcn_hidden)).collect(),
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
        }
    }

    /// The two PointNet encoders (for the benchmark's FLOP counts).
    pub fn encoders(&self) -> [&PointNet; 2] {
        [&self.object_encoder, &self.union_encoder]
    }

    /// `[E, C + 1, P]` union points as the union encoder reads them (the mask encoding applied).
    pub fn union_encoder_input(&self, union_points: &Tensor) -> Tensor {
        self.mask_encoding.encode(union_points)
    }

    /// The node and edge features after each TripletGCN layer, as the next layer (after the last:
    /// the heads) reads them: ReLU between layers, none after the last. `objects`/`edges` are the
    /// encodings ([`EncodedForward`]), `edge_index` `[2, E]` (subject, object).
    pub fn message_passing(&self, objects: &Tensor, edges: &Tensor, edge_index: &Tensor) -> Vec<(Tensor, Tensor)> {
        let (subj, obj) = (edge_index.get(0), edge_index.get(1));
        let last = self.gcn.len().saturating_sub(1);
        let mut out: Vec<(Tensor, Tensor)> = Vec::with_capacity(self.gcn.len());
        for (i, layer) in self.gcn.iter().enumerate() {
            let (x2, f2) = {
                let (x, f) = out.last().map_or((objects, edges), |(x, f)| (x, f));
                layer.forward(x, f, &subj, &obj)
            };
            out.push(if i < last { (x2.relu(), f2.relu()) } else { (x2, f2) });
        }
        out
    }
}

impl SceneGraphModel for Sgpn {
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

impl EncodedForward for Sgpn {
    fn encode_objects(&self, object_points: &Tensor) -> Tensor {
        profile::span(profile::POINTNETS, || self.object_encoder.forward(object_points))
    }

    fn encode_edges(&self, union_points: &Tensor) -> Tensor {
        profile::span(profile::POINTNETS, || self.union_encoder.forward(&self.mask_encoding.encode(union_points)))
    }

    fn forward_encoded(&self, objects: &Tensor, edges: &Tensor, inputs: SceneInputs, train: bool) -> SceneOutput {
        let mp = profile::Span::start(profile::MESSAGE_PASSING);
        let layers = self.message_passing(objects, edges, inputs.edge_index);
        let (x, f) = layers.last().map_or((objects, edges), |(x, f)| (x, f));
        mp.end();
        profile::span(profile::READOUT, || SceneOutput {
            object_logits: self.object_head.forward_t(x, train),
            predicate_logits: self.predicate_head.forward_t(f, train),
        })
    }

    fn forward_flops(&self, s: SceneShape) -> Vec<(&'static str, f64)> {
        let gcn: i64 = self.gcn.iter().map(|l| s.e * l.nn1.flops_per_row() + s.n * l.nn2.flops_per_row()).sum();
        vec![
            (profile::POINTNETS, (self.object_encoder.flops(s.n, s.p) + self.union_encoder.flops(s.e, s.pu)) as f64),
            (profile::MESSAGE_PASSING, gcn as f64),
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

    model_contract_tests!([
        (cfg(), None::<ksgn_kg_build::KnowledgeGraph>),
        (one_hot(), None::<ksgn_kg_build::KnowledgeGraph>)
    ]);

    fn one_hot() -> ModelConfig {
        let ModelConfig::Sgpn(c) = cfg() else { unreachable!() };
        ModelConfig::Sgpn(Config { mask_encoding: super::MaskEncoding::OneHot, ..c })
    }

    /// The indicators are the mask's two non-zero values, the other channels unchanged.
    #[test]
    fn one_hot_mask_splits_subject_and_object() {
        let points = tch::Tensor::from_slice(&[0.5f32, -0.5, 0.25, 1.0, 2.0, 0.0]).reshape([1i64, 2, 3]);
        let got = super::MaskEncoding::OneHot.encode(&points);
        let want = tch::Tensor::from_slice(&[0.5f32, -0.5, 0.25, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]).reshape([1i64, 3, 3]);
        assert!(got.equal(&want), "{got}");
        assert!(super::MaskEncoding::Value.encode(&points).equal(&points));
    }

    fn cfg() -> ModelConfig {
        ModelConfig::Sgpn(Config {
            point_widths: vec![8, 16],
            object_dim: 16,
            edge_dim: 16,
            gcn_hidden: 16,
            gcn_layers: 2,
            classifier_widths: [16, 16],
            classifier_dropout: 0.2,
            mask_encoding: super::MaskEncoding::Value,
        })
    }

    /// The reference widths give the reference's 3.55 M parameters (160 classes, 26 predicates).
    #[test]
    fn reference_parameter_count() {
        let _rng = rng_lock();
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        crate::build_model(&vs.root(), &ModelConfig::reference(crate::ModelKind::Sgpn), 160, 26, 3, None).unwrap();
        assert_eq!(crate::parameter_count(&vs), 3_545_594);
    }
}
