//! The knowledge probe at its CI size (issue 18, item 10): KSGN with the probe's external graph
//! must beat KSGN without a graph on the twin classes' Obj@1 and on RE, with a scene-level
//! paired bootstrap interval above 0. A failure means the knowledge path is broken.

use ksgn_study::probe::{run_probe, ProbeOptions};
use ksgn_study::InProcess;

#[test]
fn external_knowledge_beats_no_knowledge_on_the_probe() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ProbeOptions::small(dir.path());
    let report = run_probe(&opts, &InProcess { progress: false }).unwrap();
    let md = report.markdown();
    eprintln!("{md}");
    // Keep the report of a failing run where CI can pick it up.
    if let Some(keep) = std::env::var_os("KSGN_PROBE_REPORT") {
        std::fs::write(keep, &md).unwrap();
    }
    assert!(report.test_twins >= 20, "too few twins in the test scans: {}", report.test_twins);
    for metric in ["twin_obj_at_1", "re"] {
        let d = report.difference("external", "none", metric).unwrap();
        assert!(
            d.lower > 0.0,
            "external − none on {metric}: {:+.3} [{:+.3}, {:+.3}] does not exclude 0\n{md}",
            d.difference,
            d.lower,
            d.upper
        );
    }
}

/// The probe at another size, for the study and for investigation (not part of `cargo test`):
/// `KSGN_PROBE_OUT=dir [KSGN_PROBE_SIZE=full] [KSGN_PROBE_SEEDS=3] [KSGN_PROBE_ITERATIONS=2000]
/// [KSGN_PROBE_MODES=none,external] [KSGN_PROBE_DROP=manual] cargo test --release -p ksgn-study --test probe -- --ignored --nocapture`. Reports, does not assert.
#[test]
#[ignore]
fn probe_at_a_chosen_size() {
    let env = |k: &str| std::env::var(k).ok();
    let out = std::path::PathBuf::from(env("KSGN_PROBE_OUT").expect("set KSGN_PROBE_OUT"));
    let mut opts = match env("KSGN_PROBE_SIZE").as_deref() {
        Some("small") => ProbeOptions::small(&out),
        _ => ProbeOptions::full(&out),
    };
    if let Some(s) = env("KSGN_PROBE_SEEDS") {
        opts.seeds = s.parse().unwrap();
    }
    if let Some(i) = env("KSGN_PROBE_ITERATIONS") {
        opts.iterations = i.parse().unwrap();
        opts.validation_interval = opts.validation_interval.min(opts.iterations);
    }
    if let Some(m) = env("KSGN_PROBE_MODES") {
        opts.modes = m.split(',').map(|x| serde_json::from_str(&format!("\"{x}\"")).unwrap()).collect();
    }
    if let Some(d) = env("KSGN_PROBE_DROP") {
        opts.drop_sources = d.split(',').map(|x| serde_json::from_str(&format!("\"{x}\"")).unwrap()).collect();
    }
    opts.progress = true;
    let report = run_probe(&opts, &InProcess { progress: false }).unwrap();
    eprintln!("{}", report.markdown());
}
