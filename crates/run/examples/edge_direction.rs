//! Where a trained SGPN loses the direction of a viewpoint pair: whether `left` can be told from
//! `right` by its own scores, and by a linear read-out of its union encodings, of its edge
//! features after each TripletGCN layer and of its predicate logits. Each figure is the ROC AUC
//! on the test split's pairs that carry exactly one of the two predicates; a read-out is a
//! logistic regression fitted on the training split's pairs (standardised features, full-batch
//! Adam, 500 steps). The edge features are recomputed from the loaded weights as
//! `ksgn_model::sgpn` computes them.
//!
//! Prints a Markdown report (`scripts/sgpn-direction.sh` writes it for the study's runs):
//!
//! ```sh
//! cargo run --release -p ksgn-run --example edge_direction -- \
//!     results/runs/o160r26/sgpn-seed1 data/synth-default/.ksgn-cache/o160r26-<key>
//! ```

use ksgn_model::batch::SceneBatch;
use ksgn_model::ModelConfig;
use ksgn_pointcloud::cache::PreparedDataset;
use ksgn_run::{load_model, Expect, LoadedModel};
use ksgn_vocab::formats::Split;
use std::collections::HashMap;
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

/// The pairs of one split with exactly one of `left`/`right`.
struct Pairs {
    /// The union PointNet's output, then the edge features after each TripletGCN layer.
    stages: Vec<Tensor>,
    logits: Tensor,
    /// 1 = left.
    left: Tensor,
}

fn pairs(loaded: &LoadedModel, data: &PreparedDataset, split: Split, k: [usize; 2]) -> Result<Pairs, String> {
    let encoded = loaded.model.encoded().ok_or("a model with PointNet encoders")?;
    let ModelConfig::Sgpn(cfg) = &loaded.config.model else { return Err("an SGPN run".into()) };
    let vars = loaded.vs.variables();
    let (mut stages, mut logits, mut label) = (Vec::<Vec<Tensor>>::new(), Vec::new(), Vec::new());
    let _guard = tch::no_grad_guard();
    for s in data.load_split(split).map_err(|e| e.to_string())? {
        let r = s.n_predicates;
        let rows: Vec<(i64, f32)> = (0..s.n_edges())
            .filter_map(|e| {
                let (l, rt) = (s.predicate_targets[e * r + k[0]] > 0.5, s.predicate_targets[e * r + k[1]] > 0.5);
                (l != rt).then_some((e as i64, if l { 1.0 } else { 0.0 }))
            })
            .collect();
        if rows.is_empty() {
            continue;
        }
        let batch = SceneBatch::from_sample(&s, Device::Cpu);
        let idx = Tensor::from_slice(&rows.iter().map(|r| r.0).collect::<Vec<_>>());
        let edges = encoded.encode_edges(&batch.union_points);
        let objects = encoded.encode_objects(&batch.object_points);
        let mut here = vec![edges.shallow_clone()];
        here.extend(triplet_layers(&vars, cfg.gcn_layers, cfg.gcn_hidden, cfg.edge_dim, objects, edges, &batch.edge_index));
        stages.resize_with(here.len(), Vec::new);
        for (all, t) in stages.iter_mut().zip(here) {
            all.push(t.index_select(0, &idx));
        }
        logits.push(loaded.model.forward_t(&batch, false).predicate_logits.index_select(0, &idx));
        label.extend(rows.iter().map(|r| r.1));
    }
    Ok(Pairs {
        stages: stages.iter().map(|s| Tensor::cat(s, 0)).collect(),
        logits: Tensor::cat(&logits, 0),
        left: Tensor::from_slice(&label),
    })
}

/// The edge output of each TripletGCN layer (`gcn.<l>.nn1.<k>`, `gcn.<l>.nn2.<k>`): t =
/// nn1([x_object, f, x_subject]) split into (a, f', b); nodes x + nn2(Σ at the object of a + b);
/// ReLU on both between layers.
fn triplet_layers(
    vars: &HashMap<String, Tensor>,
    layers: usize,
    dh: i64,
    de: i64,
    objects: Tensor,
    edges: Tensor,
    edge_index: &Tensor,
) -> Vec<Tensor> {
    let lin = |name: String, x: &Tensor| x.linear(&vars[&format!("{name}.weight")], Some(&vars[&format!("{name}.bias")]));
    let (subj, obj) = (edge_index.get(0), edge_index.get(1));
    let (mut x, mut f) = (objects, edges);
    let mut out = Vec::new();
    for l in 0..layers {
        let input = Tensor::cat(&[x.index_select(0, &obj), f.shallow_clone(), x.index_select(0, &subj)], 1);
        let t = lin(format!("gcn.{l}.nn1.1"), &lin(format!("gcn.{l}.nn1.0"), &input).relu()).relu();
        let parts = t.split_with_sizes([dh, de, dh], 1);
        let agg = Tensor::zeros([x.size()[0], dh], (x.kind(), x.device())).index_add(0, &obj, &(&parts[0] + &parts[2]));
        let x2 = &x + lin(format!("gcn.{l}.nn2.1"), &lin(format!("gcn.{l}.nn2.0"), &agg).relu());
        out.push(parts[1].shallow_clone());
        (x, f) = if l + 1 < layers { (x2.relu(), parts[1].relu()) } else { (x2, parts[1].shallow_clone()) };
    }
    out
}

/// ROC AUC of `score` for the positives of `label` (ties count one half).
fn auc(score: &Tensor, label: &Tensor) -> f64 {
    let s: Vec<f32> = score.reshape([-1]).try_into().unwrap();
    let l: Vec<f32> = label.try_into().unwrap();
    let (pos, neg): (Vec<_>, Vec<_>) = s.iter().zip(&l).partition(|(_, &y)| y > 0.5);
    let mut wins = 0.0;
    for (p, _) in &pos {
        for (n, _) in &neg {
            wins += if p > n { 1.0 } else if p == n { 0.5 } else { 0.0 };
        }
    }
    wins / (pos.len() * neg.len()) as f64
}

/// Logistic regression on `train` features standardised by the training statistics; test AUC.
fn linear_probe(train: &Tensor, y: &Tensor, test: &Tensor, y_test: &Tensor) -> f64 {
    tch::manual_seed(1);
    let (mean, std) = (train.mean_dim(0, true, Kind::Float), train.std_dim(0, true, true) + 1e-6);
    let (x, xt) = ((train - &mean) / &std, (test - &mean) / &std);
    let vs = nn::VarStore::new(Device::Cpu);
    let lin = nn::linear(vs.root(), x.size()[1], 1, Default::default());
    let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
    for _ in 0..500 {
        let score = lin.forward(&x).squeeze_dim(1);
        opt.backward_step(&score.binary_cross_entropy_with_logits::<Tensor>(y, None, None, tch::Reduction::Mean));
    }
    auc(&tch::no_grad(|| lin.forward(&xt)), y_test)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(run), Some(cache)) = (args.get(1), args.get(2)) else {
        return Err("usage: edge_direction RUN_DIR CACHE_DIR".into());
    };
    tch::set_num_threads(2);
    let loaded = load_model(std::path::Path::new(run), &Expect::default(), Device::Cpu)?;
    let labels = loaded.setting.labels();
    let find = |name: &str| (0..labels.n_predicates()).find(|&k| labels.predicate_name(k) == name).unwrap();
    let k = [find("left"), find("right")];
    let data = PreparedDataset::open(std::path::Path::new(cache))?;
    let (train, test) = (pairs(&loaded, &data, Split::Train, k)?, pairs(&loaded, &data, Split::Test, k)?);
    println!("# left against right in {run}\n");
    println!("{} training pairs, {} test pairs (`{cache}`).\n", train.left.size()[0], test.left.size()[0]);
    println!("| read-out | test AUC |\n|---|---:|");
    let own = |p: &Pairs| p.logits.select(1, k[0] as i64) - p.logits.select(1, k[1] as i64);
    println!("| the model's scores (left − right logit) | {:.3} |", auc(&own(&test), &test.left));
    println!("| the same on the training pairs | {:.3} |", auc(&own(&train), &train.left));
    for (l, (tr, te)) in train.stages.iter().zip(&test.stages).enumerate() {
        let what = if l == 0 { "the union encodings".to_string() } else { format!("the edge features after TripletGCN layer {l}") };
        println!("| linear read-out of {what} | {:.3} |", linear_probe(tr, &train.left, te, &test.left));
    }
    println!("| linear read-out of the predicate logits | {:.3} |", linear_probe(&train.logits, &train.left, &test.logits, &test.left));
    Ok(())
}
