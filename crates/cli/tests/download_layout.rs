//! A dataset laid out as the real downloads unpack (3RScan and 3DSSG in separate folders) goes
//! through the README's real-data commands: `check-data`, `prep --scans --annotations --cache`,
//! `train` on the prepared cache, `eval --split val` and `predict` on a scan folder. A broken
//! download is refused by `check-data` with the scan and the missing file.

mod common;
use common::*;
use std::path::Path;

/// `ksgn synth` writes one root; this moves its files to where the downloads put them:
/// `3RScan/<scan>/…` and `3RScan/3RScan.json` (splits by scene type), `3DSSG/relationships.json`,
/// `objects.json`, `classes.txt`, `relationships.txt` (the full release has no split lists).
fn download_layout(root: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let one = root.join("synth");
    synth_dataset(&one, 8, 11);
    let (scans, annotations) = (root.join("3RScan"), root.join("3DSSG"));
    std::fs::create_dir_all(&annotations).unwrap();
    for f in ["relationships.json", "objects.json", "classes.txt", "relationships.txt"] {
        std::fs::rename(one.join(f), annotations.join(f)).unwrap();
    }
    for f in ["train_scans.txt", "validation_scans.txt", "test_scans.txt"] {
        std::fs::remove_file(one.join(f)).unwrap();
    }
    std::fs::rename(&one, &scans).unwrap();
    (scans, annotations)
}

#[test]
fn download_layout_goes_through_the_readme_commands() {
    let t = tempfile::tempdir().unwrap();
    let (scans, annotations) = download_layout(t.path());
    let json = t.path().join("check.json");
    let r = ksgn_ok(&[&"check-data", &"--scans", &scans, &"--annotations", &annotations, &"--json", &json]);
    let check: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let per_scan = check["scans"].as_array().unwrap();
    assert_eq!(per_scan.len(), 8, "one entry per listed scan");
    assert!(per_scan.iter().all(|s| s["files"] == true && s["relationships"].as_u64().unwrap() > 0), "{per_scan:?}");
    assert!(
        r.stdout.contains("ok: every listed scan") && r.stdout.contains("published 3DSSG split has 1178"),
        "{}",
        r.describe()
    );
    assert!(r.stdout.contains(&scans.join("3RScan.json").display().to_string()), "{}", r.describe());

    let cache = t.path().join("cache");
    let r = ksgn_ok(&[&"prep", &"--scans", &scans, &"--annotations", &annotations, &"--cache", &cache, &"--quiet"]);
    let prepared = r.stdout.lines().find_map(|l| l.strip_prefix("cache: ")).expect("prep names its cache").to_string();
    assert!(Path::new(&prepared).starts_with(&cache) && !scans.join(".ksgn-cache").exists(), "{}", r.describe());

    let run = t.path().join("run");
    ksgn_ok(&[
        &"train",
        &"--model",
        &"sgpn",
        &"--preset",
        &"quick",
        &"--data",
        &prepared,
        &"--iterations",
        &"3",
        &"--threads",
        &"1",
        &"--out",
        &run,
        &"--quiet",
    ]);
    let r = ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--split", &"val"]);
    assert!(r.stdout.contains("re ") && run.join("eval-validation/metrics.json").exists(), "{}", r.describe());
    let scan = std::fs::read_dir(&scans).unwrap().flatten().map(|e| e.path()).find(|p| p.is_dir()).unwrap();
    let pred = t.path().join("pred");
    ksgn_ok(&[&"predict", &"--checkpoint", &run, &"--scan", &scan, &"--out", &pred, &"--quiet"]);
    assert!(pred.join("scene_graph.json").exists());

    // A scan that lost its semseg file, and annotations that are not where they are said to be.
    let victim = scan.file_name().unwrap().to_string_lossy().into_owned();
    std::fs::remove_file(scan.join("semseg.v2.json")).unwrap();
    let r = ksgn(&[&"check-data", &"--scans", &scans, &"--annotations", &annotations]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stdout.contains("without semseg.v2.json") && r.stdout.contains(&victim), "{}", r.describe());
    let r = ksgn(&[&"check-data", &"--scans", &scans]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stdout.contains("no relationships.json"), "{}", r.describe());
}

/// `ksgn train --scans --annotations --cache` prepares the download with the run's own prep
/// settings (a second run finds that cache), `--validation-interval` sets the validations, and
/// a plain `--resume` of the finished run says how to extend it.
#[test]
fn train_prepares_the_download_roots_itself() {
    let t = tempfile::tempdir().unwrap();
    let (scans, annotations) = download_layout(t.path());
    let cache = t.path().join("cache");
    let run = t.path().join("run");
    let train = |out: &Path, extra: &[&dyn AsRef<std::ffi::OsStr>]| {
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![
            &"train",
            &"--model",
            &"sgpn",
            &"--scans",
            &scans,
            &"--annotations",
            &annotations,
            &"--cache",
            &cache,
            &"--threads",
            &"1",
            &"--iterations",
            &"4",
            &"--validation-interval",
            &"2",
            &"--out",
            &out,
        ];
        args.extend_from_slice(extra);
        ksgn_ok(&args)
    };
    let r = train(&run, &[&"--progress-lines"]);
    assert!(r.stderr.contains("[train] samples prepared: "), "{}", r.describe());
    let cfg = ksgn_run::TrainConfig::load(&run.join("config.toml")).unwrap();
    assert!(cfg.data.starts_with(&cache), "the run names its cache: {}", cfg.data.display());
    let ds = ksgn_pointcloud::cache::PreparedDataset::open(&cfg.data).unwrap();
    assert_eq!(ds.config, cfg.prep.prep_config(cfg.setting), "the cache has the run's prep settings");
    let (_, rows) = ksgn_run::metrics_log::read_metrics_csv(&run.join("metrics.csv")).unwrap();
    assert_eq!(rows.iter().map(|r| r[0] as u64).collect::<Vec<_>>(), [2, 4], "validations at 2 and 4");
    assert_eq!(cfg.validation.interval, 2);
    let r = train(&t.path().join("run2"), &[&"--progress-lines"]);
    assert!(r.stderr.contains("[train] samples found: "), "{}", r.describe());

    let r = ksgn_ok(&[&"train", &"--resume", &"--out", &run, &"--quiet"]);
    let hint = format!("`ksgn train --resume --extend --out {} --iterations 8`", run.display());
    assert!(r.stderr.contains("had already finished its 4 iterations") && r.stderr.contains(&hint), "{}", r.describe());
    let r = ksgn(&[&"train", &"--annotations", &annotations, &"--out", &run]);
    assert_eq!(r.code, Some(2), "--annotations without --scans: {}", r.describe());
}

/// A refused resume states the run's value, the requested one and the one command that does
/// what was most likely meant.
#[test]
fn refused_resumes_state_both_values_and_the_command() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 5);
    let (cfg, run) = (t.path().join("sgpn.toml"), t.path().join("run"));
    tiny_config(&cfg, &data, &run, 4, 2);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let refused = |extra: &[&dyn AsRef<std::ffi::OsStr>]| {
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"train", &"--resume", &"--out", &run, &"--quiet"];
        args.extend_from_slice(extra);
        let r = ksgn(&args);
        assert_eq!(r.code, Some(2), "{}", r.describe());
        r.stderr
    };
    let dir = run.display();
    // Fewer iterations than the run's 4: most likely meant as iterations to add.
    let e = refused(&[&"--iterations", &"3"]);
    assert!(e.contains("budget (optim.iterations) is 4 iterations (4 trained, finished) and 3 were requested"), "{e}");
    assert!(e.contains(&format!("`ksgn train --resume --extend --out {dir} --iterations 7`")), "{e}");
    assert!(!e.contains("differs from the run's saved"), "{e}");
    let e = refused(&[&"--extend", &"--iterations", &"3"]);
    assert!(e.contains("is 4 iterations") && e.contains("3 were requested") && e.contains("never shrink"), "{e}");
    // More iterations without --extend.
    let e = refused(&[&"--iterations", &"6"]);
    assert!(e.contains("is 4 iterations") && e.contains("6 were requested"), "{e}");
    assert!(e.contains(&format!("`ksgn train --resume --extend --out {dir} --iterations 6`")), "{e}");
    // Another seed is another run.
    let e = refused(&[&"--seed", &"9"]);
    assert!(e.contains("the run's seed is 1 and 9 was requested"), "{e}");
    assert!(
        e.contains(&format!(
            "`ksgn train --config {} --seed 9 --out <new run directory>`",
            run.join("config.toml").display()
        )),
        "{e}"
    );
}
