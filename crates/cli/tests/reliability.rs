//! Weights and splits that cannot be misread: an O27R7 checkpoint copied into an O160R26 run
//! directory is refused by `predict`, `eval` and `train --resume` (naming the setting, once); a
//! finished run resumed with more iterations needs `--extend`; evaluating on an empty split names
//! the split file instead of printing NaN metrics.

mod common;

use common::*;
use ksgn_model::ModelKind;
use ksgn_run::TrainConfig;
use ksgn_vocab::Setting;
use std::path::Path;

/// A copy of the run `from` at `to` whose config is edited by `edit` (and points at `to`).
fn edited_copy(from: &Path, to: &Path, edit: impl FnOnce(&mut TrainConfig)) -> std::path::PathBuf {
    copy_dir(from, to);
    let path = to.join("config.toml");
    let mut cfg = TrainConfig::load(&path).unwrap();
    cfg.out = to.to_path_buf();
    edit(&mut cfg);
    cfg.save(&path).unwrap();
    path
}

/// Refused: exit 2 (an error, not a panic), `said` in the message exactly once.
fn assert_refused(what: &str, r: &Run, said: &str) {
    assert_eq!(r.code, Some(2), "{what}: {}", r.describe());
    assert_eq!(r.stderr.matches(said).count(), 1, "{what}: expected «{said}» once:\n{}", r.describe());
}

#[test]
fn checkpoints_of_another_setting_and_empty_splits_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    // 6 scans: 5 train, 1 validation, an empty test split
    synth_dataset(&data, 6, 5);
    let run27 = t.path().join("run-o27r7");
    let cfg27 = t.path().join("o27r7.toml");
    tiny_config_of(ModelKind::Sgfn, Setting::O27R7, &cfg27, &data, &run27, 2, 2);
    ksgn_ok(&[&"train", &"--config", &cfg27, &"--quiet"]);
    let scan = std::fs::read_dir(&data)
        .unwrap()
        .flatten()
        .map(|e| e.path().join("labels.instances.annotated.v2.ply"))
        .find(|p| p.exists())
        .expect("a synthetic scan");

    // The mismatch case: an O160R26 run directory holding O27R7 checkpoints.
    let run = t.path().join("run-o160r26");
    let cfg = edited_copy(&run27, &run, |c| c.setting = Setting::O160R26);
    let said = "setting o27r7, the run expects o160r26";
    let out = t.path().join("predicted");
    assert_refused("predict", &predict(&run, &scan, &out, &[]), said);
    assert!(files_under(&out).is_empty(), "a refused prediction wrote {:?}", files_under(&out));
    let eval_out = t.path().join("evaluated");
    let r = ksgn(&[&"eval", &"--checkpoint", &run, &"--split", &"validation", &"--out", &eval_out]);
    assert_refused("eval", &r, said);
    assert!(!eval_out.exists(), "a refused evaluation wrote {}", eval_out.display());
    let r = ksgn(&[&"train", &"--config", &cfg, &"--resume", &"--quiet"]);
    assert_refused("train --resume", &r, said);

    // A finished run given more iterations: through --iterations (the saved config differs) and
    // through a config that already asks for them.
    let r = ksgn(&[&"train", &"--config", &run27.join("config.toml"), &"--resume", &"--iterations", &"4", &"--quiet"]);
    assert_refused("train --resume --iterations 4", &r, "is 2 iterations (2 trained, finished) and 4 were requested");
    assert_refused("train --resume --iterations 4", &r, "ksgn train --resume --extend --out");
    let longer = t.path().join("run-longer");
    let cfg = edited_copy(&run27, &longer, |c| c.optim.iterations = 4);
    let r = ksgn(&[&"train", &"--config", &cfg, &"--resume", &"--quiet"]);
    assert_refused(
        "train --resume (4 in config.toml)",
        &r,
        "finished after 2 iterations and 4 were requested: pass --extend",
    );

    // The test split is empty: eval names the split file.
    let eval_out = t.path().join("evaluated-test");
    let r = ksgn(&[&"eval", &"--checkpoint", &run27, &"--split", &"test", &"--out", &eval_out]);
    let said = format!("{}: the test split has no usable scan (0 listed)", data.join("test_scans.txt").display());
    assert_refused("eval --split test", &r, &said);
    assert!(!eval_out.exists(), "a refused evaluation wrote {}", eval_out.display());
    // the validation split is not empty: the same run evaluates on it
    ksgn_ok(&[&"eval", &"--checkpoint", &run27, &"--split", &"validation", &"--out", &eval_out]);
}
