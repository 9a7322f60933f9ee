//! The committed study ships the best checkpoint of seed 1 of every Table II run, so that a fresh
//! clone predicts without training: each of them loads and predicts a scene graph of a
//! generated scan, and a seed-1 Table II run without one is noticed.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// Seed 1 of the Table II runs (the ablation rows' runs ship no checkpoint).
fn seed_one_runs() -> Vec<PathBuf> {
    let runs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs");
    let table_ii: Vec<String> =
        ksgn_study::study_runs(ksgn_study::Ablation::Off).iter().map(|r| format!("{}-seed1", r.name)).collect();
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

/// `ksgn plot` of the committed Table II runs (every seed) draws exactly the study's
/// convergence plots: the same rows, bands, titles and files as `results/plots/`.
#[test]
fn plot_of_the_committed_runs_is_the_studys_plots() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results");
    let table_ii: Vec<String> = ksgn_study::study_runs(ksgn_study::Ablation::Off).into_iter().map(|r| r.name).collect();
    let mut runs: Vec<PathBuf> = Vec::new();
    for setting in ["o160r26", "o27r7"] {
        for run in std::fs::read_dir(root.join("runs").join(setting)).unwrap() {
            let run = run.unwrap().path();
            let name = run.file_name().unwrap().to_string_lossy().into_owned();
            if table_ii.iter().any(|n| name.strip_prefix(n).is_some_and(|s| s.starts_with("-seed"))) {
                runs.push(run);
            }
        }
    }
    assert_eq!(runs.len(), 24, "4 Table II models × 2 settings × 3 seeds: {runs:?}");
    // The committed files of each run only, as a clone has them: a run trained here also keeps
    // its (ignored) train.jsonl, from which `ksgn plot` draws a finer loss curve.
    let t = tempfile::tempdir().unwrap();
    let runs: Vec<PathBuf> = runs
        .iter()
        .map(|run| {
            let copy = t.path().join(run.parent().unwrap().file_name().unwrap()).join(run.file_name().unwrap());
            std::fs::create_dir_all(&copy).unwrap();
            for file in ["config.toml", "metrics.csv"] {
                std::fs::copy(run.join(file), copy.join(file)).unwrap();
            }
            copy
        })
        .collect();
    let out = t.path().join("plots");
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"plot", &"--out", &out, &"--runs"];
    args.extend(runs.iter().map(|r| r as &dyn AsRef<std::ffi::OsStr>));
    let r = ksgn(&args);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    for setting in ["o160r26", "o27r7"] {
        for file in ["val-re.png", "val-re.svg", "train-loss.png", "train-loss.svg"] {
            let name = format!("{setting}-{file}");
            assert!(r.stdout.contains(&name), "{name} not listed: {}", r.describe());
            let ours = std::fs::read(out.join(&name)).unwrap();
            assert!(ours == std::fs::read(root.join("plots").join(&name)).unwrap(), "{name} differs from the study's");
        }
    }
}

/// `ksgn eval` says what it evaluated (checkpoint and iteration, split, the device `auto`
/// chose), prints counts as integers and lists its files: the 30 most confused classes legible
/// beside confusion.png and, for the KSGN internal run, the graph it learned (one heatmap per
/// adjacency type). `ksgn predict` names the same checkpoint and every file it wrote.
#[test]
fn eval_and_predict_of_the_internal_run_say_what_they_used() {
    let run = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs/o160r26/ksgn-deep-internal-seed1");
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 8, 5);
    let out = t.path().join("eval");
    let r = ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--data", &data, &"--out", &out, &"--device", &"auto"]);
    let checkpoint =
        std::fs::read_dir(run.join("checkpoints")).unwrap().flatten().map(|e| e.path()).find(|p| p.is_dir());
    let checkpoint = checkpoint.unwrap();
    let said = format!("checkpoint  {} (best validation checkpoint, iteration 5000)", checkpoint.display());
    assert!(r.stdout.contains(&said), "{said}\n{}", r.describe());
    assert!(r.stdout.contains("split       test (1 scans)"), "{}", r.describe());
    assert!(
        r.stdout.lines().any(|l| l.starts_with("device ") && l.ends_with("(chosen by --device auto)")),
        "{}",
        r.describe()
    );
    assert!(r.stdout.lines().any(|l| l.split_whitespace().eq(["count_scenes", "1"])), "{}", r.describe());
    let top = out.join("confusion-top30.png");
    assert!(top.is_file() && r.stdout.contains(&top.display().to_string()), "{}", r.describe());
    let learned: Vec<PathBuf> = std::fs::read_dir(out.join("learned-kg")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(learned.len(), 9, "one heatmap per adjacency type: {learned:?}");
    assert!(learned.iter().all(|p| r.stdout.contains(&p.display().to_string())), "{}", r.describe());

    let scan = std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().path()).find(|p| p.is_dir()).unwrap();
    let pred = t.path().join("pred");
    let r = predict(&run, &scan, &pred, &[]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert!(
        r.stderr.contains(&format!("checkpoint {} (iteration 5000), device cpu", checkpoint.display())),
        "{}",
        r.describe()
    );
    for f in [
        "scene_graph.json",
        "triplets.txt",
        "scene_graph.dot",
        "scene_graph.svg",
        "scene_graph.png",
        "scan_by_class.ply",
    ] {
        assert!(r.stderr.contains(&pred.join(f).display().to_string()), "{f} not listed: {}", r.describe());
    }
}
