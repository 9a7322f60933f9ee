//! `ksgn reproduce` on a tiny dataset. `--plateau-check`: the doubled runs continue the study's
//! runs (their first validations are the study's, row for row), reach twice the budget, and
//! `plateau.md` reports every Table II row of both settings, and the baselines of both settings
//! are written and shown in the README; `ksgn train --resume --extend`
//! refuses to shrink a budget and names the field. `--plan` / `--collect`: the SLURM array's
//! tasks give the in-process study's Table II.

mod common;
use common::*;
use std::path::PathBuf;

fn rows_without_wall(path: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let wall = lines.next().unwrap().split(',').position(|h| h == "wall_s").unwrap();
    lines
        .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != wall).map(|(_, v)| v).collect::<Vec<_>>().join(","))
        .collect()
}

/// The study's flags shared by the tests: a tiny budget, one seed.
const TINY: [&str; 7] = ["--iterations", "20", "--validation-interval", "10", "--seeds", "1", "--quiet"];

/// One tiny study with the plateau check, trained once for every test of this file: (dataset, out).
fn tiny_study() -> &'static (PathBuf, PathBuf) {
    static STUDY: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    STUDY.get_or_init(|| {
        let t = tempfile::tempdir().unwrap().keep();
        let data = t.join("data");
        // 8 scans: the fewest with a test scan at 3DSSG's fractions (6 train, 1 validation, 1 test)
        synth_dataset(&data, 8, 21);
        let out = t.join("study");
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"reproduce", &"--data", &data, &"--out", &out];
        args.extend(TINY.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>));
        args.push(&"--plateau-check");
        ksgn_ok(&args);
        (data, out)
    })
}

#[test]
fn plateau_check_extends_seed_one_of_every_table_ii_run() {
    let (data, out) = tiny_study();
    let plateau = std::fs::read_to_string(out.join("plateau.md")).unwrap();
    let table_ii = ksgn_study::study_runs(ksgn_study::Ablation::Off);
    for setting in ["o160r26", "o27r7"] {
        for model in table_ii.iter().map(|r| &r.label) {
            assert!(plateau.contains(&format!("| {setting} | {model} |")), "{model} {setting} missing:\n{plateau}");
        }
        for run in table_ii.iter().map(|r| &r.name) {
            let short = out.join("runs").join(setting).join(format!("{run}-seed1"));
            let long = out.join("plateau").join(setting).join(format!("{run}-seed1-x2"));
            let (a, b) = (rows_without_wall(&short.join("metrics.csv")), rows_without_wall(&long.join("metrics.csv")));
            assert_eq!((a.len(), b.len()), (2, 4), "{run} {setting}: validations at 10, 20 (, 30, 40)");
            assert_eq!(a[..], b[..2], "{run} {setting}: the extension does not start where the run ended");
            assert!(b[3].starts_with("40,"), "{}", b[3]);
            assert!(long.join("eval-test/metrics.json").exists());
        }
    }
    // How hard the data is: the baselines of both settings, in the results README too.
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    for setting in ["o160r26", "o27r7"] {
        let md = std::fs::read_to_string(out.join("baselines").join(setting).join("baselines.md")).unwrap();
        assert!(md.contains("| box-size 1-NN |") && md.contains("| class prior |"), "{md}");
        assert!(readme.contains(&format!("## How hard the data is: baselines, {setting}")), "{readme}");
    }
    // A rerun finds everything done and trains nothing (the files stay as they are).
    let before = std::fs::read(out.join("plateau/o27r7/sgfn-seed1-x2/metrics.csv")).unwrap();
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
    assert_eq!(std::fs::read(out.join("plateau/o27r7/sgfn-seed1-x2/metrics.csv")).unwrap(), before);

    // Extending to fewer iterations than the run has is refused, naming the field.
    let run = out.join("runs/o27r7/sgfn-seed1");
    let r = ksgn(&[
        &"train",
        &"--config",
        &run.join("config.toml"),
        &"--resume",
        &"--extend",
        &"--iterations",
        &"10",
        &"--quiet",
    ]);
    assert_eq!(r.code, Some(2), "{}", r.describe());
    assert!(r.stderr.contains("optim.iterations"), "{}", r.describe());
    // Without --extend a larger budget is refused too, and the message says how.
    let r = ksgn(&[&"train", &"--config", &run.join("config.toml"), &"--resume", &"--iterations", &"30", &"--quiet"]);
    assert_eq!(r.code, Some(2), "{}", r.describe());
    assert!(r.stderr.contains("--extend"), "{}", r.describe());
}

/// `reproduce --plan`: the SLURM array's tasks, run here one by one as SLURM would (by
/// `SLURM_ARRAY_TASK_ID`), train and evaluate every run; `--collect` then builds a Table II
/// identical to the in-process study's, and refuses while a run is unfinished. A `--device cuda`
/// plan names the GPU in its tasks and asks SLURM for one.
#[test]
fn planned_tasks_collect_to_the_in_process_table() {
    let (data, study) = tiny_study();
    let t = tempfile::tempdir().unwrap();
    let (plan, out) = (t.path().join("plan"), t.path().join("planned"));
    let with = |extra: &[&dyn AsRef<std::ffi::OsStr>]| {
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"reproduce", data, &"--out", &out];
        args.insert(1, &"--data");
        args.extend(TINY.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>));
        args.extend_from_slice(extra);
        ksgn(&args)
    };
    let r = with(&[&"--plan", &plan]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let jobs = std::fs::read_to_string(plan.join("jobs.txt")).unwrap();
    assert_eq!(jobs.lines().count(), 8, "one task per run (4 models × 2 settings × 1 seed):\n{jobs}");
    let sbatch = std::fs::read_to_string(plan.join("study.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --array=0-7"), "{sbatch}");
    assert!(!out.join("table2.csv").exists(), "planning trained nothing");
    let task = std::fs::read_to_string(plan.join("task.sh")).unwrap();
    assert!(task.contains("train --resume --extend --device cpu") && task.contains("--device cpu --out"), "{task}");
    assert!(!sbatch.contains("--gres"), "a CPU plan asks for no GPU:\n{sbatch}");
    // A GPU plan (written where no GPU is needed: a login node) names the device in every task.
    let gpu_plan = t.path().join("gpu-plan");
    let r = with(&[&"--plan", &gpu_plan, &"--device", &"cuda"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let task = std::fs::read_to_string(gpu_plan.join("task.sh")).unwrap();
    assert_eq!(task.matches("--device cuda:0").count(), 2, "train and eval on the GPU:\n{task}");
    let sbatch = std::fs::read_to_string(gpu_plan.join("study.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --gres=gpu:1\nexec bash"), "{sbatch}");

    // Collecting before the tasks ran names an unfinished run.
    let r = with(&[&"--collect"]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("is not finished"), "{}", r.describe());

    for task in 0..8 {
        let status = std::process::Command::new("bash")
            .arg(plan.join("study.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("KSGN", KSGN)
            .stdout(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "task {task}");
    }
    // The plan's own collect command (the planned flags and --collect), then the comparison.
    let collected = std::process::Command::new("bash").arg(plan.join("collect.sh")).output().unwrap();
    assert!(collected.status.success(), "{}", String::from_utf8_lossy(&collected.stderr));
    let r = with(&[&"--collect", &"--compare", &study.join("table2.csv")]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert!(r.stdout.contains(": identical"), "{}", r.describe());
}

/// `ksgn table --runs`: from a study's run directories it builds the study's own Table II (CSV
/// byte for byte); runs copied anywhere tabulate the same; an unevaluated run and a seed given
/// twice are errors naming the runs; `--reference none` drops the paper rows.
#[test]
fn table_from_runs_rebuilds_the_studys_table() {
    let (_, study) = tiny_study();
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("tables");
    let r = ksgn(&[&"table", &"--runs", &study.join("runs"), &"--out", &out]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let csv = |p: &std::path::Path| std::fs::read_to_string(p.join("table2.csv")).unwrap();
    assert_eq!(csv(&out), csv(study), "ksgn table and the study disagree");
    assert!(
        r.stdout.contains("| KSGN (external KG, deep supervision) |") && r.stdout.contains("*Paper:*"),
        "{}",
        r.describe()
    );
    assert!(out.join("ablation.md").exists() && out.join("table2.tex").exists());

    // Hand-made: two runs copied elsewhere, listed one by one.
    let (a, b) = (t.path().join("mine/sgfn-a"), t.path().join("mine/sgpn-b"));
    copy_dir(&study.join("runs/o160r26/sgfn-seed1"), &a);
    copy_dir(&study.join("runs/o160r26/sgpn-seed1"), &b);
    let r = ksgn(&[&"table", &"--runs", &a, &b, &"--reference", &"none"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert!(
        r.stdout.contains("| SGFN") && r.stdout.contains("| SGPN") && !r.stdout.contains("*Paper:*"),
        "{}",
        r.describe()
    );

    let twice = t.path().join("mine/sgfn-again");
    copy_dir(&a, &twice);
    let r = ksgn(&[&"table", &"--runs", &t.path().join("mine")]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("sgfn-again") && r.stderr.contains("seed 1 twice"), "{}", r.describe());
    std::fs::remove_dir_all(twice.join("eval-test")).unwrap();
    let r = ksgn(&[&"table", &"--runs", &twice]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(
        r.stderr.contains("not evaluated on the test split") && r.stderr.contains("ksgn eval --checkpoint"),
        "{}",
        r.describe()
    );
}
