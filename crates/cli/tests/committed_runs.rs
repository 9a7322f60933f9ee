//! The committed study ships the best checkpoint of seed 1 of every Table II run, so that a fresh
//! clone predicts without training: each of them loads and predicts a scene graph of a
//! generated scan, and a seed-1 Table II run without one is noticed.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// Seed 1 of the Table II runs (the ablation rows' runs ship no checkpoint).
fn seed_one_runs() -> Vec<PathBuf> {
    let runs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs");
    let table_ii: Vec<String> = ksgn_study::study_runs(false).iter().map(|r| format!("{}-seed1", r.name)).collect();
    let mut found = Vec::new();
    for setting in std::fs::read_dir(&runs).unwrap() {
        for run in std::fs::read_dir(setting.unwrap().path()).unwrap() {
            let run = run.unwrap().path();
            if table_ii.iter().any(|n| run.file_name().unwrap().to_string_lossy() == n.as_str()) {
                found.push(run);
            }
        }
    }
    found.sort();
    found
}

#[test]
fn committed_checkpoints_predict_without_training() {
    let runs = seed_one_runs();
    assert_eq!(runs.len(), 8, "4 Table II models × 2 settings: {runs:?}");
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 1, 5);
    let scan = std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().path()).find(|p| p.is_dir()).unwrap();
    for run in &runs {
        assert!(run.join("checkpoints/best.json").exists(), "{}: no committed best checkpoint", run.display());
        let out = t.path().join(run.file_name().unwrap());
        let r = predict(run, &scan, &out, &[]);
        assert_eq!(r.code, Some(0), "{}: {}", run.display(), r.describe());
        let graph: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("scene_graph.json")).unwrap()).unwrap();
        assert!(graph["objects"].as_array().is_some_and(|o| !o.is_empty()), "{}: {graph}", run.display());
    }
}
