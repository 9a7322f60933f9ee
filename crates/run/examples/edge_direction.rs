//! Where a trained SGPN loses the direction of a viewpoint pair: whether `left` can be told from
//! `right` by its own scores, and by a linear read-out of its union encodings, of its edge
//! features after each TripletGCN layer and of its predicate logits. Each figure is the ROC AUC
//! on the test split's pairs that carry exactly one of the two predicates; a read-out is a
//! logistic regression fitted on the training split's pairs (standardised features, full-batch
//! Adam, 500 steps). The edge features are `Sgpn::message_passing`'s, the forward's own.
//!
//! Prints a Markdown report (`scripts/sgpn-direction.sh` writes it for the study's runs):
//!
//! ```sh
//! cargo run --release -p ksgn-run --example edge_direction -- \
//!     results/runs/o160r26/sgpn-seed1 data/synth-default/.ksgn-cache/o160r26-<key>
//! ```

use ksgn_model::batch::SceneBatch;
use ksgn_model::sgpn::Sgpn;
use ksgn_model::{EncodedForward, ModelConfig, SceneGraphModel};
use ksgn_pointcloud::cache::PreparedDataset;
use ksgn_run::checkpoint::load_weights;
use ksgn_run::{model_checkpoint, run_identity, TrainConfig, CONFIG_FILE};
use ksgn_vocab::formats::Split;
use std::path::Path;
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

fn pairs(sgpn: &Sgpn, data: &PreparedDataset, split: Split, k: [usize; 2]) -> Result<Pairs, String> {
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
        let edges = sgpn.encode_edges(&batch.union_points);
        let objects = sgpn.encode_objects(&batch.object_points);
        let mut here = vec![edges.shallow_clone()];
        here.extend(sgpn.message_passing(&objects, &edges, &batch.edge_index).into_iter().map(|(_, f)| f));
        stages.resize_with(here.len(), Vec::new);
        for (all, t) in stages.iter_mut().zip(here) {
            all.push(t.index_select(0, &idx));
        }
        logits.push(sgpn.forward_t(&batch, false).predicate_logits.index_select(0, &idx));
        label.extend(rows.iter().map(|r| r.1));
    }
    Ok(Pairs {
        stages: stages.iter().map(|s| Tensor::cat(s, 0)).collect(),
        logits: Tensor::cat(&logits, 0),
        left: Tensor::from_slice(&label),
    })
}

/// The run's SGPN with its best (else last) checkpoint's weights, checked against the run.
fn load_sgpn(run: &Path) -> Result<(Sgpn, nn::VarStore, TrainConfig), Box<dyn std::error::Error>> {
    let cfg = TrainConfig::load(&run.join(CONFIG_FILE))?;
    let ModelConfig::Sgpn(model) = &cfg.model else { return Err(format!("{}: not an SGPN run", run.display()).into()) };
    let labels = cfg.setting.labels();
    let channels = cfg.prep.prep_config(cfg.setting).channels() as i64;
    let mut vs = nn::VarStore::new(Device::Cpu);
    let sgpn = Sgpn::new(&vs.root(), model, labels.n_classes() as i64, labels.n_predicates() as i64, channels);
    load_weights(&model_checkpoint(run)?, &mut vs, Some(&run_identity(&cfg, run)?))?;
    Ok((sgpn, vs, cfg))
}

/// ROC AUC of `score` for the positives of `label` (ties count one half).
fn auc(score: &Tensor, label: &Tensor) -> f64 {
    let s: Vec<f32> = score.reshape([-1]).try_into().unwrap();
    let l: Vec<f32> = label.try_into().unwrap();
    let (pos, neg): (Vec<_>, Vec<_>) = s.iter().zip(&l).partition(|(_, &y)| y > 0.5);
    let mut wins = 0.0;
    for (p, _) in &pos {
        for (n, _) in &neg {
            wins += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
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
    let (sgpn, _weights, cfg) = load_sgpn(Path::new(run))?;
    let labels = cfg.setting.labels();
    let find = |name: &str| (0..labels.n_predicates()).find(|&k| labels.predicate_name(k) == name).unwrap();
    let k = [find("left"), find("right")];
    let data = PreparedDataset::open(Path::new(cache))?;
    let (train, test) = (pairs(&sgpn, &data, Split::Train, k)?, pairs(&sgpn, &data, Split::Test, k)?);
    println!("# left against right in {run}\n");
    println!("{} training pairs, {} test pairs (`{cache}`).\n", train.left.size()[0], test.left.size()[0]);
    println!("| read-out | test AUC |\n|---|---:|");
    let own = |p: &Pairs| p.logits.select(1, k[0] as i64) - p.logits.select(1, k[1] as i64);
    println!("| the model's scores (left − right logit) | {:.3} |", auc(&own(&test), &test.left));
    println!("| the same on the training pairs | {:.3} |", auc(&own(&train), &train.left));
    for (l, (tr, te)) in train.stages.iter().zip(&test.stages).enumerate() {
        let what = if l == 0 {
            "the union encodings".to_string()
        } else {
            format!("the edge features after TripletGCN layer {l}")
        };
        println!("| linear read-out of {what} | {:.3} |", linear_probe(tr, &train.left, te, &test.left));
    }
    println!(
        "| linear read-out of the predicate logits | {:.3} |",
        linear_probe(&train.logits, &train.left, &test.logits, &test.left)
    );
    Ok(())
}
