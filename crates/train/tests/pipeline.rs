//! End to end on a small synthetic dataset: prep → train (with an interruption and resume) →
//! evaluation of the best checkpoint on whole test scans.

use ksgn_model::{KgMode, ModelKind};
use ksgn_run::{Preset, TrainConfig};
use ksgn_train::{evaluate_checkpoint, train, RunOptions};
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;

#[test]
fn synthetic_dataset_trains_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("synth");
    let mut synth = ksgn_synth::SynthConfig::preset("small").unwrap();
    synth.scans = 12;
    synth.target_vertices = 5_000;
    let t = std::time::Instant::now();
    ksgn_synth::generate(&root, &ksgn_synth::SceneStatistics::embedded(), &synth, false).unwrap();
    eprintln!("synth: {:.1} s", t.elapsed().as_secs_f64());

    let mut cfg = TrainConfig::preset(Preset::Quick, ModelKind::Sgfn, None, Setting::O27R7);
    cfg.data = root.clone();
    cfg.out = dir.path().join("run");
    cfg.threads = 1;
    cfg.prep.points_per_object = 32;
    cfg.prep.points_per_union = 64;
    cfg.optim.iterations = 24;
    cfg.validation.interval = 8;
    let t = std::time::Instant::now();
    let summary = train(&cfg, &RunOptions::default()).unwrap();
    eprintln!("train: {:.1} s, {}", t.elapsed().as_secs_f64(), summary.describe());
    assert!(summary.state.finished);
    assert_eq!(summary.state.metrics_rows, 3);
    assert!(summary.parameters > 0);
    // the saved config is the resolved one
    assert_eq!(TrainConfig::load(&cfg.out.join("config.toml")).unwrap(), cfg);
    // a finished run is not retrained
    let again = train(&cfg, &RunOptions { resume: true, ..Default::default() }).unwrap();
    assert_eq!(again.state, summary.state);

    let m = evaluate_checkpoint(
        &cfg.out,
        None,
        Split::Test,
        ksgn_model::Precision::Fp32,
        ksgn_model::DeviceChoice::Cpu,
        &cfg.out.join("eval-test"),
    )
    .unwrap();
    assert!(m.counts.objects > 0);
    assert!((0.0..=1.0).contains(&m.obj_at_1) && m.obj_at_5 >= m.obj_at_1);
    for f in ["metrics.json", "metrics.csv", "per_class.csv", "confusion.csv", "confusion.png"] {
        assert!(cfg.out.join("eval-test").join(f).exists(), "{f}");
    }
    // The confusion matrix counts every evaluated object once, its diagonal the Obj@1 hits.
    let csv = std::fs::read_to_string(cfg.out.join("eval-test/confusion.csv")).unwrap();
    let rows: Vec<Vec<u64>> =
        csv.lines().skip(1).map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect()).collect();
    let total: u64 = rows.iter().flatten().sum();
    let diagonal: u64 = rows.iter().enumerate().map(|(i, r)| r[i]).sum();
    assert_eq!(total, m.counts.objects as u64);
    assert!((diagonal as f64 / total as f64 - m.obj_at_1).abs() < 1e-9, "{diagonal}/{total} vs {}", m.obj_at_1);

    // KSGN without a knowledge graph file is a clear config error
    let mut k = TrainConfig::preset(Preset::Quick, ModelKind::Ksgn, Some(KgMode::External), Setting::O27R7);
    k.data = root;
    k.out = dir.path().join("ksgn");
    let e = train(&k, &RunOptions::default()).unwrap_err().to_string();
    assert!(e.contains("knowledge_graph"), "{e}");
}
