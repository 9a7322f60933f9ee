//! The knowledge probe. KSGN with the probe's external graph should beat
//! KSGN without a graph on the twin classes' Obj@1 and on RE, with a scene-level paired
//! bootstrap interval above 0; a failure means the knowledge path is broken or too weak.
//!
//! Two tests: the probe's machinery at its small size (three modes, every comparison defined, a
//! rerun finds the runs done), and the verdict at the study's data size with one seed.
//!
//! What the verdict needs: deep supervision (`ksgn_model::ksgn::Config::deep_supervision`, in
//! both modes). Trained as the study trains KSGN (only the output supervised), the external
//! graph does not beat no graph (full size, 3 seeds, 2,000 iterations, `results/probe.md`: twin
//! Obj@1 −14.7 [−17.4, −12.1], RE −6.5), nor with GB-Net's dot readout (−25.2, RE −18.5), nor
//! with the rule edges left out (−13.4) or the predicate categories left out (−10.1): every fixed
//! edge slows the learning, and the rules carry nothing measurable. The bridges are built from
//! the readout of the initial states and of each step, which only the output's loss trains;
//! GB-Net seeds its entity bridge from a trained detector. With every bridge-building readout
//! supervised, the same comparison (3 seeds, `results/probe-deep-supervision.md`) gives twin
//! Obj@1 +29.7 [+25.4, +34.5] and RE +4.7 [+2.7, +6.7], and the learned internal graph closes
//! part of the gap on the twins (+20.3 [+16.6, +24.1] over none). At the small size (600
//! iterations) no mode learns the twins, so the verdict runs at the full data size.

use ksgn_model::KgMode;
use ksgn_study::probe::{run_probe, ProbeOptions, ProbeReport};
use ksgn_study::InProcess;

/// In-process runs share libtorch's global RNG: the probes of this file run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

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
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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

/// The verdict, at the study's data size with one seed and 2,000 iterations (about two minutes):
/// with deep supervision in both modes the external graph beats no graph on twin Obj@1 and on
/// RE, intervals above 0 (measured, seed 1: twin Obj@1 98.4 against 57.1, RE 63.4 against
/// 60.4). Without deep supervision it does not (module doc), and this test would fail.
#[test]
fn external_knowledge_beats_no_knowledge_on_the_probe() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let opts = ProbeOptions {
        seeds: 1,
        modes: vec![KgMode::None, KgMode::External],
        deep_supervision: true,
        ..ProbeOptions::full(dir.path())
    };
    let report = run_probe(&opts, &InProcess { progress: false }).unwrap();
    let md = report.markdown();
    eprintln!("{md}");
    assert!(md.contains("with deep supervision in every mode"), "{md}");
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
    assert!(report.external_beats_none());
}
