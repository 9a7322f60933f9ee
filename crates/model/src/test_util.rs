//! Shared test helpers: random scenes, permutations, hand-made knowledge graphs and the
//! model-independent checks every model's tests run.

use crate::{build_model, ModelConfig, SceneBatch, SceneGraphModel};
use ksgn_kg_build::graph::Matrix3;
use ksgn_kg_build::{KgVariant, KnowledgeGraph};
use tch::{nn, nn::OptimizerConfig, Device, Kind, Tensor};

pub const C: i64 = 3; // point channels

/// libtorch's random generator is global: tests that seed it hold this lock for their whole
/// run, so parallel test threads cannot interleave their draws (which would break seeding).
static RNG_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    RNG_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}
pub const N_CLASSES: i64 = 5;
pub const N_PRED: i64 = 4;

/// A random scene with `n` objects and `e` edges (subject ≠ object when n > 1).
pub fn random_batch(n: i64, e: i64, p: i64, pu: i64, seed: i64) -> SceneBatch {
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    let subj = Tensor::randint(n.max(1), [e], (Kind::Int64, Device::Cpu));
    let obj = if n > 1 {
        (&subj + 1i64 + Tensor::randint(n - 1, [e], (Kind::Int64, Device::Cpu))).remainder(n)
    } else {
        subj.copy()
    };
    SceneBatch {
        object_points: Tensor::randn([n, C, p], opts),
        object_context: Tensor::rand([n, 11], opts) + 0.1,
        edge_index: Tensor::stack(&[subj, obj], 0),
        union_points: Tensor::randn([e, C + 1, pu], opts),
        union_context: Tensor::rand([e, 11], opts) + 0.1,
        edge_descriptor: Tensor::randn([e, 11], opts),
        object_labels: Tensor::randint(N_CLASSES, [n], (Kind::Int64, Device::Cpu)),
        predicate_targets: Tensor::rand([e, N_PRED], opts).ge(0.6).to_kind(Kind::Float),
    }
}

/// Objects reordered by `perm` (new k = old perm[k]) and edges by `eperm`.
pub fn permute(b: &SceneBatch, perm: &Tensor, eperm: &Tensor) -> SceneBatch {
    let inv = perm.argsort(0, false);
    let ei = b.edge_index.index_select(1, eperm);
    SceneBatch {
        object_points: b.object_points.index_select(0, perm),
        object_context: b.object_context.index_select(0, perm),
        edge_index: inv.index_select(0, &ei.flatten(0, -1)).reshape([2i64, -1]),
        union_points: b.union_points.index_select(0, eperm),
        union_context: b.union_context.index_select(0, eperm),
        edge_descriptor: b.edge_descriptor.index_select(0, eperm),
        object_labels: b.object_labels.index_select(0, perm),
        predicate_targets: b.predicate_targets.index_select(0, eperm),
    }
}

/// A local generator (splitmix64) for test knowledge graphs: they are built outside
/// [`rng_lock`], so they must not touch libtorch's process-global generator, which a concurrently
/// running seeded test is using.
struct LocalRng(u64);

impl LocalRng {
    /// Uniform in [0, 1).
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
    fn vec(&mut self, len: usize) -> Vec<f32> {
        (0..len).map(|_| self.next()).collect()
    }
    fn matrix(&mut self, k: usize, rows: usize, cols: usize, density: f32) -> Matrix3 {
        let data = (0..k * rows * cols).map(|_| if self.next() < density { self.next() } else { 0.0 }).collect();
        Matrix3 { k, rows, cols, data }
    }
}

/// A small random knowledge graph for `N_CLASSES` / `N_PRED` (seeded).
pub fn test_kg(variant: KgVariant, seed: i64) -> KnowledgeGraph {
    sized_kg(variant, N_CLASSES as usize, N_PRED as usize, 6, 0.5, seed)
}

/// A random knowledge graph for `c` classes and `r` predicates with `d`-wide features, the
/// paper graph's edge types, `density` of the adjacency entries non-zero (seeded).
pub fn sized_kg(variant: KgVariant, c: usize, r: usize, d: usize, density: f32, seed: i64) -> KnowledgeGraph {
    let mut rng = LocalRng(seed as u64);
    let r1 = r + 1;
    let mut pred_embedding = rng.vec(r1 * d);
    pred_embedding[..d].iter_mut().for_each(|v| *v = 0.0); // `none` = zero row
    let [oo, op, po, pp] = ksgn_kg_build::external_edge_types();
    let blocks = [
        (rng.matrix(oo.len(), c, c, density), oo),
        (rng.matrix(op.len(), c, r1, density), op),
        (rng.matrix(po.len(), r1, c, density), po),
        (rng.matrix(pp.len(), r1, r1, density), pp),
    ];
    let obj_embedding = rng.vec(c * d);
    KnowledgeGraph::new(ksgn_vocab::Setting::O27R7, variant, blocks, [obj_embedding, pred_embedding], d)
}

/// A fresh VarStore and model from `cfg` with `tch::manual_seed(seed)`.
pub fn make(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>, seed: i64) -> (nn::VarStore, Box<dyn SceneGraphModel>) {
    tch::manual_seed(seed);
    let vs = nn::VarStore::new(Device::Cpu);
    let m = build_model(&vs.root(), cfg, N_CLASSES, N_PRED, C, kg).expect("model builds");
    (vs, m)
}

pub fn loss(m: &dyn SceneGraphModel, b: &SceneBatch, train: bool) -> Tensor {
    let out = m.forward_t(b, train);
    let lo = out.object_logits.cross_entropy_for_logits(&b.object_labels);
    if b.n_edges() == 0 {
        return lo;
    }
    lo + out.predicate_logits.binary_cross_entropy_with_logits::<Tensor>(
        &b.predicate_targets,
        None,
        None,
        tch::Reduction::Mean,
    )
}

/// Output shapes on scenes of several sizes, including one object and no edges; the batch
/// passes `check` and the outputs are finite.
pub fn check_shapes(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>) {
    let _rng = rng_lock();
    let (_vs, m) = make(cfg, kg, 1);
    for (n, e, p, pu) in [(1, 0, 16, 16), (2, 2, 8, 12), (6, 20, 16, 16), (11, 40, 4, 8)] {
        let b = random_batch(n, e, p, pu, 7 + n);
        b.check(C).unwrap();
        for train in [false, true] {
            let out = tch::no_grad(|| m.forward_t(&b, train));
            assert_eq!(out.object_logits.size(), [n, N_CLASSES], "objects n={n} e={e}");
            assert_eq!(out.predicate_logits.size(), [e, N_PRED], "predicates n={n} e={e}");
            assert!(truthy(&out.object_logits.isfinite().all()), "finite n={n}");
            assert!(e == 0 || truthy(&out.predicate_logits.isfinite().all()), "finite n={n}");
        }
    }
}

/// Permuting objects and edges permutes the eval-mode outputs.
pub fn check_permutation_equivariance(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>) {
    let _rng = rng_lock();
    let (_vs, m) = make(cfg, kg, 2);
    let b = random_batch(7, 24, 16, 16, 3);
    let perm = Tensor::from_slice(&[3i64, 0, 6, 1, 5, 2, 4]);
    let eperm = Tensor::randperm(24, (Kind::Int64, Device::Cpu));
    let pb = permute(&b, &perm, &eperm);
    let (o, po) = tch::no_grad(|| (m.forward_t(&b, false), m.forward_t(&pb, false)));
    let d_obj = (o.object_logits.index_select(0, &perm) - &po.object_logits).abs().max().double_value(&[]);
    let d_pred = (o.predicate_logits.index_select(0, &eperm) - &po.predicate_logits).abs().max().double_value(&[]);
    let scale = o.object_logits.abs().max().double_value(&[]).max(1.0);
    assert!(d_obj < 1e-4 * scale && d_pred < 1e-4 * scale, "object diff {d_obj}, predicate diff {d_pred}");
    // A non-trivial check: the permutation really moved outputs around.
    assert!((o.object_logits - &po.object_logits).abs().max().double_value(&[]) > 1e-3);
}

/// One backward pass gives every trainable parameter a non-zero gradient.
pub fn check_all_parameters_get_gradients(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>) {
    let _rng = rng_lock();
    let (vs, m) = make(cfg, kg, 3);
    let b = random_batch(6, 20, 16, 16, 4);
    loss(m.as_ref(), &b, false).backward();
    let vars = vs.variables();
    assert!(!vars.is_empty());
    for (name, v) in vars {
        if !v.requires_grad() {
            continue;
        }
        let g = v.grad();
        assert!(g.defined(), "{name}: no gradient");
        assert!(g.abs().sum(Kind::Float).double_value(&[]) > 0.0, "{name}: zero gradient");
    }
}

/// A tiny scene (4 distinct objects, all 12 ordered pairs, random multi-hot predicates) is
/// learned to 100 % object and predicate accuracy within `max_steps` Adam steps.
pub fn check_learns_tiny_scene(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>, max_steps: usize) {
    let _rng = rng_lock();
    let (vs, m) = make(cfg, kg, 4);
    let mut b = random_batch(4, 0, 16, 16, 5);
    let pairs: Vec<(i64, i64)> = (0..4).flat_map(|s| (0..4).filter(move |&o| o != s).map(move |o| (s, o))).collect();
    let (s, o): (Vec<i64>, Vec<i64>) = pairs.into_iter().unzip();
    let e = s.len() as i64;
    let full = random_batch(4, e, 16, 16, 6);
    b.edge_index = Tensor::stack(&[Tensor::from_slice(&s), Tensor::from_slice(&o)], 0);
    b.union_points = full.union_points;
    b.union_context = full.union_context;
    b.edge_descriptor = full.edge_descriptor;
    b.predicate_targets = full.predicate_targets;
    b.object_labels = Tensor::from_slice(&[0i64, 3, 1, 4]);
    let mut opt = nn::Adam::default().build(&vs, 3e-3).unwrap();
    let accurate = |m: &dyn SceneGraphModel| {
        let out = tch::no_grad(|| m.forward_t(&b, false));
        let obj_ok = out.object_logits.argmax(1, false).eq_tensor(&b.object_labels).all();
        let pred_ok = out.predicate_logits.gt(0.0).to_kind(Kind::Float).eq_tensor(&b.predicate_targets).all();
        truthy(&obj_ok) && truthy(&pred_ok)
    };
    for step in 0..max_steps {
        if accurate(m.as_ref()) {
            eprintln!("learned the tiny scene in {step} steps");
            return;
        }
        opt.backward_step(&loss(m.as_ref(), &b, true));
    }
    let out = tch::no_grad(|| m.forward_t(&b, false));
    let obj_wrong = out.object_logits.argmax(1, false).ne_tensor(&b.object_labels).sum(Kind::Int64).int64_value(&[]);
    let pred_wrong = out
        .predicate_logits
        .gt(0.0)
        .to_kind(Kind::Float)
        .ne_tensor(&b.predicate_targets)
        .sum(Kind::Int64)
        .int64_value(&[]);
    let l = tch::no_grad(|| loss(m.as_ref(), &b, false)).double_value(&[]);
    assert!(
        accurate(m.as_ref()),
        "not learned in {max_steps} steps: {obj_wrong} objects, {pred_wrong} predicate entries wrong, loss {l}"
    );
}

/// Same seed → the same weights and the same outputs; another seed → other weights.
pub fn check_seed_determinism(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>) {
    let _rng = rng_lock();
    let (vs1, m1) = make(cfg, kg, 11);
    let (vs2, m2) = make(cfg, kg, 11);
    let (vs3, _m3) = make(cfg, kg, 12);
    let (v1, v2, v3) = (vs1.variables(), vs2.variables(), vs3.variables());
    assert_eq!(v1.len(), v2.len());
    let mut any_differs = false;
    for (name, t) in &v1 {
        assert!(t.equal(&v2[name]), "{name} differs for the same seed");
        any_differs |= t.numel() > 1 && !t.equal(&v3[name]);
    }
    assert!(any_differs, "another seed gave identical weights");
    let b = random_batch(5, 12, 16, 16, 8);
    let (o1, o2) = tch::no_grad(|| (m1.forward_t(&b, false), m2.forward_t(&b, false)));
    assert!(o1.object_logits.equal(&o2.object_logits) && o1.predicate_logits.equal(&o2.predicate_logits));
}

/// Eval mode is deterministic; train mode (dropout) changes the outputs.
pub fn check_dropout_only_in_training(cfg: &ModelConfig, kg: Option<&KnowledgeGraph>) {
    let _rng = rng_lock();
    let (_vs, m) = make(cfg, kg, 13);
    let b = random_batch(5, 12, 16, 16, 9);
    let (e1, e2, t1) = tch::no_grad(|| (m.forward_t(&b, false), m.forward_t(&b, false), m.forward_t(&b, true)));
    assert!(e1.object_logits.equal(&e2.object_logits) && e1.predicate_logits.equal(&e2.predicate_logits));
    assert!(
        !e1.predicate_logits.allclose(&t1.predicate_logits, 1e-6, 1e-6, false),
        "dropout had no effect in training"
    );
}

pub fn truthy(t: &Tensor) -> bool {
    t.int64_value(&[]) != 0
}

/// The contract every model's tests run: six tests over the `(config, knowledge graph)` cases
/// that `$cases` evaluates to (an iterable of `(ModelConfig, Option<KnowledgeGraph>)`): output
/// shapes, permutation equivariance, a gradient for every parameter, learning a tiny scene, the
/// same model from the same seed, dropout only in training.
macro_rules! model_contract_tests {
    ($cases:expr) => {
        #[test]
        fn contract_shapes() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_shapes(&cfg, kg.as_ref());
            }
        }
        #[test]
        fn contract_permutation_equivariance() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_permutation_equivariance(&cfg, kg.as_ref());
            }
        }
        #[test]
        fn contract_every_parameter_gets_a_gradient() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_all_parameters_get_gradients(&cfg, kg.as_ref());
            }
        }
        #[test]
        fn contract_learns_a_tiny_scene() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_learns_tiny_scene(&cfg, kg.as_ref(), 400);
            }
        }
        #[test]
        fn contract_same_seed_same_model() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_seed_determinism(&cfg, kg.as_ref());
            }
        }
        #[test]
        fn contract_dropout_only_in_training() {
            for (cfg, kg) in $cases {
                $crate::test_util::check_dropout_only_in_training(&cfg, kg.as_ref());
            }
        }
    };
}
pub(crate) use model_contract_tests;

/// Zeroes the accumulated gradient of every trainable variable of `vs`.
pub fn zero_grads(vs: &nn::VarStore) {
    for t in vs.trainable_variables() {
        let mut g = t.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    }
}
