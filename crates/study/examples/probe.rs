//! The knowledge probe at a chosen size, for investigation (the study runs it with
//! `ksgn reproduce --probe`); prints the report:
//!
//! ```sh
//! KSGN_PROBE_OUT=dir [KSGN_PROBE_SIZE=full|small] [KSGN_PROBE_SEEDS=3] [KSGN_PROBE_ITERATIONS=2000] \
//!   [KSGN_PROBE_MODES=none,external] [KSGN_PROBE_DROP=manual] [KSGN_PROBE_READOUT=dot] \
//!   [KSGN_PROBE_DEEP=1] [KSGN_PROBE_JOBS=2] cargo run --release -p ksgn-study --example probe
//! ```
//!
//! In-process runs share libtorch's global RNG, so `KSGN_PROBE_JOBS` above 1 is not deterministic
//! (`ksgn reproduce --probe` runs each in its own process).

use ksgn_study::probe::{run_probe, ProbeOptions};
use ksgn_study::InProcess;

fn main() {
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
    opts.deep_supervision = env("KSGN_PROBE_DEEP").is_some_and(|v| v == "1");
    opts.progress = true;
    let report = run_probe(&opts, &InProcess { progress: false }).unwrap();
    eprintln!("{}", report.markdown());
}
