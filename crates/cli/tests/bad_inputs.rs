//! Runs the `ksgn` binary on every case of the bad-input corpus (`tests/bad-inputs/`, table in
//! its README.md): a rejected case must exit non-zero without a panic, name the file and a
//! position, and leave no output file behind; a tolerated case must be used and counted in the
//! summary. Each test collects all failing cases of its reader before failing, so one run lists
//! every broken case.

mod common;
use common::*;
use std::path::Path;

fn finish(failures: Vec<String>) {
    assert!(failures.is_empty(), "{} failing case(s):\n\n{}", failures.len(), failures.join("\n\n"));
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    files_under(dir).into_iter().map(|p| (p.clone(), std::fs::read(dir.join(&p)).unwrap())).collect()
}

/// A refused `--resume` must leave the run's files byte-identical (nothing written or
/// half-written), `config.toml` included.
fn unchanged(case: &str, dir: &Path, before: &[(std::path::PathBuf, Vec<u8>)], failures: &mut Vec<String>) {
    let after = snapshot(dir);
    let differs: Vec<_> = after.iter().filter(|f| !before.contains(f)).map(|(p, _)| p.clone()).collect();
    if !differs.is_empty() || after.len() != before.len() {
        failures.push(format!("{case}: files changed in {}: {differs:?}", dir.display()));
    }
}

/// A refused training run may have written its config and lock, but no checkpoint, metrics or
/// temporary file.
fn no_checkpoint(case: &str, run: &Path, failures: &mut Vec<String>) {
    let left: Vec<_> =
        files_under(run).into_iter().filter(|p| !(p.ends_with("config.toml") || p.ends_with(".lock"))).collect();
    if !left.is_empty() {
        failures.push(format!("{case}: output left in {}: {left:?}", run.display()));
    }
}

/// No file may be left in an output location after a rejected run.
fn no_output(case: &str, dir: &Path, failures: &mut Vec<String>) {
    let left = files_under(dir);
    if !left.is_empty() {
        failures.push(format!("{case}: partial output left in {}: {left:?}", dir.display()));
    }
}

/// `ksgn prep` on a one-scan dataset whose only scan (or root file) is broken.
fn prep_case(
    case: &str,
    ply: Option<&Path>,
    semseg: Option<&Path>,
    rels: Option<&Path>,
    file_name: &str,
    failures: &mut Vec<String>,
) {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    one_scan_dataset(&data, ply, semseg, rels);
    let cache = t.path().join("cache");
    let r = ksgn(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"]);
    if let Err(e) = assert_rejected(case, &r, file_name) {
        failures.push(e);
    }
    no_output(case, &cache, failures);
}

/// `ksgn prep` on a case that is a documented counted skip: exit 0, the summary line present.
fn prep_tolerated(case: &str, ply: Option<&Path>, rels: Option<&Path>, summary_line: &str, failures: &mut Vec<String>) {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    one_scan_dataset(&data, ply, None, rels);
    let cache = t.path().join("cache");
    let r = ksgn(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"]);
    if r.code != Some(0) || !r.stdout.contains(summary_line) {
        failures.push(format!("{case}: expected exit 0 and '{summary_line}' in the summary\n{}", r.describe()));
    }
}

#[test]
fn good_dataset_preps() {
    // The base every case breaks one thing of must itself be accepted, or the cases prove nothing.
    let t = tempfile::tempdir().unwrap();
    one_scan_dataset(&t.path().join("data"), None, None, None);
    let r = ksgn_ok(&[&"prep", &"--data", &t.path().join("data"), &"--cache", &t.path().join("cache"), &"--quiet"]);
    assert!(r.stdout.contains("train"), "{}", r.describe());
}

#[test]
fn ply_cases() {
    let mut failures = Vec::new();
    for case in [
        "count-too-large",
        "count-too-small",
        "count-huge",
        "unknown-property-type",
        "missing-property-z",
        "missing-instance-property",
        "truncated-binary",
        "non-numeric-ascii",
        "zero-vertices",
        "not-a-ply",
        "instance-not-integer",
    ] {
        let p = corpus(&format!("ply/{case}.ply"));
        prep_case(
            &format!("ply/{case} (prep)"),
            Some(&p),
            None,
            None,
            "labels.instances.annotated.v2.ply",
            &mut failures,
        );
    }
    prep_tolerated(
        "ply/nan-inf-coordinates",
        Some(&corpus("ply/nan-inf-coordinates.ply")),
        None,
        "non-finite vertices dropped: 2",
        &mut failures,
    );
    finish(failures);
}

#[test]
fn semseg_cases() {
    let mut failures = Vec::new();
    for case in ["malformed", "wrong-type", "missing-key", "duplicate-object-id"] {
        let p = corpus(&format!("semseg/{case}.json"));
        prep_case(&format!("semseg/{case}"), None, Some(&p), None, "semseg.v2.json", &mut failures);
    }
    finish(failures);
}

#[test]
fn relationships_cases() {
    let mut failures = Vec::new();
    for case in ["malformed", "wrong-type", "missing-key"] {
        let p = corpus(&format!("relationships/{case}.json"));
        prep_case(&format!("relationships/{case}"), None, None, Some(&p), "relationships.json", &mut failures);
    }
    // 3DSSG_subset lists a scan once per sub-graph: repeated entries are merged, repeats counted.
    prep_tolerated(
        "relationships/duplicate-scan",
        None,
        Some(&corpus("relationships/duplicate-scan.json")),
        "duplicate relationships: 1",
        &mut failures,
    );
    prep_tolerated(
        "relationships/missing-object",
        None,
        Some(&corpus("relationships/missing-object.json")),
        "relationships naming a missing object: 1",
        &mut failures,
    );
    prep_tolerated(
        "relationships/predicate-id-name-mismatch",
        None,
        Some(&corpus("relationships/predicate-id-name-mismatch.json")),
        "relationships whose id disagrees with the name: 1",
        &mut failures,
    );
    finish(failures);
}

/// Each relationship defect (a counted drop by default) is refused by `prep --strict` with the
/// file and the record's position (`scans[0].relationships[1]`), and no cache is written.
#[test]
fn relationship_defects_are_named_by_position_under_strict() {
    let mut failures = Vec::new();
    for case in ["missing-object", "predicate-id-name-mismatch", "predicate-id-out-of-range", "self-relationship"] {
        let t = tempfile::tempdir().unwrap();
        let rels = corpus(&format!("relationships/{case}.json"));
        let (r, cache) = prep_one_scan(t.path(), None, Some(&rels), &["--strict"]);
        let case = format!("relationships/{case} (prep --strict)");
        if let Err(e) = assert_rejected(&case, &r, "relationships.json") {
            failures.push(e);
        }
        if !r.stderr.contains("scans[0].relationships[1]") {
            failures.push(format!("{case}: the record's position is not named\n{}", r.describe()));
        }
        no_output(&case, &cache, &mut failures);
    }
    finish(failures);
}

/// Split files that list a scan twice (in two splits, or twice in `3RScan.json`) or name a scan
/// without a folder: `prep` refuses them naming the file and the line (or entry), and writes no
/// cache. Each case replaces the one-scan dataset's `train_scans.txt`.
#[test]
fn split_file_cases() {
    let mut failures = Vec::new();
    for (case, names) in [
        ("listed-in-two-splits", "validation_scans.txt"),
        ("missing-scan", "train_scans.txt:2"),
        ("3rscan-listed-twice", "3RScan.json"),
    ] {
        let t = tempfile::tempdir().unwrap();
        let data = t.path().join("data");
        one_scan_dataset(&data, None, None, None);
        std::fs::remove_file(data.join("train_scans.txt")).unwrap();
        for f in std::fs::read_dir(corpus(&format!("splits/{case}"))).unwrap().flatten() {
            std::fs::copy(f.path(), data.join(f.file_name())).unwrap();
        }
        let cache = t.path().join("cache");
        let r = ksgn(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"]);
        let case = format!("splits/{case} (prep)");
        if let Err(e) = assert_rejected(&case, &r, names) {
            failures.push(e);
        }
        if !r.stderr.contains("scan0") && !r.stderr.contains("scan9") {
            failures.push(format!("{case}: the scan is not named\n{}", r.describe()));
        }
        no_output(&case, &cache, &mut failures);
    }
    finish(failures);
}

/// objects.json is read by no subcommand; its reader is checked as a library.
#[test]
fn objects_cases() {
    let mut failures = Vec::new();
    for case in ["malformed", "wrong-type", "missing-key", "duplicate-id"] {
        let p = corpus(&format!("objects/{case}.json"));
        match ksgn_pointcloud::readers::read_objects(&p) {
            Ok(_) => failures.push(format!("objects/{case}: read_objects accepted it")),
            Err(e) => {
                let m = e.to_string();
                if !m.contains(&format!("{case}.json")) || !has_position(&m) {
                    failures.push(format!("objects/{case}: message without file/position: {m}"));
                }
            }
        }
    }
    finish(failures);
}

fn wordnet_available() -> bool {
    let dir =
        std::env::var_os("KSGN_WORDNET").map(std::path::PathBuf::from).unwrap_or_else(|| "/usr/share/wordnet".into());
    dir.join("data.noun").exists()
}

/// `ksgn kg` with one source replaced by a corpus file.
fn kg_case(case: &str, flag: &str, file: &Path, file_name: &str, failures: &mut Vec<String>) {
    kg_case_at(case, flag, file, file_name, true, failures)
}

fn kg_case_at(case: &str, flag: &str, file: &Path, file_name: &str, need_position: bool, failures: &mut Vec<String>) {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("kg");
    let r = ksgn(&[&"kg", &"--out", &out, &"--quiet", &flag, &file]);
    if let Err(e) = assert_rejected_at(case, &r, file_name, need_position) {
        failures.push(e);
    }
    no_output(case, &out, failures);
}

#[test]
fn knowledge_graph_source_cases() {
    let mut failures = Vec::new();
    // WordNet cases need no installed WordNet (the bad one is passed); the others do.
    kg_case("wordnet/crlf", "--wordnet", &corpus("wordnet/crlf"), "data.noun", &mut failures);
    kg_case_at(
        "wordnet/missing-files",
        "--wordnet",
        &corpus("wordnet/missing-files"),
        "missing-files",
        false,
        &mut failures,
    );
    kg_case_at(
        "wordnet/missing-index",
        "--wordnet",
        &corpus("wordnet/missing-index"),
        "index.noun",
        false,
        &mut failures,
    );
    for case in ["ragged-rows", "non-numeric", "empty"] {
        kg_case(
            &format!("glove/{case}"),
            "--glove",
            &corpus(&format!("glove/{case}.txt")),
            &format!("{case}.txt"),
            &mut failures,
        );
    }
    if wordnet_available() {
        for case in ["malformed", "wrong-type", "missing-key", "not-an-array"] {
            kg_case(
                &format!("vg/{case}"),
                "--vg-relationships",
                &corpus(&format!("vg/{case}.json")),
                &format!("{case}.json"),
                &mut failures,
            );
        }
        for case in ["wrong-column-count.csv", "bad-gzip.csv.gz", "truncated-gzip.csv.gz"] {
            kg_case(
                &format!("conceptnet/{case}"),
                "--conceptnet",
                &corpus(&format!("conceptnet/{case}")),
                case,
                &mut failures,
            );
        }
    } else {
        ksgn_plumbing::setup_missing(
            "vg/conceptnet corpus cases",
            "the WordNet database (/usr/share/wordnet or $KSGN_WORDNET)",
        );
    }
    finish(failures);
}

#[test]
fn synth_stats_cases() {
    let mut failures = Vec::new();
    for case in ["malformed", "wrong-type"] {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("synth");
        let r = ksgn(&[
            &"synth",
            &"--out",
            &out,
            &"--preset",
            &"small",
            &"--scans",
            &"1",
            &"--quiet",
            &"--stats",
            &corpus(&format!("stats/{case}.json")),
        ]);
        if let Err(e) = assert_rejected(&format!("stats/{case}"), &r, &format!("{case}.json")) {
            failures.push(e);
        }
        no_output(&format!("stats/{case}"), &out, &mut failures);
    }
    finish(failures);
}

#[test]
fn config_cases() {
    let mut failures = Vec::new();
    for case in ["unknown-key", "wrong-type", "malformed"] {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("run");
        let r = ksgn(&[
            &"train",
            &"--config",
            &corpus(&format!("config/{case}.toml")),
            &"--out",
            &out,
            &"--data",
            &t.path(),
            &"--quiet",
        ]);
        if let Err(e) = assert_rejected(&format!("config/{case}"), &r, &format!("{case}.toml")) {
            failures.push(e);
        }
        no_output(&format!("config/{case}"), &out, &mut failures);
    }
    finish(failures);
}

/// The directory of the current `last` checkpoint of a run.
fn last_checkpoint(run: &Path) -> std::path::PathBuf {
    let ptr = std::fs::read_to_string(run.join("checkpoints/last.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&ptr).unwrap();
    run.join("checkpoints").join(v["dir"].as_str().unwrap())
}

/// Checkpoint cases (eval + predict) and PLY cases through `ksgn predict --scan`, on one tiny
/// trained run whose copies get one file broken each.
#[test]
fn checkpoint_and_predict_cases() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 3);
    let run = t.path().join("run");
    let cfg = t.path().join("tiny.toml");
    tiny_config(&cfg, &data, &run, 4, 4);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let scan_ply = std::fs::read_dir(&data)
        .unwrap()
        .flatten()
        .map(|e| e.path().join("labels.instances.annotated.v2.ply"))
        .find(|p| p.exists())
        .expect("a synthetic scan");
    let mut failures = Vec::new();
    // the good run predicts (the base of the cases works)
    let good_out = t.path().join("good-out");
    let r = predict(&run, &scan_ply, &good_out, &[]);
    if r.code != Some(0) {
        failures.push(format!("good run does not predict:\n{}", r.describe()));
    }

    let broken = |name: &str, file: &str, with: Option<&Path>| {
        let dir = t.path().join(format!("run-{name}"));
        copy_dir(&run, &dir);
        let target =
            if file == "last.json" { dir.join("checkpoints/last.json") } else { last_checkpoint(&dir).join(file) };
        match with {
            Some(src) => {
                std::fs::copy(src, &target).unwrap();
            }
            None => {
                // truncate the real file to half its length
                let bytes = std::fs::read(&target).unwrap();
                std::fs::write(&target, &bytes[..bytes.len() / 2]).unwrap();
            }
        }
        // point best at last so eval (best) and predict see the broken checkpoint
        let _ = std::fs::copy(dir.join("checkpoints/last.json"), dir.join("checkpoints/best.json"));
        dir
    };
    // A meta.json whose first tensor shape differs from the model's (a checkpoint of another
    // layer size): derived from the real file, as the shapes depend on the model.
    let other_shape = t.path().join("meta-other-shape.json");
    {
        let meta = last_checkpoint(&run).join("meta.json");
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(meta).unwrap()).unwrap();
        let first = v["shapes"].as_object_mut().unwrap().values_mut().next().unwrap();
        first[0] = serde_json::json!(first[0].as_i64().unwrap() + 1);
        std::fs::write(&other_shape, serde_json::to_vec(&v).unwrap()).unwrap();
    }
    // (case, run copy, what the message must name, whether a position is required). The
    // safetensors layout check gives the byte of a cut weights file; a pointer to a missing
    // folder or a checkpoint of another setting has no position. best.json is a copy of the broken
    // last.json.
    let cases: Vec<(&str, std::path::PathBuf, &str, bool)> = vec![
        (
            "checkpoint/weights-truncated (real file cut in half)",
            broken("wt", "weights.safetensors", None),
            "weights.safetensors: byte ",
            true,
        ),
        (
            "checkpoint/weights-truncated.safetensors",
            broken("wt2", "weights.safetensors", Some(&corpus("checkpoint/weights-truncated.safetensors"))),
            "weights.safetensors: byte ",
            true,
        ),
        (
            "checkpoint/pointer-dangling.json",
            broken("pd", "last.json", Some(&corpus("checkpoint/pointer-dangling.json"))),
            "best.json",
            false,
        ),
        (
            "checkpoint/meta-truncated.json",
            broken("mt", "meta.json", Some(&corpus("checkpoint/meta-truncated.json"))),
            "meta.json: line 1 column",
            true,
        ),
        (
            "checkpoint/meta-other-setting.json",
            broken("ms", "meta.json", Some(&corpus("checkpoint/meta-other-setting.json"))),
            "setting o27r7, the run expects o160r26",
            false,
        ),
        (
            "checkpoint meta.json of another layer shape",
            broken("msh", "meta.json", Some(&other_shape)),
            "the model expects",
            false,
        ),
    ];
    for (case, dir, said, need_position) in &cases {
        let out = t.path().join(format!("out-{}", dir.file_name().unwrap().to_string_lossy()));
        let r = predict(dir, &scan_ply, &out, &[]);
        if let Err(e) = assert_rejected_at(&format!("{case} (predict)"), &r, said, *need_position) {
            failures.push(e);
        }
        no_output(case, &out, &mut failures);
        let eout = t.path().join(format!("eval-{}", dir.file_name().unwrap().to_string_lossy()));
        let r = ksgn(&[&"eval", &"--checkpoint", dir, &"--out", &eout]);
        if let Err(e) = assert_rejected_at(&format!("{case} (eval)"), &r, said, *need_position) {
            failures.push(e);
        }
        no_output(case, &eout, &mut failures);
        // A libtorch message instead of ours (the check was bypassed) would read like this.
        if r.stderr.contains("MetadataIncompleteBuffer") {
            failures.push(format!("{case}: libtorch's bare error reached the user\n{}", r.describe()));
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    // A truncated state.json is what --resume reads (predict and eval need only the weights).
    {
        let dir = broken("st", "state.json", Some(&corpus("checkpoint/state-truncated.json")));
        let r = ksgn(&[&"train", &"--config", &dir.join("config.toml"), &"--out", &dir, &"--resume", &"--quiet"]);
        if let Err(e) = assert_rejected("checkpoint/state-truncated.json (train --resume)", &r, "state.json") {
            failures.push(e);
        }
    }
    // A cut optimizer state is read by --resume only; the run's files stay as they were, its
    // config.toml too when the resume would have extended the budget.
    for extend in [false, true] {
        let name = if extend { "opt-extend" } else { "opt" };
        let dir = broken(name, "optimizer.safetensors", Some(&corpus("checkpoint/optimizer-truncated.safetensors")));
        let before = snapshot(&dir);
        let cfg = dir.join("config.toml");
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> =
            vec![&"train", &"--config", &cfg, &"--out", &dir, &"--resume", &"--quiet"];
        if extend {
            args.extend([&"--extend" as &dyn AsRef<std::ffi::OsStr>, &"--iterations", &"400"]);
        }
        let r = ksgn(&args);
        let case = format!(
            "checkpoint/optimizer-truncated.safetensors (train --resume{})",
            if extend { " --extend" } else { "" }
        );
        if let Err(e) = assert_rejected(&case, &r, "optimizer.safetensors: byte ") {
            failures.push(e);
        }
        unchanged(&case, &dir, &before, &mut failures);
    }
    // The empty test split (the corpus' test_scans.txt in a copy of the dataset): eval names it.
    {
        let moved = t.path().join("data-empty-test");
        copy_dir(&data, &moved);
        std::fs::copy(corpus("splits/empty-test-split/test_scans.txt"), moved.join("test_scans.txt")).unwrap();
        let eout = t.path().join("eval-empty-test");
        let r = ksgn(&[&"eval", &"--checkpoint", &run, &"--data", &moved, &"--split", &"test", &"--out", &eout]);
        let case = "splits/empty-test-split (eval --split test)";
        if let Err(e) = assert_rejected_at(case, &r, "test_scans.txt: the test split has no usable scan", false) {
            failures.push(e);
        }
        no_output(case, &eout, &mut failures);
    }
    // A knowledge graph cut short: a KSGN run refuses it with the byte, before writing anything.
    {
        let cfg = t.path().join("tiny-ksgn.toml");
        let out = t.path().join("run-kg-truncated");
        tiny_config_of(ksgn_model::ModelKind::Ksgn, ksgn_vocab::Setting::O160R26, &cfg, &data, &out, 4, 4);
        let kg = corpus("kg/truncated.safetensors");
        let r = ksgn(&[&"train", &"--config", &cfg, &"--knowledge-graph", &kg, &"--quiet"]);
        let case = "kg/truncated.safetensors (train)";
        if let Err(e) = assert_rejected(case, &r, "truncated.safetensors: byte ") {
            failures.push(e);
        }
        if !r.stderr.contains("truncated: tensor") {
            failures.push(format!("{case}: the cut tensor is not named\n{}", r.describe()));
        }
        no_checkpoint(case, &out, &mut failures);
    }
    // A prep cache whose train.samples is cut or is not a samples file: train names it and the byte.
    {
        let cache = t.path().join("cache");
        // Prepared as the tiny runs' [prep] states (32 points per object and per union), so train
        // reaches the samples file rather than refusing the cache's settings.
        let prep = [&"prep" as &dyn AsRef<std::ffi::OsStr>, &"--data", &data, &"--cache", &cache, &"--quiet"];
        ksgn_ok(&[&prep[..], &[&"--threads", &"1", &"--points", &"32", &"--union-points", &"32"]].concat());
        let prepared = files_under(&cache)
            .into_iter()
            .find(|p| p.ends_with("train.samples"))
            .map(|p| cache.join(p).parent().unwrap().to_path_buf())
            .expect("a prepared cache with train.samples");
        for case in ["train-truncated", "not-a-samples-file"] {
            let copy = t.path().join(format!("cache-{case}"));
            copy_dir(&prepared, &copy);
            std::fs::copy(corpus(&format!("cache/{case}.samples")), copy.join("train.samples")).unwrap();
            let cfg = t.path().join(format!("tiny-{case}.toml"));
            let out = t.path().join(format!("run-{case}"));
            tiny_config(&cfg, &copy, &out, 4, 4);
            let r = ksgn(&[&"train", &"--config", &cfg, &"--quiet"]);
            let case = format!("cache/{case}.samples (train)");
            if let Err(e) = assert_rejected(&case, &r, "train.samples: byte offset ") {
                failures.push(e);
            }
            no_checkpoint(&case, &out, &mut failures);
        }
    }
    // "other model": the run's config says SGFN, its weights are SGPN's.
    {
        let dir = t.path().join("run-other-model");
        copy_dir(&run, &dir);
        let cfg_path = dir.join("config.toml");
        let mut c = ksgn_run::TrainConfig::load(&cfg_path).unwrap();
        c.model = ksgn_model::ModelConfig::quick(ksgn_model::ModelKind::Sgfn);
        c.save(&cfg_path).unwrap();
        let out = t.path().join("out-other");
        let r = predict(&dir, &scan_ply, &out, &[]);
        // the checkpoint's meta.json names its model
        let said = "model sgpn, the run expects sgfn";
        if let Err(e) = assert_rejected_at("checkpoint/other-model (predict)", &r, said, false) {
            failures.push(e);
        }
        no_output("checkpoint/other-model", &out, &mut failures);
        // and the explicit guard: --model names another model than the checkpoint's
        let r = predict(&run, &scan_ply, &out, &["--model", "ksgn"]);
        if r.code == Some(0) || r.code == Some(101) || r.stderr.contains("panicked at") {
            failures.push(format!("predict --model ksgn on an SGPN run not refused cleanly\n{}", r.describe()));
        }
    }
    // PLY cases through predict --scan (a PLY read outside prep)
    for case in [
        "count-too-large",
        "count-huge",
        "unknown-property-type",
        "missing-property-z",
        "truncated-binary",
        "non-numeric-ascii",
        "zero-vertices",
        "not-a-ply",
    ] {
        let out = t.path().join(format!("out-ply-{case}"));
        let r = predict(&run, &corpus(&format!("ply/{case}.ply")), &out, &[]);
        if let Err(e) = assert_rejected(&format!("ply/{case} (predict)"), &r, &format!("{case}.ply")) {
            failures.push(e);
        }
        no_output(&format!("ply/{case} (predict)"), &out, &mut failures);
    }
    // resource caps through predict: a scan over a cap is refused, naming the flag
    for (flag, cap) in [("--max-vertices", "10"), ("--max-objects", "1"), ("--max-edges", "1")] {
        let out = t.path().join(format!("out-cap{flag}"));
        let r = predict(&run, &scan_ply, &out, &[flag, cap]);
        // the vertex cap has a position (the header line); the others concern the whole scan
        let vertices = flag == "--max-vertices";
        let names = if vertices { "labels.instances.annotated.v2.ply" } else { "labels.instances.annotated.v2" };
        if let Err(e) = assert_rejected_at(&format!("predict {flag} {cap}"), &r, names, vertices) {
            failures.push(e);
        }
        if !r.stderr.contains(flag) {
            failures.push(format!("predict {flag} {cap}: the message does not name {flag}\n{}", r.describe()));
        }
        no_output(&format!("predict {flag}"), &out, &mut failures);
    }
    finish(failures);
}

/// `ksgn prep` refuses a scan over a resource cap with the count, the scan (or file and line) and
/// the flag that raises the cap, and writes no cache.
#[test]
fn resource_cap_cases() {
    let mut failures = Vec::new();
    for (flag, cap, names) in [
        ("--max-vertices", "10", "labels.instances.annotated.v2.ply"),
        ("--max-objects", "1", "scan0"),
        ("--max-edges", "1", "scan0"),
    ] {
        let t = tempfile::tempdir().unwrap();
        let data = t.path().join("data");
        one_scan_dataset(&data, None, None, None);
        let cache = t.path().join("cache");
        let r = ksgn(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &flag, &cap]);
        let case = format!("prep {flag} {cap}");
        if let Err(e) = assert_rejected_at(&case, &r, names, flag == "--max-vertices") {
            failures.push(e);
        }
        if !r.stderr.contains(flag) {
            failures.push(format!("{case}: the message does not name {flag}\n{}", r.describe()));
        }
        no_output(&case, &cache, &mut failures);
    }
    finish(failures);
}

/// WordNet databases found by the `wordnet` fuzz target: a hypernym cycle (`max_depth` recursed
/// until the stack overflowed), a synset without a lemma (`name` indexed `words[0]`) and a huge
/// word count (allocated before the line was checked). Each case runs in a child process (this
/// test binary re-invoked) because the failure modes are a stack overflow and an allocation abort,
/// which would kill the whole test binary. The loader must reject each with file and line; a
/// database it accepts must survive `name`, `max_depth` and `min_depth` on every synset.
#[test]
fn wordnet_loader_cases() {
    if let Ok(case) = std::env::var("KSGN_WORDNET_CASE") {
        let dir = corpus(&format!("wordnet/{case}"));
        match ksgn_kg_build::wordnet::WordNet::load(&dir) {
            Err(e) => {
                let m = e.to_string();
                if !(m.contains("data.noun") && has_position(&m)) {
                    eprintln!("message without file/position: {m}");
                    std::process::exit(3);
                }
            }
            Ok(wn) => {
                for s in 0..wn.n_synsets() as u32 {
                    let _ = (wn.name(s), wn.max_depth(s), wn.min_depth(s));
                }
                eprintln!("accepted by WordNet::load");
                std::process::exit(4);
            }
        }
        return;
    }
    let mut failures = Vec::new();
    for case in ["hypernym-cycle", "no-lemma", "word-count-huge"] {
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "wordnet_loader_cases", "--nocapture", "--test-threads=1"])
            .env("KSGN_WORDNET_CASE", case)
            .output()
            .unwrap();
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).take(4).collect();
            failures.push(format!("wordnet/{case}: child {} — {}", out.status, tail.join(" | ")));
        }
    }
    finish(failures);
}

/// `ksgn prep --quiet --threads 1 <extra…>` on a one-scan dataset; returns the run and the cache.
fn prep_one_scan(t: &Path, ply: Option<&Path>, rels: Option<&Path>, extra: &[&str]) -> (Run, std::path::PathBuf) {
    let data = t.join("data");
    one_scan_dataset(&data, ply, None, rels);
    let cache = t.join("cache");
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> =
        vec![&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"];
    args.extend(extra.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>));
    (ksgn(&args), cache)
}

/// Dropped records are printed with file, scan, position, values and action, listed in full in
/// `prep-report.json` (whose path is printed), and refused by `--strict` naming the first.
#[test]
fn dropped_records_are_named_reported_and_refused_by_strict() {
    let t = tempfile::tempdir().unwrap();
    let rels = corpus("relationships/missing-object.json");
    let (r, cache) = prep_one_scan(t.path(), Some(&corpus("ply/nan-inf-coordinates.ply")), Some(&rels), &[]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let data = t.path().join("data");
    let ply = data.join("scan0/labels.instances.annotated.v2.ply");
    for want in [
        format!("{}: scan scan0: vertex 0 (line 9): non-finite coordinate; dropped", ply.display()),
        format!(
            "{}: scan scan0: scans[0].relationships[1] [99, 1, 1, \"supported by\"]: object 99 is not in the scan; dropped",
            data.join("relationships.json").display()
        ),
    ] {
        assert!(r.stdout.contains(&want), "wanted '{want}'\n{}", r.describe());
    }
    let reports: Vec<_> = files_under(&cache).into_iter().filter(|p| p.ends_with("prep-report.json")).collect();
    assert_eq!(reports.len(), 1, "{:?}", files_under(&cache));
    let report = cache.join(&reports[0]);
    assert!(r.stdout.contains(&format!("dropped records: 3 (all in {})", report.display())), "{}", r.describe());
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let dropped = json["dropped"].as_array().unwrap();
    assert_eq!(dropped.len(), 3, "{json}");
    let last = &dropped[2];
    assert_eq!(last["kind"], "missing_object");
    assert_eq!(last["object_id"], 99);
    assert_eq!(last["relationship"]["predicate_name"], "supported by");
    assert_eq!(last["position"]["relationship"]["index"], 1);

    // --strict: an error naming the first record, and nothing written
    let t = tempfile::tempdir().unwrap();
    let (r, cache) = prep_one_scan(t.path(), None, Some(&rels), &["--strict"]);
    if let Err(e) = assert_rejected("--strict", &r, "relationships.json") {
        panic!("{e}");
    }
    assert!(
        r.stderr.contains("strict mode refuses any") && r.stderr.contains("scans[0].relationships[1]"),
        "{}",
        r.describe()
    );
    assert!(files_under(&cache).is_empty(), "{:?}", files_under(&cache));
    // --strict over valid data: accepted
    let t = tempfile::tempdir().unwrap();
    let (r, _) = prep_one_scan(t.path(), None, None, &["--strict"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
}

/// A scan losing more than half of its relationships (ids that disagree with this label set's
/// names) is refused by default with the file, scan, count and first record, and a hint at
/// `--allow-lossy`, which accepts it.
#[test]
fn a_lossy_scan_is_refused_unless_allowed() {
    let t = tempfile::tempdir().unwrap();
    let rels = t.path().join("lossy.json");
    std::fs::write(&rels, r#"{"scans": [{"scan": "scan0", "relationships": [[2, 1, 14, "supported by"]]}]}"#).unwrap();
    let (r, cache) = prep_one_scan(&t.path().join("a"), None, Some(&rels), &[]);
    if let Err(e) = assert_rejected("lossy scan", &r, "relationships.json") {
        panic!("{e}");
    }
    let want = "scan scan0 loses 1 of its 1 relationships";
    assert!(r.stderr.contains(want) && r.stderr.contains("scans[0].relationships[0]"), "{}", r.describe());
    assert!(r.stderr.contains("--allow-lossy"), "{}", r.describe());
    assert!(files_under(&cache).is_empty(), "{:?}", files_under(&cache));
    let (r, _) = prep_one_scan(&t.path().join("b"), None, Some(&rels), &["--allow-lossy"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert!(r.stdout.contains("relationships (accepted): 1"), "{}", r.describe());
}
