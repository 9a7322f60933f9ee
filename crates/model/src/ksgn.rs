//! KSGN (Qiu & Christensen): GB-Net's `my_ggnn_16` message passing between a 3D scene graph and a
//! commonsense knowledge graph (Zareian et al. ECCV 2020; docs/reference-implementations.md
//! §5.2–5.3, adapted per §5.4).
//!
//! Four node types: scene entities SE (object PointNet ‖ 11-d context → Linear → H), scene
//! predicates SP (union PointNet with mask channel ‖ 11-d union context → Linear → H),
//! commonsense entities CE (C classes) and commonsense predicates CP (R + 1, `none` at 0), both
//! initialised as Linear(GloVe). Each of T steps: bridges SE↔CE rebuilt from the current object
//! logits and SP↔CP from the previous step's predicate logits (zero before step 0); send MLPs;
//! per receiver and edge type one weighted sum of incoming messages (KG types in-weight
//! normalised, floor 1; SE receives the mean over its edges); concatenation; receive MLP; GRU.
//!
//! Readout ([`Readout`], `readout = "mlp" | "dot"` in the config), the same after every step (the
//! per-step logits of [`Ksgn::forward_steps`] and the bridges use it too):
//! - `mlp` (default): the paper's readout. Its Pipeline section says the updated scene node
//!   features of objects and predicates go through two MLP layers to predict the triplets, so
//!   objects are classified by `MLP([H, H, C])` on SE and predicates by `MLP([H, H, R])` on SP
//!   (parameters `object_classifier`, `predicate_classifier`). One head serves every KG mode:
//!   `none` differs from the others only in the knowledge path (no CE/CP nodes, no bridges).
//!   The CE/CP states reach the logits only through the bridges into the scene nodes, so their
//!   update after the last step is skipped. As the predicate bridge is empty at step 0, the
//!   first CP update that sees scene predicates (step 1) is read at step 2: with T = 1 the graph
//!   acts only through the initial CE states on the entity bridge (adjacencies and CE/CP
//!   receive MLPs and GRUs unused), and zero-initialised `internal` adjacencies into CP get a
//!   gradient from T = 3 on (step 0's CP input is all zero there, a dead ReLU).
//! - `dot`: GB-Net's readout, kept for comparison; needs a knowledge graph (with `kg_mode =
//!   "none"` it is a config error). `L_e = OutSE(x_se) · OutCE(x_ce)ᵀ` `[N, C]` and `L_p =
//!   OutSP(x_sp) · OutCP(x_cp)ᵀ` `[E, R + 1]` (the dot product with every CP node, `none`
//!   included). The predicate logits are the foreground columns `L_p[:, 1:]` `[E, R]`: "no
//!   relation" is all sigmoids below 0.5, so the `none` column would be redundant for a
//!   multi-label head and is dropped. Configs saved before the option existed have no
//!   `readout` key and mean what they were trained with: `dot` with a KG, `mlp` with `none`
//!   ([`Config::readout`]).
//!
//! Multi-label head and bridges (decisions, GB-Net is single-label):
//! - Object logits use a softmax over classes, predicate logits one sigmoid each. Before step 0
//!   the readout of the initial states seeds the entity bridge (there is no detector).
//! - The `none` CP node stays in the graph (it receives KG messages but no bridge weight, as
//!   GB-Net's background predicate).
//! - The predicate bridge is GB-Net's: softmax over the R foreground logits, a zero `none`
//!   column, top-k per row (a differentiable 0/1 mask product), SP→CP column-normalised.
//! - `KgMode::None` (GB-Net `my_ggnn_17`): no CE/CP nodes and no bridges.
//!
//! Deep supervision ([`Config::deep_supervision`], off by default so that saved configs keep
//! their meaning, on in the study's Table II rows; a decision, neither paper specifies it): GB-Net supervises only the last step, but its entity bridge is seeded by a
//! trained detector (or the ground truth), so every bridge it builds comes from meaningful
//! logits. KSGN has no detector: the bridges come from the readout of the initial states and of
//! each step, which only the output's loss trains indirectly. With the option on, training adds
//! the output's losses on every readout that builds a bridge: `λ·L_obj` on the initial readout
//! and `λ·L_obj + L_pred` after each step before the last ([`KsgnSteps`]). In `none` mode the
//! same readouts are supervised (they build no bridge there), so `none` and a graph mode still
//! differ only in the knowledge path.

use crate::layers::{scatter_add, Mlp, PointNet};
use crate::profile::{self, Span};
use crate::{
    EncodedForward, KgMode, ModelError, SceneBatch, SceneGraphModel, SceneInputs, SceneOutput, SceneShape, CONTEXT_DIM,
};
use ksgn_kg_build::graph::{EdgeSource, EdgeType, Matrix3};
use ksgn_kg_build::{KgVariant, KnowledgeGraph};
use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

/// Layer sizes; [`Config::default`] follows GB-Net's paper runs (H = 1024, T = 3, top-5,
/// shared send MLP) with the 3DSSG PointNet widths for the 3D encoders.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct Config {
    /// Hidden widths of both PointNets' per-point MLPs.
    pub point_widths: Vec<i64>,
    /// PointNet output width (before the projection to H).
    pub point_dim: i64,
    /// Node state width H (messages are H/4 wide; H divisible by 4).
    pub hidden: i64,
    /// Message-passing steps T.
    pub steps: usize,
    /// Bridge entries kept per scene node (top-k of the softmax).
    pub top_k: i64,
    /// Which commonsense graph to use.
    pub kg_mode: KgMode,
    /// One send MLP for all four node types (the paper); false = one per type.
    pub shared_send_mlp: bool,
    /// Knowledge-graph edge types whose source is listed here are left out (ablations).
    pub drop_sources: Vec<EdgeSource>,
    /// Dropout on the initial scene node states (GB-Net has none: default 0).
    pub dropout: f64,
    /// How the scene states become logits (module doc). `None` = a config saved before this
    /// key existed; [`Config::readout`] resolves it to what those runs were trained with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readout: Option<Readout>,
    /// Supervise every readout that builds a bridge, not only the output (module doc, "Deep
    /// supervision"). Off by default and written only when on, so saved configs keep their
    /// meaning.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub deep_supervision: bool,
}

/// The triplet readout of the final (and every intermediate) scene-node states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Readout {
    /// Two-layer MLP heads on the scene entity and predicate states (the paper); any KG mode.
    #[default]
    Mlp,
    /// GB-Net's dot product between scene and commonsense states; needs a knowledge graph.
    Dot,
}

impl Config {
    /// The paper preset's iteration budget: KSGN is trained for 100K iterations in the paper
    /// (Section V-C, "Implementation details").
    pub const PAPER_ITERATIONS: u64 = 100_000;

    /// Small widths for CPU experiments: ~1500 training steps on 9-object / 72-edge sub-graphs
    /// take a few minutes on 2 cores (see the benchmark's "quick" rows).
    pub fn quick() -> Self {
        Config { point_widths: vec![32, 64], point_dim: 128, hidden: 128, ..Config::default() }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            point_widths: vec![64, 128],
            point_dim: 256,
            hidden: 1024,
            steps: 3,
            top_k: 5,
            kg_mode: KgMode::External,
            shared_send_mlp: true,
            drop_sources: Vec::new(),
            dropout: 0.0,
            readout: Some(Readout::Mlp),
            deep_supervision: false,
        }
    }
}

impl Config {
    /// The readout in effect: the configured one, or for a config without the key (saved before
    /// it existed) the one such runs used: `dot` with a knowledge graph, `mlp` without.
    pub fn readout(&self) -> Readout {
        self.readout.unwrap_or(if self.kg_mode == KgMode::None { Readout::Mlp } else { Readout::Dot })
    }

    pub(crate) fn check(&self) -> Result<(), String> {
        if self.hidden <= 0 || self.hidden % 4 != 0 {
            return Err(format!("ksgn: hidden {} must be a positive multiple of 4", self.hidden));
        }
        if self.top_k <= 0 {
            return Err(format!("ksgn: top_k {} must be positive", self.top_k));
        }
        if self.readout() == Readout::Dot && self.kg_mode == KgMode::None {
            return Err(
                "ksgn: readout \"dot\" needs commonsense nodes, kg_mode \"none\" has none (use readout \"mlp\")"
                    .to_string(),
            );
        }
        Ok(())
    }
}

/// One adjacency block `[K, N_src, N_dst]` (row = sender), fixed (already in-weight
/// normalised) or learnable (normalised at every forward).
#[derive(Debug)]
struct KgBlock {
    adjacency: Tensor,
    learnable: bool,
}

impl KgBlock {
    fn k(&self) -> i64 {
        self.adjacency.size()[0]
    }

    /// GB-Net's normalisation (docs/reference-implementations.md §5.2): `Â_k[:, j] = A_k[:, j] /
    /// max(Σ_i A_k[i, j], 1)`.
    fn normalise(a: &Tensor) -> Tensor {
        a / a.sum_dim_intlist([1i64].as_slice(), true, a.kind()).clamp_min(1.0)
    }

    /// `Â_kᵀ` `[K, N_dst, N_src]` in `kind` (learnable blocks normalised), contiguous so that every
    /// step's [`KgBlock::messages`] is one GEMM; `None` for a block without types.
    fn prepared(&self, kind: Kind) -> Option<Tensor> {
        if self.k() == 0 {
            return None;
        }
        let a = if self.learnable { Self::normalise(&self.adjacency) } else { self.adjacency.shallow_clone() };
        Some(a.to_kind(kind).transpose(1, 2).contiguous())
    }

    /// `m_src [N_src, h]` → `[N_dst, K·h]`: per type the weighted sum `Â_kᵀ m_src`, concatenated;
    /// `a_t` is [`KgBlock::prepared`].
    fn messages(a_t: &Option<Tensor>, m_src: &Tensor) -> Option<Tensor> {
        let a_t = a_t.as_ref()?;
        let n_dst = a_t.size()[1];
        Some(a_t.matmul(m_src).permute([1i64, 0, 2]).reshape([n_dst, -1]))
    }
}

/// The commonsense side: GloVe features and the four adjacency blocks.
#[derive(Debug)]
struct Commonsense {
    /// `[C, D]`, `[R+1, D]` fixed GloVe features.
    obj_embedding: Tensor,
    pred_embedding: Tensor,
    obj_proj: nn::Linear,
    pred_proj: nn::Linear,
    obj_obj: KgBlock,
    obj_pred: KgBlock,
    pred_obj: KgBlock,
    pred_pred: KgBlock,
    ce_receive: Mlp,
    cp_receive: Mlp,
    ce_gru: Gru,
    cp_gru: Gru,
}

/// The readout heads ([`Readout`]).
#[derive(Debug)]
enum Heads {
    /// `object_classifier` `MLP([H, H, C])` on SE, `predicate_classifier` `MLP([H, H, R])` on SP.
    Mlp { object: Mlp, predicate: Mlp },
    /// `{se,sp,ce,cp}_out` `MLP([H, H, H])` each, compared by dot product.
    Dot { se_out: Mlp, sp_out: Mlp, ce_out: Mlp, cp_out: Mlp },
}

impl Heads {
    fn mlp(p: &nn::Path, h: i64, n_classes: i64, n_predicates: i64) -> Self {
        Heads::Mlp {
            object: Mlp::new(&(p / "object_classifier"), &[h, h, n_classes], false, true),
            predicate: Mlp::new(&(p / "predicate_classifier"), &[h, h, n_predicates], false, true),
        }
    }

    fn dot(p: &nn::Path, h: i64) -> Self {
        // Created in this order (ce, cp, se, sp) so a seed gives the weights it gave before the
        // readout option existed.
        let out = |name: &str| Mlp::new(&(p / name), &[h, h, h], false, true);
        let (ce_out, cp_out, se_out, sp_out) = (out("ce_out"), out("cp_out"), out("se_out"), out("sp_out"));
        Heads::Dot { se_out, sp_out, ce_out, cp_out }
    }

    /// Object logits `[N, C]` of `x_se [N, H]`; the dot readout needs `x_ce [C, H]`.
    fn objects(&self, x_se: &Tensor, x_ce: Option<&Tensor>) -> Tensor {
        match self {
            Heads::Mlp { object, .. } => object.forward(x_se),
            Heads::Dot { se_out, ce_out, .. } => {
                let x_ce = x_ce.expect("the dot readout has commonsense nodes (Config::check)");
                se_out.forward(x_se).matmul(&ce_out.forward(x_ce).tr())
            }
        }
    }

    /// Predicate logits `[E, R]` of `x_sp [E, H]`; the dot readout needs `x_cp [R + 1, H]`
    /// (the `none` column of its `[E, R + 1]` product is dropped).
    fn predicates(&self, x_sp: &Tensor, x_cp: Option<&Tensor>) -> Tensor {
        match self {
            Heads::Mlp { predicate, .. } => predicate.forward(x_sp),
            Heads::Dot { sp_out, cp_out, .. } => {
                let x_cp = x_cp.expect("the dot readout has commonsense nodes (Config::check)");
                let l_p = sp_out.forward(x_sp).matmul(&cp_out.forward(x_cp).tr());
                l_p.narrow(1, 1, l_p.size()[1] - 1)
            }
        }
    }
}

/// GB-Net's GRU update (one per node type): `z = σ(W_z a + U_z x)`, `r = σ(W_r a + U_r x)`,
/// `h̃ = tanh(W_h a + U_h (r ⊙ x))`, `x' = (1 − z) ⊙ x + z ⊙ h̃`. The three W (and U_z, U_r) are
/// fused into one matrix each: same parameters, fewer kernels.
#[derive(Debug)]
struct Gru {
    w: nn::Linear,
    u_zr: nn::Linear,
    u_h: nn::Linear,
    h: i64,
}

impl Gru {
    fn new(p: &nn::Path, h: i64) -> Self {
        Gru {
            w: nn::linear(p / "w_zrh", h, 3 * h, Default::default()),
            u_zr: nn::linear(p / "u_zr", h, 2 * h, Default::default()),
            u_h: nn::linear(p / "u_h", h, h, Default::default()),
            h,
        }
    }

    /// `a`, `x` `[M, H]` → `[M, H]`.
    fn forward(&self, a: &Tensor, x: &Tensor) -> Tensor {
        let wa = a.apply(&self.w).split(self.h, 1);
        let ux = x.apply(&self.u_zr).split(self.h, 1);
        let z = (&wa[0] + &ux[0]).sigmoid();
        let r = (&wa[1] + &ux[1]).sigmoid();
        let h_tilde = (&wa[2] + (r * x).apply(&self.u_h)).tanh();
        x + z * (h_tilde - x)
    }
}

/// Logits of every step (index t = after step t + 1), for deep supervision or inspection.
#[derive(Debug)]
pub struct KsgnSteps {
    /// `T × [N, C]`.
    pub object_logits: Vec<Tensor>,
    /// `T × [E, R]` (foreground columns, sigmoid head).
    pub predicate_logits: Vec<Tensor>,
    /// `[N, C]`: the readout of the initial states, which seeds the first entity bridge; present
    /// with commonsense nodes or with deep supervision (it is then supervised too).
    pub initial_object_logits: Option<Tensor>,
}

/// The KSGN network.
#[derive(Debug)]
pub struct Ksgn {
    object_encoder: PointNet,
    union_encoder: PointNet,
    se_proj: nn::Linear,
    sp_proj: nn::Linear,
    /// One entry (shared) or four (CE, CP, SE, SP).
    send: Vec<Mlp>,
    se_receive: Mlp,
    sp_receive: Mlp,
    se_gru: Gru,
    sp_gru: Gru,
    commonsense: Option<Commonsense>,
    heads: Heads,
    steps: usize,
    top_k: i64,
    dropout: f64,
    deep_supervision: bool,
}

const CE: usize = 0;
const CP: usize = 1;
const SE: usize = 2;
const SP: usize = 3;

/// Keeps the `k` largest entries of each row of `q [M, K]` (others 0); the 0/1 mask carries no
/// gradient, so the product is differentiable in the kept entries.
fn top_k_rows(q: &Tensor, k: i64) -> Tensor {
    let k = k.min(q.size()[1]);
    if q.size()[0] == 0 || k == 0 {
        return q.zeros_like();
    }
    let (_, idx) = q.topk(k, 1, true, false);
    let mask = q.zeros_like().scatter_value(1, &idx, 1.0);
    q * mask
}

/// `B̂[:, c] = B[:, c] / max(Σ_i B[i, c], 1)`.
fn column_normalise(b: &Tensor) -> Tensor {
    b / b.sum_dim_intlist([0i64].as_slice(), true, b.kind()).clamp_min(1.0)
}

/// Checks one adjacency block against its expected `[*, rows, cols]` and type list, and
/// returns the kept type indices (drop switches applied).
fn kept_types(
    block: &'static str,
    m: &Matrix3,
    types: &[EdgeType],
    rows: usize,
    cols: usize,
    drop: &[EdgeSource],
) -> Result<Vec<usize>, ModelError> {
    if m.rows != rows || m.cols != cols {
        return Err(ModelError::KgShape { block, got: m.shape(), expected: [m.k, rows, cols] });
    }
    if m.data.len() != m.k * m.rows * m.cols {
        return Err(ModelError::KgData { block, len: m.data.len(), expected: m.k * m.rows * m.cols });
    }
    if types.len() != m.k {
        return Err(ModelError::KgTypes { block, types: types.len(), k: m.k });
    }
    Ok((0..m.k).filter(|&t| !drop.contains(&types[t].source)).collect())
}

impl Ksgn {
    /// Parameters under `p`: `object_encoder`, `union_encoder`, `se_proj`, `sp_proj`, `send` (or
    /// `send/{ce,cp,se,sp}`), `{se,sp,ce,cp}_receive`, `{…}_gru`, `ce_proj`, `cp_proj`, the heads
    /// (`object_classifier` and `predicate_classifier`, or for the dot readout `{…}_out`), and
    /// for `internal` the learnable `kg/{obj_obj,obj_pred,pred_obj,pred_pred}` (created last,
    /// so the other weights of a seed do not depend on the mode). Fixed adjacencies and GloVe
    /// features are buffers on the VarStore's device, not parameters.
    pub fn new(
        p: &nn::Path,
        cfg: &Config,
        n_classes: i64,
        n_predicates: i64,
        point_channels: i64,
        kg: Option<&KnowledgeGraph>,
    ) -> Result<Self, ModelError> {
        cfg.check().map_err(ModelError::Config)?;
        let h = cfg.hidden;
        let h4 = h / 4;
        let device = p.device();
        let uses_kg = cfg.kg_mode != KgMode::None;
        let kg = match (uses_kg, kg) {
            (false, _) => None,
            (true, None) => return Err(ModelError::MissingKnowledgeGraph { mode: cfg.kg_mode }),
            (true, Some(kg)) => Some(kg),
        };
        let object_encoder = PointNet::new(&(p / "object_encoder"), point_channels, &cfg.point_widths, cfg.point_dim);
        let union_encoder = PointNet::new(&(p / "union_encoder"), point_channels + 1, &cfg.point_widths, cfg.point_dim);
        let se_proj = nn::linear(p / "se_proj", cfg.point_dim + CONTEXT_DIM, h, Default::default());
        let sp_proj = nn::linear(p / "sp_proj", cfg.point_dim + CONTEXT_DIM, h, Default::default());
        let send_dims = [h, h / 2, h4];
        let send = if cfg.shared_send_mlp || !uses_kg {
            vec![Mlp::new(&(p / "send"), &send_dims, true, true)]
        } else {
            ["ce", "cp", "se", "sp"].iter().map(|t| Mlp::new(&(p / "send" / *t), &send_dims, true, true)).collect()
        };
        // SE: from SP as subject, from SP as object (+ CE bridge); SP: from subject, object (+ CP bridge).
        let n_scene = if uses_kg { 3 } else { 2 };
        let se_receive = Mlp::new(&(p / "se_receive"), &[n_scene * h4, n_scene * h4, h], true, true);
        let sp_receive = Mlp::new(&(p / "sp_receive"), &[n_scene * h4, n_scene * h4, h], true, true);
        let se_gru = Gru::new(&(p / "se_gru"), h);
        let sp_gru = Gru::new(&(p / "sp_gru"), h);
        // The MLP heads come right after the scene path in every mode (as `none` always had them).
        let mut heads = (cfg.readout() == Readout::Mlp).then(|| Heads::mlp(p, h, n_classes, n_predicates));
        let mut commonsense = None;
        if let Some(kg) = kg {
            let (c, r1) = (n_classes as usize, n_predicates as usize + 1);
            match (cfg.kg_mode, kg.variant) {
                (KgMode::External, KgVariant::External) | (KgMode::Stats, KgVariant::Stats) | (KgMode::Internal, _) => {
                }
                (mode, variant) => return Err(ModelError::KgVariant { mode, variant }),
            }
            let drop = &cfg.drop_sources;
            let keep_oo = kept_types("obj_obj", &kg.obj_obj, &kg.obj_obj_types, c, c, drop)?;
            let keep_op = kept_types("obj_pred", &kg.obj_pred, &kg.obj_pred_types, c, r1, drop)?;
            let keep_po = kept_types("pred_obj", &kg.pred_obj, &kg.pred_obj_types, r1, c, drop)?;
            let keep_pp = kept_types("pred_pred", &kg.pred_pred, &kg.pred_pred_types, r1, r1, drop)?;
            let d = kg.embedding_dim;
            if d == 0 || kg.obj_embedding.len() != c * d {
                return Err(ModelError::KgEmbedding {
                    which: "obj_embedding",
                    len: kg.obj_embedding.len(),
                    expected: c * d,
                });
            }
            if kg.pred_embedding.len() != r1 * d {
                return Err(ModelError::KgEmbedding {
                    which: "pred_embedding",
                    len: kg.pred_embedding.len(),
                    expected: r1 * d,
                });
            }
            let emb = |v: &[f32], rows: usize| Tensor::from_slice(v).reshape([rows as i64, d as i64]).to_device(device);
            let n_ce = (keep_oo.len() + keep_po.len() + 1) as i64;
            let n_cp = (keep_op.len() + keep_pp.len() + 1) as i64;
            let mk = || Commonsense {
                obj_embedding: emb(&kg.obj_embedding, c),
                pred_embedding: emb(&kg.pred_embedding, r1),
                obj_proj: nn::linear(p / "ce_proj", d as i64, h, Default::default()),
                pred_proj: nn::linear(p / "cp_proj", d as i64, h, Default::default()),
                // Placeholders, filled below once every other parameter exists.
                obj_obj: KgBlock { adjacency: Tensor::zeros([0i64], (Kind::Float, device)), learnable: false },
                obj_pred: KgBlock { adjacency: Tensor::zeros([0i64], (Kind::Float, device)), learnable: false },
                pred_obj: KgBlock { adjacency: Tensor::zeros([0i64], (Kind::Float, device)), learnable: false },
                pred_pred: KgBlock { adjacency: Tensor::zeros([0i64], (Kind::Float, device)), learnable: false },
                ce_receive: Mlp::new(&(p / "ce_receive"), &[n_ce * h4, n_ce * h4, h], true, true),
                cp_receive: Mlp::new(&(p / "cp_receive"), &[n_cp * h4, n_cp * h4, h], true, true),
                ce_gru: Gru::new(&(p / "ce_gru"), h),
                cp_gru: Gru::new(&(p / "cp_gru"), h),
            };
            let mut cs = mk();
            if cfg.readout() == Readout::Dot {
                heads = Some(Heads::dot(p, h));
            }
            let kp = p / "kg";
            let block = |name: &str, m: &Matrix3, keep: &[usize]| -> KgBlock {
                let shape = [keep.len() as i64, m.rows as i64, m.cols as i64];
                if cfg.kg_mode == KgMode::Internal {
                    KgBlock { adjacency: kp.zeros(name, &shape), learnable: true }
                } else {
                    let per = m.rows * m.cols;
                    let data: Vec<f32> =
                        keep.iter().flat_map(|&t| m.data[t * per..(t + 1) * per].iter().copied()).collect();
                    let a = Tensor::from_slice(&data).reshape(shape).to_device(device);
                    KgBlock { adjacency: KgBlock::normalise(&a), learnable: false }
                }
            };
            cs.obj_obj = block("obj_obj", &kg.obj_obj, &keep_oo);
            cs.obj_pred = block("obj_pred", &kg.obj_pred, &keep_op);
            cs.pred_obj = block("pred_obj", &kg.pred_obj, &keep_po);
            cs.pred_pred = block("pred_pred", &kg.pred_pred, &keep_pp);
            commonsense = Some(cs);
        }
        Ok(Ksgn {
            object_encoder,
            union_encoder,
            se_proj,
            sp_proj,
            send,
            se_receive,
            sp_receive,
            se_gru,
            sp_gru,
            commonsense,
            heads: heads.expect("mlp heads, or a knowledge graph for the dot heads (Config::check)"),
            steps: cfg.steps,
            top_k: cfg.top_k,
            dropout: cfg.dropout,
            deep_supervision: cfg.deep_supervision,
        })
    }

    /// Whether training supervises every bridge-building readout ([`Config::deep_supervision`]).
    pub fn deep_supervision(&self) -> bool {
        self.deep_supervision
    }

    /// The two PointNet encoders (for the benchmark's FLOP counts).
    pub fn encoders(&self) -> [&PointNet; 2] {
        [&self.object_encoder, &self.union_encoder]
    }

    fn send_mlp(&self, node_type: usize) -> &Mlp {
        if self.send.len() == 1 {
            &self.send[0]
        } else {
            &self.send[node_type]
        }
    }

    /// Runs all T steps and returns the logits after each step. With T = 0 the readout of the
    /// initial states is returned as the single entry. Tensors made here and the fixed buffers
    /// take the kind of the weights (f32, or bf16 through [`crate::AtPrecision`]).
    pub fn forward_steps(&self, batch: &SceneBatch, train: bool) -> KsgnSteps {
        let objects = self.encode_objects(&batch.object_points);
        let edges = self.encode_edges(&batch.union_points);
        self.steps_encoded(&objects, &edges, batch.inputs(), train)
    }

    /// [`Ksgn::forward_steps`] from the PointNet encodings ([`EncodedForward`]).
    pub fn steps_encoded(&self, objects: &Tensor, edges: &Tensor, inputs: SceneInputs, train: bool) -> KsgnSteps {
        let enc = Span::start(profile::ENCODERS);
        let se_in = Tensor::cat(&[objects, inputs.object_context], 1);
        let sp_in = Tensor::cat(&[edges, inputs.union_context], 1);
        let mut x_se = se_in.apply(&self.se_proj).dropout(self.dropout, train);
        let mut x_sp = sp_in.apply(&self.sp_proj).dropout(self.dropout, train);
        enc.end();
        let mp = Span::start(profile::MESSAGE_PASSING);
        let subj = inputs.edge_index.get(0);
        let obj = inputs.edge_index.get(1);
        let (n, e) = (objects.size()[0], inputs.edge_index.size()[1]);
        let kind = self.se_proj.ws.kind();
        let device = self.se_proj.ws.device();
        let ones = Tensor::ones([e, 1], (kind, device));
        // SE receives the mean over its edges (as subject, as object): in-degree floored at 1.
        let deg_s = scatter_add(&ones, &subj, n).clamp_min(1.0);
        let deg_o = scatter_add(&ones, &obj, n).clamp_min(1.0);
        mp.end();
        let kg = Span::start(profile::KNOWLEDGE_GRAPH);
        let cs = self.commonsense.as_ref();
        // The scene-independent part of the graph, once per forward: the (normalised) adjacencies.
        let adj = cs.map(|c| [&c.obj_obj, &c.obj_pred, &c.pred_obj, &c.pred_pred].map(|b| b.prepared(kind)));
        let (mut x_ce, mut x_cp) = match cs {
            Some(c) => {
                (c.obj_embedding.to_kind(kind).apply(&c.obj_proj), c.pred_embedding.to_kind(kind).apply(&c.pred_proj))
            }
            None => (Tensor::zeros([0i64], (kind, device)), Tensor::zeros([0i64], (kind, device))),
        };
        kg.end();
        // Seeds the first entity bridge (unused without commonsense nodes).
        let initial_object_logits = profile::span(profile::READOUT, || {
            (cs.is_some() || self.deep_supervision).then(|| self.heads.objects(&x_se, cs.map(|_| &x_ce)))
        });
        let mut l_e =
            initial_object_logits.as_ref().map_or_else(|| Tensor::zeros([0i64], (kind, device)), |l| l.shallow_clone());
        let mut b_p: Option<Tensor> = None;
        let mut out = KsgnSteps { object_logits: Vec::new(), predicate_logits: Vec::new(), initial_object_logits };
        for step in 0..self.steps {
            let mp = Span::start(profile::MESSAGE_PASSING);
            let [m_se, m_sp, m_ce, m_cp] = self.send_all(&x_se, &x_sp, cs.map(|_| (&x_ce, &x_cp)));
            let mut se_parts = vec![scatter_add(&m_sp, &subj, n) / &deg_s, scatter_add(&m_sp, &obj, n) / &deg_o];
            let mut sp_parts = vec![m_se.index_select(0, &subj), m_se.index_select(0, &obj)];
            mp.end();
            if let (Some(c), Some([oo, op, po, pp])) = (cs, &adj) {
                let kg = Span::start(profile::KNOWLEDGE_GRAPH);
                let b_e = top_k_rows(&l_e.softmax(1, kind), self.top_k); // [N, C]
                se_parts.push(b_e.matmul(&m_ce));
                // No predicate bridge before the first predicate scores (GB-Net).
                sp_parts.push(match &b_p {
                    Some(b) => b.matmul(&m_cp),
                    None => Tensor::zeros([e, m_cp.size()[1]], (kind, device)),
                });
                // The MLP heads never read the CE/CP states after the last step.
                let last = step + 1 == self.steps;
                if !(last && matches!(self.heads, Heads::Mlp { .. })) {
                    let mut ce_parts: Vec<Tensor> =
                        [KgBlock::messages(oo, &m_ce), KgBlock::messages(po, &m_cp)].into_iter().flatten().collect();
                    ce_parts.push(column_normalise(&b_e).tr().matmul(&m_se));
                    let mut cp_parts: Vec<Tensor> =
                        [KgBlock::messages(op, &m_ce), KgBlock::messages(pp, &m_cp)].into_iter().flatten().collect();
                    cp_parts.push(match &b_p {
                        Some(b) => column_normalise(b).tr().matmul(&m_sp),
                        None => m_cp.zeros_like(),
                    });
                    let a_ce = c.ce_receive.forward(&Tensor::cat(&ce_parts, 1));
                    let a_cp = c.cp_receive.forward(&Tensor::cat(&cp_parts, 1));
                    x_ce = c.ce_gru.forward(&a_ce, &x_ce);
                    x_cp = c.cp_gru.forward(&a_cp, &x_cp);
                }
                kg.end();
            }
            let mp = Span::start(profile::MESSAGE_PASSING);
            let a_se = self.se_receive.forward(&Tensor::cat(&se_parts, 1));
            let a_sp = self.sp_receive.forward(&Tensor::cat(&sp_parts, 1));
            x_se = self.se_gru.forward(&a_se, &x_se);
            x_sp = self.sp_gru.forward(&a_sp, &x_sp);
            mp.end();
            let readout = Span::start(profile::READOUT);
            let (x_ce, x_cp) = (cs.map(|_| &x_ce), cs.map(|_| &x_cp));
            l_e = self.heads.objects(&x_se, x_ce);
            let l_p = self.heads.predicates(&x_sp, x_cp);
            readout.end();
            if cs.is_some() {
                // Bridge: softmax over the foreground predicates, zero `none` column, top-k.
                let kg = Span::start(profile::KNOWLEDGE_GRAPH);
                let q = top_k_rows(&l_p.softmax(1, kind), self.top_k);
                b_p = Some(Tensor::cat(&[Tensor::zeros([e, 1], (kind, device)), q], 1));
                kg.end();
            }
            out.object_logits.push(l_e.shallow_clone());
            out.predicate_logits.push(l_p);
        }
        if out.object_logits.is_empty() {
            let (x_ce, x_cp) = (cs.map(|_| &x_ce), cs.map(|_| &x_cp));
            out.object_logits.push(self.heads.objects(&x_se, x_ce));
            out.predicate_logits.push(self.heads.predicates(&x_sp, x_cp));
        }
        out
    }

    /// The messages `[m_se, m_sp, m_ce, m_cp]` of one step (the last two empty without
    /// commonsense nodes). A shared send MLP runs once over the rows of every node type, so each
    /// of its weights is one GEMM forward and one weight-gradient GEMM backward per step, not four.
    fn send_all(&self, x_se: &Tensor, x_sp: &Tensor, x_kg: Option<(&Tensor, &Tensor)>) -> [Tensor; 4] {
        let empty = || x_se.narrow(0, 0, 0);
        if self.send.len() > 1 {
            let (m_ce, m_cp) = match x_kg {
                Some((x_ce, x_cp)) => (self.send_mlp(CE).forward(x_ce), self.send_mlp(CP).forward(x_cp)),
                None => (empty(), empty()),
            };
            return [self.send_mlp(SE).forward(x_se), self.send_mlp(SP).forward(x_sp), m_ce, m_cp];
        }
        let mut states = vec![x_se, x_sp];
        if let Some((x_ce, x_cp)) = x_kg {
            states.extend([x_ce, x_cp]);
        }
        let rows: Vec<i64> = states.iter().map(|x| x.size()[0]).collect();
        let m = self.send[0].forward(&Tensor::cat(&states, 0)).split_with_sizes(&rows, 0);
        let mut m = m.into_iter();
        let mut next = || m.next().unwrap_or_else(&empty);
        [next(), next(), next(), next()]
    }

    /// The learnable adjacencies of `internal` mode (`[obj_obj, obj_pred, pred_obj, pred_pred]`),
    /// empty otherwise.
    pub fn learnable_adjacencies(&self) -> Vec<Tensor> {
        match &self.commonsense {
            Some(c) => [&c.obj_obj, &c.obj_pred, &c.pred_obj, &c.pred_pred]
                .iter()
                .filter(|b| b.learnable)
                .map(|b| b.adjacency.shallow_clone())
                .collect(),
            None => Vec::new(),
        }
    }
}

impl SceneGraphModel for Ksgn {
    fn device(&self) -> tch::Device {
        self.object_encoder.device()
    }

    fn forward_t(&self, batch: &SceneBatch, train: bool) -> SceneOutput {
        let mut s = self.forward_steps(batch, train);
        SceneOutput {
            object_logits: s.object_logits.pop().unwrap(),
            predicate_logits: s.predicate_logits.pop().unwrap(),
        }
    }

    /// With deep supervision: the initial readout (objects only), then the readout after each
    /// step before the last (module doc, "Deep supervision").
    fn training_outputs(&self, batch: &SceneBatch, train: bool) -> crate::TrainingOutputs {
        if !self.deep_supervision {
            return crate::TrainingOutputs { output: self.forward_t(batch, train), auxiliary: Vec::new() };
        }
        let mut steps = self.forward_steps(batch, train);
        let output = SceneOutput {
            object_logits: steps.object_logits.pop().expect("at least one readout"),
            predicate_logits: steps.predicate_logits.pop().expect("at least one readout"),
        };
        let initial = steps.initial_object_logits.expect("deep supervision keeps the initial readout");
        let mut auxiliary = vec![crate::AuxiliaryReadout { object_logits: initial, predicate_logits: None }];
        auxiliary.extend(
            steps
                .object_logits
                .into_iter()
                .zip(steps.predicate_logits)
                .map(|(o, p)| crate::AuxiliaryReadout { object_logits: o, predicate_logits: Some(p) }),
        );
        crate::TrainingOutputs { output, auxiliary }
    }

    fn encoded(&self) -> Option<&dyn EncodedForward> {
        Some(self)
    }
}

impl EncodedForward for Ksgn {
    fn encode_objects(&self, object_points: &Tensor) -> Tensor {
        profile::span(profile::POINTNETS, || self.object_encoder.forward(object_points))
    }

    fn encode_edges(&self, union_points: &Tensor) -> Tensor {
        profile::span(profile::POINTNETS, || self.union_encoder.forward(union_points))
    }

    fn forward_encoded(&self, objects: &Tensor, edges: &Tensor, inputs: SceneInputs, train: bool) -> SceneOutput {
        let mut s = self.steps_encoded(objects, edges, inputs, train);
        SceneOutput {
            object_logits: s.object_logits.pop().unwrap(),
            predicate_logits: s.predicate_logits.pop().unwrap(),
        }
    }

    fn forward_flops(&self, s: SceneShape) -> Vec<(&'static str, f64)> {
        self.flops(s)
    }
}

impl Ksgn {
    /// [`EncodedForward::forward_flops`]: the bridges count as the dense products they are.
    fn flops(&self, s: SceneShape) -> Vec<(&'static str, f64)> {
        let lin = |l: &nn::Linear| 2 * l.ws.size()[0] * l.ws.size()[1];
        let gru = |g: &Gru| lin(&g.w) + lin(&g.u_zr) + lin(&g.u_h);
        let h4 = self.se_proj.ws.size()[0] / 4;
        let t = self.steps as i64;
        let (send_se, send_sp) = (self.send_mlp(SE).flops_per_row(), self.send_mlp(SP).flops_per_row());
        let scene_step = s.n * (send_se + self.se_receive.flops_per_row() + gru(&self.se_gru))
            + s.e * (send_sp + self.sp_receive.flops_per_row() + gru(&self.sp_gru));
        let (objects, predicates) = match &self.heads {
            Heads::Mlp { object, predicate } => (s.n * object.flops_per_row(), s.e * predicate.flops_per_row()),
            Heads::Dot { se_out, sp_out, .. } => (s.n * se_out.flops_per_row(), s.e * sp_out.flops_per_row()),
        };
        let mut readout = (t.max(1)) * (objects + predicates);
        let mut kg = 0;
        if let Some(c) = &self.commonsense {
            let (nc, nr) = (c.obj_embedding.size()[0], c.pred_embedding.size()[0]);
            let hh = self.se_proj.ws.size()[0];
            kg += lin(&c.obj_proj) * nc + lin(&c.pred_proj) * nr;
            // CE/CP updates: every step but the last under the MLP heads.
            let updates = if matches!(self.heads, Heads::Mlp { .. }) { (t - 1).max(0) } else { t };
            let block = |b: &KgBlock| 2 * b.k() * b.adjacency.size()[1] * b.adjacency.size()[2] * h4;
            let kg_update = [&c.obj_obj, &c.obj_pred, &c.pred_obj, &c.pred_pred].iter().map(|b| block(b)).sum::<i64>()
                + 2 * nc * s.n * h4
                + nc * (c.ce_receive.flops_per_row() + gru(&c.ce_gru))
                + nr * (c.cp_receive.flops_per_row() + gru(&c.cp_gru));
            // SP → CP bridge products: in the updates after step 0 (before it the bridge is zero).
            kg += (updates - 1).max(0) * 2 * nr * s.e * h4;
            let send_kg = nc * self.send_mlp(CE).flops_per_row() + nr * self.send_mlp(CP).flops_per_row();
            // Bridges into the scene: the entity bridge every step, the predicate bridge from step 1.
            let bridges = t * 2 * s.n * nc * h4 + (t - 1).max(0) * 2 * s.e * nr * h4;
            kg += t * send_kg + bridges + updates * kg_update;
            // The initial readout seeds the first bridge; the dot heads read CE/CP at every readout.
            readout += objects;
            if let Heads::Dot { ce_out, cp_out, .. } = &self.heads {
                readout += (t.max(1) + 1) * nc * ce_out.flops_per_row()
                    + t.max(1) * nr * cp_out.flops_per_row()
                    + 2 * (t.max(1) + 1) * s.n * nc * hh
                    + 2 * t.max(1) * s.e * nr * hh;
            }
        } else if self.deep_supervision {
            readout += objects;
        }
        let proj = s.n * lin(&self.se_proj) + s.e * lin(&self.sp_proj);
        let pointnets = self.object_encoder.flops(s.n, s.p) + self.union_encoder.flops(s.e, s.pu);
        vec![
            (profile::POINTNETS, pointnets as f64),
            (profile::ENCODERS, proj as f64),
            (profile::MESSAGE_PASSING, (t * scene_step) as f64),
            (profile::KNOWLEDGE_GRAPH, kg as f64),
            (profile::READOUT, readout as f64),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::{Config, Readout};
    use crate::test_util::*;
    use crate::{KgMode, ModelConfig, ModelError, SceneGraphModel};
    use ksgn_kg_build::graph::EdgeSource;
    use ksgn_kg_build::KgVariant;
    use tch::{nn, nn::OptimizerConfig, Device, Tensor};

    fn config(mode: KgMode) -> Config {
        Config {
            point_widths: vec![8, 16],
            point_dim: 16,
            hidden: 16,
            steps: 2,
            top_k: 2,
            kg_mode: mode,
            dropout: 0.2,
            ..Config::default()
        }
    }
    fn cfg(mode: KgMode) -> ModelConfig {
        ModelConfig::Ksgn(config(mode))
    }
    fn kg_for(mode: KgMode) -> Option<ksgn_kg_build::KnowledgeGraph> {
        match mode {
            KgMode::External | KgMode::Internal => Some(test_kg(KgVariant::External, 100)),
            KgMode::Stats => Some(test_kg(KgVariant::Stats, 200)),
            KgMode::None => None,
        }
    }
    const MODES: [KgMode; 4] = [KgMode::External, KgMode::Internal, KgMode::Stats, KgMode::None];

    /// The KSGN of a config (`make` builds the boxed model; these tests need its per-step API).
    fn make_ksgn(
        cfg: &ModelConfig,
        kg: Option<&ksgn_kg_build::KnowledgeGraph>,
        seed: i64,
    ) -> (tch::nn::VarStore, super::Ksgn) {
        let ModelConfig::Ksgn(c) = cfg else { panic!("a KSGN config") };
        tch::manual_seed(seed);
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let m = super::Ksgn::new(&vs.root(), c, N_CLASSES, N_PRED, C, kg).expect("model builds");
        (vs, m)
    }

    fn with_readout(mode: KgMode, readout: Readout) -> ModelConfig {
        ModelConfig::Ksgn(Config { readout: Some(readout), ..config(mode) })
    }

    /// The contract over every KG mode with the MLP readout and the dot readout with a graph.
    /// T = 3: with the MLP readout the logits see the CP states only through the predicate
    /// bridge, which is empty at step 0, so zero-initialised (internal) adjacencies into CP get a
    /// gradient from T = 3 on (module doc).
    fn contract_cases() -> Vec<(ModelConfig, Option<ksgn_kg_build::KnowledgeGraph>)> {
        let three_steps = |mode: KgMode, readout: Readout| {
            (ModelConfig::Ksgn(Config { steps: 3, readout: Some(readout), ..config(mode) }), kg_for(mode))
        };
        let mut cases: Vec<_> = MODES.iter().map(|&mode| three_steps(mode, Readout::Mlp)).collect();
        cases.push(three_steps(KgMode::External, Readout::Dot));
        cases.push(three_steps(KgMode::Internal, Readout::Dot));
        cases
    }
    model_contract_tests!(contract_cases());

    /// The shared send MLP runs once over the rows of every node type: its messages equal the
    /// MLP applied to each type's states alone (a loop over the types), with and without
    /// commonsense nodes; per-type send MLPs use their own weights.
    #[test]
    fn one_send_over_all_node_types_equals_a_send_per_type() {
        let _rng = rng_lock();
        for (c, kg) in [
            (ModelConfig::Ksgn(Config { steps: 3, ..config(KgMode::External) }), kg_for(KgMode::External)),
            (cfg_per_type_send(), kg_for(KgMode::External)),
        ] {
            let (_vs, k) = make_ksgn(&c, kg.as_ref(), 9);
            let h = match &c {
                ModelConfig::Ksgn(c) => c.hidden,
                _ => unreachable!(),
            };
            let x: Vec<Tensor> = [7i64, 24, 5, 5].iter().map(|&n| Tensor::randn([n, h], FLOAT_CPU)).collect();
            let m = tch::no_grad(|| k.send_all(&x[SE_], &x[SP_], Some((&x[CE_], &x[CP_]))));
            let types = [(SE_, super::SE), (SP_, super::SP), (CE_, super::CE), (CP_, super::CP)];
            for (slot, node_type) in types {
                let one = tch::no_grad(|| k.send_mlp(node_type).forward(&x[slot]));
                let d = (&m[slot] - one).abs().max().double_value(&[]);
                assert!(d <= 1e-5, "{c:?}: messages of type {node_type} differ by {d}");
            }
            let scene_only = tch::no_grad(|| k.send_all(&x[SE_], &x[SP_], None));
            assert!(scene_only[0].allclose(&m[0], 1e-5, 1e-5, false) && scene_only[2].numel() == 0);
        }
    }

    // Index of each node type's states in the tests' `[se, sp, ce, cp]` arrays.
    const SE_: usize = 0;
    const SP_: usize = 1;
    const CE_: usize = 2;
    const CP_: usize = 3;
    const FLOAT_CPU: (tch::Kind, Device) = (tch::Kind::Float, Device::Cpu);

    /// A prepared block's messages are, per edge type `k`, the weighted sum over senders
    /// `Σ_src Â_k[src, dst] · m[src]` (a loop over receivers and types here), concatenated by
    /// type; learnable (internal) blocks are normalised first.
    #[test]
    fn prepared_block_messages_are_the_weighted_sums_per_edge_type() {
        let _rng = rng_lock();
        for learnable in [false, true] {
            let (k, n_src, n_dst, h) = (2i64, 4i64, 3i64, 5i64);
            let adjacency = Tensor::rand([k, n_src, n_dst], FLOAT_CPU);
            let block = super::KgBlock { adjacency: adjacency.shallow_clone(), learnable };
            let m = Tensor::randn([n_src, h], FLOAT_CPU);
            let got = super::KgBlock::messages(&block.prepared(tch::Kind::Float), &m).unwrap();
            assert_eq!(got.size(), [n_dst, k * h]);
            let a = if learnable { super::KgBlock::normalise(&adjacency) } else { adjacency };
            for dst in 0..n_dst {
                for t in 0..k {
                    let mut want = Tensor::zeros([h], FLOAT_CPU);
                    for src in 0..n_src {
                        want += a.get(t).get(src).get(dst) * m.get(src);
                    }
                    let have = got.get(dst).narrow(0, t * h, h);
                    assert!(have.allclose(&want, 1e-5, 1e-6, false), "type {t}, receiver {dst}");
                }
            }
        }
    }

    fn cfg_per_type_send() -> ModelConfig {
        ModelConfig::Ksgn(Config { steps: 3, shared_send_mlp: false, ..config(KgMode::External) })
    }

    /// Names and shapes of the parameters under the given top-level names.
    fn parameters_under(vs: &nn::VarStore, prefixes: &[&str]) -> Vec<(String, Vec<i64>)> {
        let mut v: Vec<(String, Vec<i64>)> = vs
            .variables()
            .into_iter()
            .filter(|(name, _)| prefixes.iter().any(|p| name.split('.').next() == Some(*p)))
            .map(|(name, t)| (name, t.size()))
            .collect();
        v.sort();
        v
    }

    /// The MLP readout is one head, the same in `none` and `external` mode; the dot readout has
    /// the GB-Net out-MLPs instead.
    #[test]
    fn mlp_readout_is_the_same_head_with_and_without_a_knowledge_graph() {
        let _rng = rng_lock();
        let heads = ["object_classifier", "predicate_classifier"];
        let outs = ["se_out", "sp_out", "ce_out", "cp_out"];
        let (vs_none, _) = make(&with_readout(KgMode::None, Readout::Mlp), None, 8);
        let (vs_ext, _) = make(&with_readout(KgMode::External, Readout::Mlp), kg_for(KgMode::External).as_ref(), 8);
        let (vs_dot, _) = make(&with_readout(KgMode::External, Readout::Dot), kg_for(KgMode::External).as_ref(), 8);
        let none_heads = parameters_under(&vs_none, &heads);
        assert_eq!(none_heads.len(), 8, "two 2-layer MLPs: {none_heads:?}");
        assert!(none_heads.contains(&("object_classifier.1.weight".to_string(), vec![N_CLASSES, 16])));
        assert!(none_heads.contains(&("predicate_classifier.1.weight".to_string(), vec![N_PRED, 16])));
        assert_eq!(parameters_under(&vs_ext, &heads), none_heads);
        assert!(parameters_under(&vs_ext, &outs).is_empty());
        assert!(parameters_under(&vs_dot, &heads).is_empty());
        assert_eq!(parameters_under(&vs_dot, &outs).len(), 16);
    }

    /// The dot readout needs commonsense nodes; a config without the key means what it was
    /// trained with (dot with a knowledge graph, mlp without), and the key round-trips.
    #[test]
    fn readout_config() {
        let _rng = rng_lock();
        let vs = nn::VarStore::new(Device::Cpu);
        let dot_none = Config { readout: Some(Readout::Dot), ..config(KgMode::None) };
        let err = super::Ksgn::new(&vs.root(), &dot_none, N_CLASSES, N_PRED, C, None).unwrap_err();
        assert!(matches!(&err, ModelError::Config(m) if m.contains("dot")), "{err}");
        assert_eq!(Config::default().readout(), Readout::Mlp);
        let legacy = |mode: &str| -> Config {
            let ModelConfig::Ksgn(k) =
                serde_json::from_str(&format!(r#"{{"model":"ksgn","kg_mode":"{mode}"}}"#)).unwrap()
            else {
                panic!()
            };
            k
        };
        assert_eq!((legacy("external").readout, legacy("external").readout()), (None, Readout::Dot));
        assert_eq!(legacy("none").readout(), Readout::Mlp);
        let s = serde_json::to_string(&ModelConfig::Ksgn(Config { readout: Some(Readout::Dot), ..Config::default() }))
            .unwrap();
        assert!(s.contains(r#""readout":"dot""#), "{s}");
        let back: ModelConfig = serde_json::from_str(&s).unwrap();
        let ModelConfig::Ksgn(k) = back else { panic!() };
        assert_eq!(k.readout(), Readout::Dot);
        // A legacy config is written back without the key (so it still means the same).
        assert!(!serde_json::to_string(&legacy("internal")).unwrap().contains("readout"));
    }
    /// Per-type send MLPs (GB-Net's option) get gradients too; the contract covers the shared one.
    #[test]
    fn per_type_send_mlps_get_gradients() {
        let per_type = ModelConfig::Ksgn(Config { steps: 3, shared_send_mlp: false, ..config(KgMode::External) });
        check_all_parameters_get_gradients(&per_type, kg_for(KgMode::External).as_ref());
    }

    /// Same seed and input, four modes: four different outputs. External and stats graphs share
    /// shapes (so their weights are identical) and differ only in adjacency values; internal is
    /// the external model with zero adjacencies.
    #[test]
    fn knowledge_graph_modes_give_different_outputs() {
        let _rng = rng_lock();
        let b = random_batch(6, 18, 16, 16, 21);
        let outs: Vec<Tensor> = MODES
            .iter()
            .map(|&mode| {
                let kg = kg_for(mode);
                let (_vs, m) = make(&cfg(mode), kg.as_ref(), 5);
                tch::no_grad(|| m.forward_t(&b, false)).object_logits
            })
            .collect();
        let (_vs1, ext) = make(&cfg(KgMode::External), kg_for(KgMode::External).as_ref(), 5);
        let (vs2, _) = make(
            &ModelConfig::Ksgn(Config { kg_mode: KgMode::Stats, ..config(KgMode::Stats) }),
            kg_for(KgMode::Stats).as_ref(),
            5,
        );
        assert_eq!(crate::parameter_count(&_vs1), crate::parameter_count(&vs2), "external/stats should share weights");
        drop(ext);
        for i in 0..4 {
            for j in i + 1..4 {
                let d = (&outs[i] - &outs[j]).abs().max().double_value(&[]);
                assert!(d > 1e-5, "{:?} and {:?} gave the same outputs (max diff {d})", MODES[i], MODES[j]);
            }
        }
    }

    /// Internal adjacencies start at zero, are parameters, and move under training; external
    /// ones are buffers. T = 3: with the MLP readout the adjacencies into CP learn from T = 3 on
    /// (module doc).
    #[test]
    fn internal_adjacencies_are_learned() {
        let _rng = rng_lock();
        let kg = kg_for(KgMode::Internal).unwrap();
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let internal = Config { steps: 3, ..config(KgMode::Internal) };
        let m = super::Ksgn::new(&vs.root(), &internal, N_CLASSES, N_PRED, C, Some(&kg)).unwrap();
        let adj = m.learnable_adjacencies();
        assert_eq!(adj.len(), 4);
        assert!(adj.iter().all(|a| a.abs().sum(tch::Kind::Float).double_value(&[]) == 0.0));
        let adj_numel: i64 = adj.iter().map(|a| a.numel() as i64).sum();
        let vs_ext = nn::VarStore::new(Device::Cpu);
        let ext = super::Ksgn::new(&vs_ext.root(), &config(KgMode::External), N_CLASSES, N_PRED, C, Some(&kg)).unwrap();
        assert!(ext.learnable_adjacencies().is_empty());
        assert_eq!(crate::parameter_count(&vs), crate::parameter_count(&vs_ext) + adj_numel);
        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
        let b = random_batch(5, 14, 16, 16, 22);
        for _ in 0..3 {
            opt.backward_step(&loss(&m, &b, true));
        }
        for a in m.learnable_adjacencies() {
            assert!(a.abs().sum(tch::Kind::Float).double_value(&[]) > 0.0, "an internal adjacency did not change");
        }
    }

    /// Dropping a source removes its edge types (narrower receive MLP, other outputs); dropping
    /// every source still builds and runs.
    #[test]
    fn drop_sources_remove_edge_types() {
        let _rng = rng_lock();
        let kg = kg_for(KgMode::External).unwrap();
        let b = random_batch(5, 10, 16, 16, 23);
        let count = |drop: Vec<EdgeSource>| {
            let c = ModelConfig::Ksgn(Config { drop_sources: drop, ..config(KgMode::External) });
            let (vs, m) = make(&c, Some(&kg), 6);
            let out = tch::no_grad(|| m.forward_t(&b, false));
            (crate::parameter_count(&vs), out.object_logits)
        };
        let (p_all, o_all) = count(vec![]);
        let (p_cn, o_cn) = count(vec![EdgeSource::ConceptNet]);
        let (p_none, o_none) =
            count(vec![EdgeSource::VisualGenome, EdgeSource::ConceptNet, EdgeSource::WordNet, EdgeSource::Manual]);
        assert!(p_all > p_cn && p_cn > p_none);
        assert!((&o_all - &o_cn).abs().max().double_value(&[]) > 1e-6);
        assert_eq!(o_none.size(), [5, N_CLASSES]);
    }

    #[test]
    fn bad_knowledge_graphs_are_errors() {
        let _rng = rng_lock();
        let vs = nn::VarStore::new(Device::Cpu);
        let build = |c: &Config, kg| super::Ksgn::new(&vs.root(), c, N_CLASSES, N_PRED, C, kg).map(|_| ());
        assert!(matches!(build(&config(KgMode::External), None), Err(ModelError::MissingKnowledgeGraph { .. })));
        let stats = kg_for(KgMode::Stats).unwrap();
        assert!(matches!(build(&config(KgMode::External), Some(&stats)), Err(ModelError::KgVariant { .. })));
        let mut wrong = kg_for(KgMode::External).unwrap();
        wrong.obj_pred.cols += 1;
        assert!(matches!(
            build(&config(KgMode::External), Some(&wrong)),
            Err(ModelError::KgShape { block: "obj_pred", .. })
        ));
        let mut wrong = kg_for(KgMode::External).unwrap();
        wrong.pred_pred_types.pop();
        assert!(matches!(build(&config(KgMode::External), Some(&wrong)), Err(ModelError::KgTypes { .. })));
        let mut wrong = kg_for(KgMode::External).unwrap();
        wrong.obj_embedding.pop();
        assert!(matches!(build(&config(KgMode::Internal), Some(&wrong)), Err(ModelError::KgEmbedding { .. })));
    }

    /// Per-step logits: T entries of the same readout, the last equals `forward_t`.
    #[test]
    fn forward_steps_returns_every_step() {
        let _rng = rng_lock();
        for (mode, readout) in
            [(KgMode::External, Readout::Mlp), (KgMode::External, Readout::Dot), (KgMode::None, Readout::Mlp)]
        {
            let kg = kg_for(mode);
            let (_vs, m) = make_ksgn(&with_readout(mode, readout), kg.as_ref(), 7);
            let b = random_batch(4, 8, 16, 16, 24);
            let steps = tch::no_grad(|| m.forward_steps(&b, false));
            assert_eq!(steps.object_logits.len(), 2);
            assert_eq!(steps.object_logits[0].size(), [4, N_CLASSES]);
            assert_eq!(steps.predicate_logits[0].size(), [8, N_PRED]);
            assert_eq!(steps.predicate_logits[1].size(), [8, N_PRED]);
            let out = tch::no_grad(|| m.forward_t(&b, false));
            assert!(out.predicate_logits.equal(&steps.predicate_logits[1]));
            assert!(!steps.object_logits[0].equal(&steps.object_logits[1]));
        }
    }

    /// Deep supervision is off by default and for a config without the key, written only when on;
    /// the initial readout is kept when it is supervised (also without a graph) or seeds a bridge.
    #[test]
    fn deep_supervision_keeps_the_initial_readout() {
        let _rng = rng_lock();
        let legacy: Config = serde_json::from_str(r#"{"hidden":64}"#).unwrap();
        assert!(!legacy.deep_supervision);
        assert!(!serde_json::to_string(&Config::default()).unwrap().contains("deep_supervision"));
        let on = Config { deep_supervision: true, ..Config::default() };
        let back: Config = serde_json::from_str(&serde_json::to_string(&on).unwrap()).unwrap();
        assert!(back.deep_supervision);
        let b = random_batch(4, 8, 16, 16, 25);
        for (mode, deep, kept) in
            [(KgMode::None, false, false), (KgMode::None, true, true), (KgMode::External, false, true)]
        {
            let kg = kg_for(mode);
            let (_vs, k) =
                make_ksgn(&ModelConfig::Ksgn(Config { deep_supervision: deep, ..config(mode) }), kg.as_ref(), 8);
            assert_eq!(k.deep_supervision(), deep);
            let steps = tch::no_grad(|| k.forward_steps(&b, false));
            assert_eq!(steps.initial_object_logits.map(|l| l.size()), kept.then(|| vec![4, N_CLASSES]));
        }
    }

    /// The training hook: without deep supervision only the output; with it T = 3 gives the
    /// initial readout (objects only) and the readouts after steps 1 and 2 (objects and
    /// predicates), each equal to `forward_steps`'s, and the output equals `forward_t`.
    #[test]
    fn training_outputs_supervise_every_bridge_readout_with_deep_supervision() {
        let _rng = rng_lock();
        let b = random_batch(4, 8, 16, 16, 26);
        for (mode, deep) in [(KgMode::External, false), (KgMode::External, true), (KgMode::None, true)] {
            let kg = kg_for(mode);
            let cfg = Config { deep_supervision: deep, steps: 3, dropout: 0.0, ..config(mode) };
            let (_vs, k) = make_ksgn(&ModelConfig::Ksgn(cfg), kg.as_ref(), 8);
            let t = tch::no_grad(|| k.training_outputs(&b, false));
            let steps = tch::no_grad(|| k.forward_steps(&b, false));
            let out = tch::no_grad(|| k.forward_t(&b, false));
            assert!(t.output.object_logits.equal(&out.object_logits));
            assert!(t.output.predicate_logits.equal(&out.predicate_logits));
            if !deep {
                assert!(t.auxiliary.is_empty());
                continue;
            }
            let kinds: Vec<bool> = t.auxiliary.iter().map(|a| a.predicate_logits.is_some()).collect();
            assert_eq!(kinds, [false, true, true], "{mode:?}");
            assert!(t.auxiliary[0].object_logits.equal(steps.initial_object_logits.as_ref().unwrap()));
            for (a, s) in t.auxiliary[1..].iter().zip(0..2) {
                assert!(a.object_logits.equal(&steps.object_logits[s]));
                assert!(a.predicate_logits.as_ref().unwrap().equal(&steps.predicate_logits[s]));
            }
        }
    }

    #[test]
    fn top_k_keeps_k_entries_per_row() {
        let q = Tensor::from_slice(&[0.1f32, 0.5, 0.2, 0.2, 0.7, 0.1, 0.1, 0.1]).reshape([2i64, 4]);
        let b = super::top_k_rows(&q, 2);
        assert_eq!(b.gt(0.0).sum(tch::Kind::Int64).int64_value(&[]), 4);
        assert!((b.get(0).get(1).double_value(&[]) - 0.5).abs() < 1e-7 && b.get(0).get(0).double_value(&[]) == 0.0);
    }

    #[test]
    fn config_round_trips_with_model_tag() {
        for kind in crate::ModelKind::ALL {
            for c in [ModelConfig::reference(kind), ModelConfig::quick(kind)] {
                let s = serde_json::to_string(&c).unwrap();
                assert!(s.contains(&format!("\"model\":\"{}\"", kind.name().to_lowercase())), "{s}");
                let back: ModelConfig = serde_json::from_str(&s).unwrap();
                assert_eq!(back, c);
                assert_eq!(back.kind(), kind);
            }
        }
        let partial: ModelConfig =
            serde_json::from_str(r#"{"model":"ksgn","hidden":64,"kg_mode":"internal","drop_sources":["concept_net"]}"#)
                .unwrap();
        let ModelConfig::Ksgn(k) = partial else { panic!() };
        assert_eq!((k.hidden, k.steps, k.top_k, k.kg_mode, k.shared_send_mlp), (64, 3, 5, KgMode::Internal, true));
        assert_eq!(k.drop_sources, vec![EdgeSource::ConceptNet]);
    }
}

/// The knowledge path in isolation: the knowledge probe (`ksgn_study::probe`) reduced to its
/// mechanism. Two twin classes (0, 1) share one geometry; each has its own parent class (2, 3;
/// distinct geometry) in the scene, and the twin has no scene edge at all, so only the commonsense
/// graph (twin ↔ parent edges in the Visual Genome slots, plus both twins subjects of one predicate
/// whose objects are the parents, as the probe graph has) can tell the twins apart.
///
/// With the paper's MLP readout the class knowledge reaches the object head only as the entity
/// bridge's mixture of class-node messages, which is 50/50 between the twins while the twin is
/// ambiguous, and arrives at the last of the three steps: learning it is
/// seed-dependent (the test below learns it at two of three seeds). GB-Net's dot readout applies each class
/// node's state to its own logit.
#[cfg(test)]
mod knowledge_path {
    use super::{Config, Readout};
    use crate::test_util::*;
    use crate::{KgMode, ModelConfig, SceneBatch};
    use ksgn_kg_build::KgVariant;
    use tch::{nn::OptimizerConfig, Device, Kind, Tensor};

    /// Objects: the twin (class `twin`), its parent (`2 + twin`) and a filler (4); edges only
    /// parent ↔ filler. Points are N(0, 1), the parent's shifted by ±2 on channel 0 (one
    /// direction per parent class), the filler's by 2 on channel 1.
    fn scene(twin: i64, seed: i64) -> SceneBatch {
        tch::manual_seed(seed);
        let opts = (Kind::Float, Device::Cpu);
        let shift = Tensor::zeros([3, C, 16], opts);
        let _ = shift.get(1).get(0).fill_(if twin == 0 { 2.0 } else { -2.0 });
        let _ = shift.get(2).get(1).fill_(2.0);
        SceneBatch {
            object_points: Tensor::randn([3, C, 16], opts) + shift,
            object_context: Tensor::zeros([3, 11], opts),
            edge_index: Tensor::from_slice(&[1i64, 2, 2, 1]).reshape([2, 2]),
            union_points: Tensor::randn([2, C + 1, 16], opts),
            union_context: Tensor::zeros([2, 11], opts),
            edge_descriptor: Tensor::zeros([2, 11], opts),
            object_labels: Tensor::from_slice(&[twin, 2 + twin, 4]),
            predicate_targets: Tensor::zeros([2, N_PRED], opts),
        }
    }

    /// The rules `twin_k —predicate 1→ parent_k` in the probe graph's slots.
    fn rule_graph() -> ksgn_kg_build::KnowledgeGraph {
        let mut kg = test_kg(KgVariant::External, 1);
        for m in [&mut kg.obj_obj, &mut kg.obj_pred, &mut kg.pred_obj, &mut kg.pred_pred] {
            m.data.iter_mut().for_each(|v| *v = 0.0);
        }
        for (twin, parent) in [(0, 2), (1, 3)] {
            kg.obj_obj.set(0, twin, parent, 1.0);
            kg.obj_obj.set(1, parent, twin, 1.0);
            kg.obj_pred.set(0, twin, 1, 0.5);
            kg.pred_obj.set(0, 1, parent, 1.0);
        }
        kg
    }

    /// Twin accuracy on 200 fresh scenes after `iterations` Adam steps (lr 1e-3, one scene each).
    fn twin_accuracy(mode: KgMode, readout: Readout, iterations: i64, seed: i64) -> f64 {
        let _rng = rng_lock();
        let cfg = ModelConfig::Ksgn(Config {
            point_widths: vec![16, 32],
            point_dim: 32,
            hidden: 32,
            steps: 3,
            top_k: 2,
            kg_mode: mode,
            readout: Some(readout),
            ..Config::default()
        });
        let graph = rule_graph();
        let (vs, m) = make(&cfg, (mode != KgMode::None).then_some(&graph), seed);
        let mut opt = tch::nn::Adam::default().build(&vs, 1e-3).unwrap();
        for i in 0..iterations {
            opt.backward_step(&loss(m.as_ref(), &scene(i % 2, 1000 * seed + i), true));
        }
        let right = (0..200i64)
            .filter(|i| {
                let out = tch::no_grad(|| m.forward_t(&scene(i % 2, 100_000 + i), false));
                out.object_logits.get(0).argmax(0, false).int64_value(&[]) == i % 2
            })
            .count();
        right as f64 / 200.0
    }

    /// The fixed edges carry the rule to the object head: with the dot readout at one seed; with
    /// the paper's MLP readout, which learns it at some seeds only (module doc), at two of seeds
    /// 1–3 (measured 0.845, 0.885, 0.475 on a graph with the real edge types). A knowledge path
    /// that carries nothing leaves every seed at chance. Without a graph the twins stay at chance.
    #[test]
    fn fixed_edges_carry_the_rule_to_the_object_head() {
        let dot = twin_accuracy(KgMode::External, Readout::Dot, 600, 1);
        assert!(dot >= 0.95, "external graph, dot readout: twin accuracy {dot}");
        let mlp: Vec<f64> = (1..=3).map(|s| twin_accuracy(KgMode::External, Readout::Mlp, 600, s)).collect();
        let learned = mlp.iter().filter(|&&a| a >= 0.8).count();
        assert!(learned >= 2, "external graph, MLP readout: twin accuracy {mlp:?} (learned at {learned} of 3 seeds)");
        let none = twin_accuracy(KgMode::None, Readout::Mlp, 600, 1);
        assert!(none <= 0.65, "no graph: twin accuracy {none} (should be chance, 0.5)");
    }
}
