//! Steps of everyday use that used to give silently wrong results or trip a user: a prep cache
//! of other settings than the run's, an evaluation split without annotations, statistics counted
//! over every split, runs opened from another directory, knowledge-graph file names, and the
//! synthetic generator's progress in a log.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// A tiny dataset prepared once with `ksgn prep`'s defaults (128 / 256 points): (root, cache).
fn prepared() -> &'static (PathBuf, PathBuf) {
    static DATA: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    DATA.get_or_init(|| {
        let t = tempfile::tempdir().unwrap().keep();
        let data = t.join("data");
        synth_dataset(&data, 8, 7);
        let r = ksgn_ok(&[&"prep", &"--data", &data, &"--quiet"]);
        let cache = r.stdout.lines().find_map(|l| l.strip_prefix("cache: ")).expect("prep names its cache").into();
        (data, cache)
    })
}

fn train_sgpn(data: &Path, out: &Path, extra: &[&str]) -> Run {
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> =
        vec![&"train", &"--model", &"sgpn", &"--data", &data, &"--out", &out, &"--iterations", &"2", &"--quiet"];
    args.extend(extra.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>));
    ksgn(&args)
}

/// A `paper` run on a cache prepared with the quick defaults is refused before anything is
/// written, naming both values and the `ksgn prep` flags of a matching cache; a matching run
/// trains and its config states the cache's values.
#[test]
fn train_refuses_a_prep_cache_of_other_settings() {
    let (_, cache) = prepared();
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("paper");
    let r = train_sgpn(cache, &out, &["--preset", "paper"]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    for want in [
        "points per object: the cache has 128, the run's config 256",
        "points per union: the cache has 256, the run's config 512",
        "--points 256 --union-points 512",
    ] {
        assert!(r.stderr.contains(want), "«{want}» missing:\n{}", r.describe());
    }
    assert!(!out.join("config.toml").exists(), "a refused run wrote its config");
    let quick = t.path().join("quick");
    let r = train_sgpn(cache, &quick, &[]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let saved = std::fs::read_to_string(quick.join("config.toml")).unwrap();
    assert!(saved.contains("points_per_object = 128") && saved.contains("points_per_union = 256"), "{saved}");
}

/// Drops the relationships of the test split's scans from `relationships.json` (3DSSG publishes
/// none for its test scans).
fn without_test_annotations(root: &Path) {
    let test: Vec<String> =
        std::fs::read_to_string(root.join("test_scans.txt")).unwrap().lines().map(str::to_string).collect();
    assert!(!test.is_empty());
    let path = root.join("relationships.json");
    let mut rel: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    for scan in rel["scans"].as_array_mut().unwrap() {
        if test.iter().any(|t| scan["scan"] == t.as_str()) {
            scan["relationships"] = serde_json::json!([]);
        }
    }
    std::fs::write(&path, serde_json::to_vec(&rel).unwrap()).unwrap();
}

/// `ksgn eval` on a split without annotated relationships (the default `test` of a real 3DSSG
/// download) is an error naming the annotated splits and `--split val`, not NaN metrics.
#[test]
fn eval_refuses_a_split_without_annotations() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 8, 7);
    without_test_annotations(&data);
    let run = t.path().join("run");
    let r = train_sgpn(&data, &run, &[]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let r = ksgn(&[&"eval", &"--checkpoint", &run]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    for want in ["split test", "no annotated relationships", "train, validation", "--split val"] {
        assert!(r.stderr.contains(want), "«{want}» missing:\n{}", r.describe());
    }
    assert!(!r.stdout.contains("NaN"), "{}", r.describe());
    let r = ksgn(&[&"eval", &"--checkpoint", &run, &"--split", &"val"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
}

/// `ksgn kg --variant stats` counts the training split's scans only (named by the split lists
/// beside the file, or of `--scans`), and its manifest says so.
#[test]
fn stats_graph_counts_the_training_split_only() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("3DSSG");
    for scan in ["s1", "s2"] {
        std::fs::create_dir_all(root.join(scan)).unwrap();
    }
    std::fs::write(root.join("train_scans.txt"), "s1\n").unwrap();
    std::fs::write(root.join("validation_scans.txt"), "s2\n").unwrap();
    let rel = root.join("relationships.json");
    std::fs::write(
        &rel,
        r#"{"scans": [
            {"scan": "s1", "objects": {"1": "floor", "2": "chair"}, "relationships": [[2, 1, 15, "standing on"]]},
            {"scan": "s2", "objects": {"1": "floor", "3": "table"}, "relationships": [[3, 1, 15, "standing on"]]}]}"#,
    )
    .unwrap();
    let out = t.path().join("kg");
    ksgn_ok(&[&"kg", &"--variant", &"stats", &"--stats-relationships", &rel, &"--out", &out, &"--quiet"]);
    let saved = ksgn_kg_build::KnowledgeGraph::load(&out.join("o160r26-stats.safetensors")).unwrap();
    let train = std::collections::HashSet::from(["s1".to_string()]);
    let sources = ksgn_kg_build::KgSources::default();
    let (only_train, _) =
        ksgn_kg_build::build_stats_with(ksgn_vocab::Setting::O160R26, &rel, Some(&train), &sources).unwrap();
    assert_eq!(saved, only_train);
    assert_ne!(saved, ksgn_kg_build::build_stats(ksgn_vocab::Setting::O160R26, &rel).unwrap());
    let manifest = std::fs::read_to_string(out.join("manifest_o160r26_stats.json")).unwrap();
    assert!(manifest.contains("training split only (1 scans listed)"), "{manifest}");
    assert!(manifest.contains("1 sub-graphs"), "the scans counted: {manifest}");

    // The same file elsewhere: its split lists come from --scans; without them it is refused.
    let lone = t.path().join("lone.json");
    std::fs::copy(&rel, &lone).unwrap();
    let r = ksgn(&[
        &"kg",
        &"--variant",
        &"stats",
        &"--stats-relationships",
        &lone,
        &"--out",
        &t.path().join("x"),
        &"--quiet",
    ]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("--scans"), "{}", r.describe());
    let other = t.path().join("kg2");
    ksgn_ok(&[
        &"kg",
        &"--variant",
        &"stats",
        &"--stats-relationships",
        &lone,
        &"--scans",
        &root,
        &"--out",
        &other,
        &"--quiet",
    ]);
    assert_eq!(ksgn_kg_build::KnowledgeGraph::load(&other.join("o160r26-stats.safetensors")).unwrap(), only_train);
}

/// The committed run `results/runs/o160r26/sgfn-seed1` (its config names the dataset relative
/// to the repository) evaluates from any working directory: copied with a repository layout
/// around it, the path resolves from where the run was created; a missing one is named with where
/// it was looked for and `--data`.
#[test]
fn committed_run_evaluates_from_another_directory() {
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs/o160r26/sgfn-seed1");
    let cfg = std::fs::read_to_string(committed.join("config.toml")).unwrap();
    let data_line = cfg.lines().find(|l| l.starts_with("data = ")).unwrap();
    let named = data_line.trim_start_matches("data = ").trim_matches('"');
    assert!(named.starts_with("data/synth-default/.ksgn-cache/"), "{data_line}");

    let t = tempfile::tempdir().unwrap();
    let repo = t.path().join("repo");
    let run = repo.join("results/runs/o160r26/sgfn-seed1");
    copy_dir(&committed, &run);
    let elsewhere = t.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let eval = |extra: &[&str]| {
        let mut c = ksgn_command(&[&"eval", &"--checkpoint", &run, &"--split", &"val"]);
        c.args(extra).current_dir(&elsewhere);
        output_of(&mut c)
    };
    let r = eval(&[]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    let expected = repo.join(named);
    for want in [format!("data {named} does not exist"), expected.display().to_string(), "--data".into()] {
        assert!(r.stderr.contains(&want), "«{want}» missing:\n{}", r.describe());
    }
    // The dataset where the config says, relative to the repository.
    let (_, cache) = prepared();
    std::fs::create_dir_all(repo.join(named).parent().unwrap()).unwrap();
    std::os::unix::fs::symlink(cache, repo.join(named)).unwrap();
    let r = eval(&[]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert!(run.join("eval-validation/metrics.json").exists());
}

/// A run trained into an absolute `--out` with relative `--data` and `--knowledge-graph` (the
/// user's working directory) stores them so that `ksgn eval` finds them from anywhere; so does a
/// run with a relative `--out`. A relative `--knowledge-graph` is the user's, not under `--out`.
#[test]
fn new_runs_evaluate_from_another_directory() {
    let (data, _) = prepared();
    let t = tempfile::tempdir().unwrap();
    let (work, elsewhere) = (t.path().join("work"), t.path().join("elsewhere"));
    std::fs::create_dir_all(work.join("kg")).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    copy_dir(data, &work.join("data"));
    let rel = work.join("data/relationships.json");
    let mut c =
        ksgn_command(&[&"kg", &"--variant", &"stats", &"--stats-relationships", &rel, &"--out", &"kg", &"--quiet"]);
    let r = output_of(c.current_dir(&work));
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let help = ksgn_ok(&[&"train", &"--help"]).stdout;
    assert!(help.contains("kg/o160r26-external.safetensors"), "the help names the file `ksgn kg` writes:\n{help}");
    let train = |out: &Path, kg: &str| {
        let mut c = ksgn_command(&[
            &"train",
            &"--model",
            &"ksgn",
            &"--kg",
            &"stats",
            &"--knowledge-graph",
            &kg,
            &"--data",
            &"data",
            &"--out",
            &out,
            &"--iterations",
            &"2",
            &"--quiet",
        ]);
        output_of(c.current_dir(&work))
    };
    let r = train(&t.path().join("abs-run"), "kg/absent.safetensors");
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains(&format!("the working directory {}", work.display())), "{}", r.describe());
    assert!(!r.stderr.contains("config.toml"), "{}", r.describe());
    for out in [t.path().join("abs-run"), PathBuf::from("runs/rel-run")] {
        let r = train(&out, "kg/o160r26-stats.safetensors");
        assert_eq!(r.code, Some(0), "{}", r.describe());
        let run = if out.is_absolute() { out.clone() } else { work.join(&out) };
        let mut c = ksgn_command(&[&"eval", &"--checkpoint", &run, &"--split", &"val"]);
        let r = output_of(c.current_dir(&elsewhere));
        assert_eq!(r.code, Some(0), "{}: {}", out.display(), r.describe());
    }
}

/// `ksgn synth` in a log (stderr not a terminal) prints plain progress lines from the start.
#[test]
fn synth_progress_shows_in_a_log() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("d");
    let r = ksgn_ok(&[&"synth", &"--out", &out, &"--preset", &"small", &"--scans", &"3", &"--seed", &"1"]);
    assert!(r.stderr.contains("synth: 0/3 scans into") && r.stderr.contains("synth: 3/3 scans ("), "{}", r.describe());
}
