//! `ksgn train` flags against a config: a recipe flag that contradicts the config is refused
//! (it used to be ignored silently), and `--knowledge-graph` reaches the run's config.

mod common;

use common::{ksgn, synth_dataset, tiny_config};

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
    assert!(r.stderr.contains("absent-kg.safetensors") && r.stderr.contains("knowledge graph"), "{}", r.describe());
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(saved.contains("absent-kg.safetensors"), "{saved}");
}
