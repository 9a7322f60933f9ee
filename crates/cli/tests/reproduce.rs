//! `ksgn reproduce --plateau-check` on a tiny dataset: the doubled runs continue the study's
//! runs (their first validations are the study's, row for row), reach twice the budget, and
//! `plateau.md` reports every Table II row of both settings; `ksgn train --resume --extend`
//! refuses to shrink a budget and names the field.

mod common;
use common::*;

fn rows_without_wall(path: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let wall = lines.next().unwrap().split(',').position(|h| h == "wall_s").unwrap();
    lines
        .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != wall).map(|(_, v)| v).collect::<Vec<_>>().join(","))
        .collect()
}

#[test]
fn plateau_check_extends_seed_one_of_every_table_ii_run() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    // 8 scans: the fewest with a test scan at 3DSSG's fractions (6 train, 1 validation, 1 test)
    synth_dataset(&data, 8, 21);
    let out = t.path().join("study");
    ksgn_ok(&[
        &"reproduce",
        &"--data",
        &data,
        &"--out",
        &out,
        &"--iterations",
        &"20",
        &"--validation-interval",
        &"10",
        &"--seeds",
        &"1",
        &"--plateau-check",
        &"--quiet",
    ]);
    let plateau = std::fs::read_to_string(out.join("plateau.md")).unwrap();
    for setting in ["o160r26", "o27r7"] {
        for model in ["SGPN", "SGFN", "KSGN (internal KG)", "KSGN (external KG)"] {
            assert!(plateau.contains(&format!("| {setting} | {model} |")), "{model} {setting} missing:\n{plateau}");
        }
        for run in ["sgpn", "sgfn", "ksgn-internal", "ksgn-external"] {
            let short = out.join("runs").join(setting).join(format!("{run}-seed1"));
            let long = out.join("plateau").join(setting).join(format!("{run}-seed1-x2"));
            let (a, b) = (rows_without_wall(&short.join("metrics.csv")), rows_without_wall(&long.join("metrics.csv")));
            assert_eq!((a.len(), b.len()), (2, 4), "{run} {setting}: validations at 10, 20 (, 30, 40)");
            assert_eq!(a[..], b[..2], "{run} {setting}: the extension does not start where the run ended");
            assert!(b[3].starts_with("40,"), "{}", b[3]);
            assert!(long.join("eval-test/metrics.json").exists());
        }
    }
    // A rerun finds everything done and trains nothing (the files stay as they are).
    let before = std::fs::read(out.join("plateau/o27r7/sgfn-seed1-x2/metrics.csv")).unwrap();
    ksgn_ok(&[
        &"reproduce", &"--data", &data, &"--out", &out, &"--iterations", &"20", &"--validation-interval", &"10",
        &"--seeds", &"1", &"--plateau-check", &"--quiet",
    ]);
    assert_eq!(std::fs::read(out.join("plateau/o27r7/sgfn-seed1-x2/metrics.csv")).unwrap(), before);

    // Extending to fewer iterations than the run has is refused, naming the field.
    let run = out.join("runs/o27r7/sgfn-seed1");
    let r = ksgn(&[&"train", &"--config", &run.join("config.toml"), &"--resume", &"--extend", &"--iterations", &"10", &"--quiet"]);
    assert_eq!(r.code, Some(2), "{}", r.describe());
    assert!(r.stderr.contains("optim.iterations"), "{}", r.describe());
    // Without --extend a larger budget is refused too, and the message says how.
    let r = ksgn(&[&"train", &"--config", &run.join("config.toml"), &"--resume", &"--iterations", &"30", &"--quiet"]);
    assert_eq!(r.code, Some(2), "{}", r.describe());
    assert!(r.stderr.contains("--extend"), "{}", r.describe());
}
