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
