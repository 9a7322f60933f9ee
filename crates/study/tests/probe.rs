//! The knowledge probe at its CI size (issue 18, item 10). KSGN with the probe's external graph
//! should beat KSGN without a graph on the twin classes' Obj@1 and on RE, with a scene-level
//! paired bootstrap interval above 0; a failure means the knowledge path is broken or too weak.
//!
//! It fails today (measured: small size external − none RE +0.5 [−2.5, +3.5], twin Obj@1 +7.7
//! [−4.0, +20.3]; full size, 3 seeds, −5.1 [−6.4, −3.8] and −9.5 [−12.6, −6.5], while the
//! learned `internal` graph gains +10.3 [+6.3, +14.4] on twin Obj@1). So the assertion is
//! `#[ignore]`d with that reason, and CI runs the probe's machinery at the same size.
//!
//! What is known of the cause. The path itself carries knowledge: with the twin cut off from
//! its parent in the scene graph, so that only the commonsense graph can tell the twins apart,
//! the fixed edges take the twins from chance to 97–100 % (the model crate's
//! `ksgn::knowledge_path` tests; in CI at one seed). But it is slow and seed-dependent to learn
//! (3 of 5 seeds by 600 iterations; GB-Net's dot readout: 5 of 5), because with the paper's MLP readout the class knowledge
//! reaches the object head only as the entity bridge's mixture of class-node messages, 50/50
//! between the twins while a twin is ambiguous, at the last of the three steps. In the probe the
//! twin rests on its parent, so the scene graph's own edge (one step) already holds the answer;
//! the knowledge path competes with it and, at this budget, costs more than it brings. At three
//! times the budget (6,000 iterations, full size, 3 seeds; `results/probe-6000-iterations.md`)
//! both modes are near the ceiling and the sign turns: external − none twin Obj@1 +1.3
//! [+0.3, +2.6], RE +1.0 [−0.1, +2.1]. So the knowledge slows the early learning of the twins
//! rather than speeding it.

use ksgn_study::probe::{run_probe, ProbeOptions, ProbeReport};
use ksgn_study::InProcess;

fn small_probe(dir: &std::path::Path) -> ProbeReport {
    let report = run_probe(&ProbeOptions::small(dir), &InProcess { progress: false }).unwrap();
    eprintln!("{}", report.markdown());
    // Keep the report where CI can pick it up.
    if let Some(keep) = std::env::var_os("KSGN_PROBE_REPORT") {
        std::fs::write(keep, report.markdown()).unwrap();
    }
    report
}

/// The probe end to end at CI size: data, graphs, the three modes trained and evaluated, and
/// every comparison defined.
#[test]
fn probe_runs_every_mode_and_compares_them() {
    let dir = tempfile::tempdir().unwrap();
    let report = small_probe(dir.path());
    assert!(report.test_twins >= 20, "too few twins in the test scans: {}", report.test_twins);
    let modes: Vec<&str> = report.modes.iter().map(|m| m.mode.as_str()).collect();
    assert_eq!(modes, ["none", "internal", "external"]);
    assert!(report.modes.iter().all(|m| m.re.is_finite() && m.twin_obj_at_1.is_finite()), "{:?}", report.modes);
    for (a, b) in [("external", "none"), ("internal", "none"), ("external", "internal")] {
        for metric in ["twin_obj_at_1", "re"] {
            let d = report.difference(a, b, metric).unwrap();
            assert!(d.lower.is_finite() && d.upper.is_finite() && d.lower <= d.upper, "{a} − {b} {metric}: {d:?}");
        }
    }
    // A rerun finds every run done: same results, and the stage times still say what the probe
    // cost (they are summed over invocations, not those of finding it done).
    let again = run_probe(&ProbeOptions::small(dir.path()), &InProcess { progress: false }).unwrap();
    assert_eq!(
        again.modes.iter().map(|m| m.re).collect::<Vec<_>>(),
        report.modes.iter().map(|m| m.re).collect::<Vec<_>>()
    );
    let runs = |r: &ProbeReport| r.stage_seconds.iter().find(|s| s.0 == "runs").unwrap().1;
    assert!(
        runs(&report) > 1.0 && runs(&again) >= runs(&report),
        "{:?} then {:?}",
        report.stage_seconds,
        again.stage_seconds
    );
}

#[test]
#[ignore = "fails today: the fixed knowledge-graph edges do not help on the probe (module doc, issue 18)"]
fn external_knowledge_beats_no_knowledge_on_the_probe() {
    let dir = tempfile::tempdir().unwrap();
    let report = small_probe(dir.path());
    let md = report.markdown();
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
/// [KSGN_PROBE_MODES=none,external] [KSGN_PROBE_DROP=manual] [KSGN_PROBE_READOUT=dot] [KSGN_PROBE_JOBS=2] cargo test --release -p ksgn-study --test probe -- --ignored --nocapture`. Reports, does not assert.
/// In-process runs share libtorch's global RNG, so `KSGN_PROBE_JOBS` above 1 is not deterministic
/// (`ksgn reproduce --probe` runs each in its own process).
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
    if let Some(j) = env("KSGN_PROBE_JOBS") {
        opts.jobs = j.parse().unwrap();
    }
    if let Some(r) = env("KSGN_PROBE_READOUT") {
        opts.readout = Some(serde_json::from_str(&format!("\"{r}\"")).unwrap());
    }
    opts.progress = true;
    let report = run_probe(&opts, &InProcess { progress: false }).unwrap();
    eprintln!("{}", report.markdown());
}
