//! `ksgn train` flags against a config: a recipe flag that contradicts the config is refused
//! (it used to be ignored silently), `--knowledge-graph` reaches the run's config, and
//! `ksgn eval --data` replaces a run's dataset.

mod common;

use common::{ksgn, ksgn_ok, synth_dataset, tiny_config};

#[test]
fn recipe_flags_that_contradict_the_config_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let cfg = t.path().join("sgpn.toml");
    let out = t.path().join("run");
    tiny_config(&cfg, &t.path().join("no-data"), &out, 4, 4);
    for (flag, value, found) in
        [("--model", "sgfn", "sgpn"), ("--setting", "o27r7", "o160r26"), ("--preset", "paper", "quick")]
    {
        let r = ksgn(&[&"train", &"--config", &cfg, &flag, &value, &"--quiet"]);
        assert_eq!(r.code, Some(2), "{}", r.describe());
        let expected = format!("{flag} {value} conflicts with {}, which trains {} {found}", cfg.display(), &flag[2..]);
        assert!(r.stderr.contains(&expected), "expected «{expected}»:\n{}", r.describe());
        assert!(!out.exists(), "{flag}: a refused run wrote {}", out.display());
    }
}

#[test]
fn knowledge_graph_flag_reaches_the_run_config() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 3);
    let out = t.path().join("run");
    let kg = t.path().join("absent-kg.safetensors");
    let r = ksgn(&[
        &"train",
        &"--model",
        &"ksgn",
        &"--kg",
        &"external",
        &"--knowledge-graph",
        &kg,
        &"--data",
        &data,
        &"--out",
        &out,
        &"--iterations",
        &"2",
        &"--quiet",
    ]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    // A relative or absolute path on the command line is the user's, from where they typed it.
    assert!(r.stderr.contains("absent-kg.safetensors") && r.stderr.contains("working directory"), "{}", r.describe());
    assert!(!out.exists(), "a refused run wrote {}", out.display());
    // A file that is there reaches the config (and is then refused as no knowledge graph).
    std::fs::write(&kg, b"not a graph").unwrap();
    let r = ksgn(&[
        &"train",
        &"--model",
        &"ksgn",
        &"--kg",
        &"external",
        &"--knowledge-graph",
        &kg,
        &"--data",
        &data,
        &"--out",
        &out,
        &"--iterations",
        &"2",
        &"--quiet",
    ]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(saved.contains("absent-kg.safetensors"), "{saved}");
}

/// The binary starts with flush-to-zero and glibc's heap-only allocation (the performance
/// settings of `ksgn_plumbing::numerics`), whatever the subcommand; `KSGN_ALLOCATOR=glibc` turns
/// the allocator setting off and any other value is refused.
#[test]
fn the_binary_runs_with_flush_to_zero_and_heap_only_allocations() {
    let out = std::process::Command::new(common::KSGN)
        .args(["vocab", "--help"])
        .env("KSGN_REPORT_TUNING", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let on_x86_glibc = cfg!(all(target_arch = "x86_64", target_env = "gnu"));
    if on_x86_glibc {
        assert!(stderr.contains("flush_denormals=true heap_only_allocations=true"), "{stderr}");
    } else {
        assert!(stderr.contains("ksgn process tuning:"), "{stderr}");
    }
    // The opt-out the benchmark measures with, and a typo'd value refused before any work.
    let with = |value: &str| {
        std::process::Command::new(common::KSGN)
            .args(["vocab", "--help"])
            .env("KSGN_REPORT_TUNING", "1")
            .env(ksgn_plumbing::numerics::ALLOCATOR_ENV, value)
            .output()
            .unwrap()
    };
    let glibc = with("glibc");
    let stderr = String::from_utf8_lossy(&glibc.stderr);
    assert!(glibc.status.success() && stderr.contains("heap_only_allocations=false"), "{stderr}");
    let typo = with("glbc");
    let stderr = String::from_utf8_lossy(&typo.stderr);
    assert_eq!(typo.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("KSGN_ALLOCATOR=\"glbc\"") && stderr.contains("\"glibc\""), "{stderr}");
    assert!(typo.stdout.is_empty(), "a refused start printed its help");
}

/// `ksgn eval --data` evaluates on a dataset that moved since training (the saved config's path
/// no longer exists) and gives the metrics of the original place.
#[test]
fn eval_data_flag_replaces_the_runs_dataset() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 8, 4);
    let (cfg, run) = (t.path().join("tiny.toml"), t.path().join("run"));
    tiny_config(&cfg, &data, &run, 2, 2);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let before = t.path().join("eval-before");
    ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--out", &before]);
    let moved = t.path().join("moved");
    std::fs::rename(&data, &moved).unwrap();
    let r = ksgn(&[&"eval", &"--checkpoint", &run, &"--out", &t.path().join("eval-lost")]);
    assert_ne!(r.code, Some(0), "the run's dataset is gone:\n{}", r.describe());
    let after = t.path().join("eval-after");
    ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--data", &moved, &"--out", &after]);
    let json = |d: &std::path::Path| std::fs::read(d.join("metrics.json")).unwrap();
    assert_eq!(json(&after), json(&before));
}

/// `--device` selects where train, eval and predict run: `cpu` trains as before; `cuda` on a
/// machine without a GPU is refused before the run directory is written, naming the device
/// (with a GPU the device check script compares it with the CPU); a typo lists the spellings.
#[test]
fn device_flag_selects_the_device_or_says_why_not() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 8, 4);
    let (cfg, run) = (t.path().join("tiny.toml"), t.path().join("run"));
    tiny_config(&cfg, &data, &run, 2, 2);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--device", &"cpu", &"--quiet"]);
    let r = ksgn(&[&"eval", &"--checkpoint", &run, &"--split", &"val", &"--device", &"auto"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());

    let typo = ksgn(&[&"train", &"--config", &cfg, &"--device", &"gpu"]);
    assert_eq!(typo.code, Some(2), "{}", typo.describe());
    assert!(typo.stderr.contains("unknown device 'gpu'") && typo.stderr.contains("cuda:N"), "{}", typo.describe());
    if tch::Cuda::is_available() {
        eprintln!("a CUDA device is present: scripts/device-check.sh compares it with the CPU");
        return;
    }
    let gpu_run = t.path().join("gpu-run");
    tiny_config(&cfg, &data, &gpu_run, 2, 2);
    let r = ksgn(&[&"train", &"--config", &cfg, &"--device", &"cuda", &"--quiet"]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("--device cuda:0") && r.stderr.contains("no CUDA device"), "{}", r.describe());
    assert!(!gpu_run.exists(), "a refused device wrote the run directory");
    for cmd in [
        vec!["eval", "--checkpoint", run.to_str().unwrap(), "--device", "cuda:1"],
        vec![
            "predict",
            "--checkpoint",
            run.to_str().unwrap(),
            "--scan",
            data.to_str().unwrap(),
            "--out",
            "x",
            "--device",
            "cuda",
        ],
    ] {
        let args: Vec<&dyn AsRef<std::ffi::OsStr>> = cmd.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>).collect();
        let r = ksgn(&args);
        assert_ne!(r.code, Some(0), "{}", r.describe());
        assert!(r.stderr.contains("--device cuda") && r.stderr.contains("no CUDA device"), "{}", r.describe());
    }
}

/// `scripts/device-check.sh`: CPU against CPU its comparison passes with identical losses (the
/// script's own check), and without a GPU `cuda` reports that nothing was compared and exits 0.
#[test]
fn device_check_script_compares_losses_and_reports_a_missing_gpu() {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/device-check.sh");
    let run = |device: &str| {
        let out = std::process::Command::new("bash")
            .arg(&script)
            .args([device, "2"])
            .env("KSGN", common::KSGN)
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        (out.status.success(), text)
    };
    let (ok, text) = run("cpu");
    assert!(ok && text.contains("all models agree between cpu and cpu"), "{text}");
    for model in ["sgpn", "sgfn", "ksgn"] {
        assert!(
            text.contains(&format!("{model} iteration 2:")) && text.contains(&format!("{model}: losses agree")),
            "{text}"
        );
    }
    assert!(text.contains("(relative 0.00e+00"), "{text}");
    if !tch::Cuda::is_available() {
        let (ok, text) = run("cuda");
        assert!(ok && text.contains("no GPU available here") && text.contains("nothing compared"), "{text}");
    }
}

/// `scripts/precision-check.sh` on a run folder made here: it evaluates every run with a
/// checkpoint at fp32 and bf16, writes the table, and refuses when the fp32 evaluation is not the
/// run's recorded `eval-test/metrics.json`.
#[test]
fn precision_check_script_tabulates_bf16_against_fp32_and_checks_the_record() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 12, 3); // 12 scans: one of them in the test split
    let runs = t.path().join("runs");
    let run = runs.join("o27r7").join("sgfn-seed1");
    let cfg = t.path().join("sgfn.toml");
    common::tiny_config_of(ksgn_model::ModelKind::Sgfn, ksgn_vocab::Setting::O27R7, &cfg, &data, &run, 3, 3);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    ksgn_ok(&[&"eval", &"--checkpoint", &run]);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/precision-check.sh");
    let md = t.path().join("precision.md");
    let check = || {
        let out = std::process::Command::new("bash")
            .arg(&script)
            .arg(&data)
            .arg(&md)
            .env("KSGN", common::KSGN)
            .env("RUNS", &runs)
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        (out.status.success(), text)
    };
    let (ok, text) = check();
    assert!(ok && text.contains("o27r7/sgfn-seed1 evaluated at fp32 (as committed) and bf16"), "{text}");
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(table.contains("| o27r7/sgfn-seed1 | ") && table.contains("Largest |Δ| of Obj@1 and RE"), "{table}");
    // A record that the fp32 evaluation does not reproduce is refused, naming the run.
    let recorded = run.join("eval-test").join("metrics.json");
    let text = std::fs::read_to_string(&recorded).unwrap().replacen("\"obj_at_1\": ", "\"obj_at_1\": 1e-9 + ", 1);
    std::fs::write(&recorded, text).unwrap();
    std::fs::remove_file(&md).unwrap();
    let (ok, text) = check();
    assert!(!ok && text.contains("o27r7/sgfn-seed1: the fp32 evaluation differs from the committed"), "{text}");
    assert!(!md.exists(), "a refused check wrote {}", md.display());
}

/// `ksgn train --resume --out DIR` without --config continues DIR's own run (its saved
/// config.toml is the recipe): a finished run is extended with --iterations and --extend alone,
/// and a recipe flag that names another run is refused naming the saved config.
#[test]
fn resume_out_dir_reads_the_runs_own_config() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 3);
    let run = t.path().join("run");
    let cfg = t.path().join("sgfn.toml");
    common::tiny_config_of(ksgn_model::ModelKind::Sgfn, ksgn_vocab::Setting::O27R7, &cfg, &data, &run, 2, 2);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let r = ksgn(&[&"train", &"--resume", &"--out", &run, &"--model", &"sgpn", &"--quiet"]);
    assert_eq!(r.code, Some(2), "{}", r.describe());
    let saved = run.join("config.toml");
    let expected = format!("--model sgpn conflicts with {}, which trains model sgfn", saved.display());
    assert!(r.stderr.contains(&expected), "expected «{expected}»:\n{}", r.describe());
    ksgn_ok(&[&"train", &"--resume", &"--out", &run, &"--iterations", &"4", &"--extend", &"--quiet"]);
    let extended = ksgn_run::TrainConfig::load(&saved).unwrap();
    assert_eq!(
        (extended.model.kind(), extended.setting, extended.optim.iterations),
        (ksgn_model::ModelKind::Sgfn, ksgn_vocab::Setting::O27R7, 4)
    );
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(metrics.lines().last().unwrap().starts_with("4,"), "{metrics}");
}
