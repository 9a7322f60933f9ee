//! The benchmarks of the ksgn workspace, one module per section of BENCHMARKS.md, and [`run`],
//! the body of `ksgn bench`, which runs the chosen sections and writes the file.
//!
//! * [`synth`]: generation throughput and the statistics match (`ksgn-synth`).
//! * [`pointcloud`]: PLY parse and preprocessing throughput (`ksgn-pointcloud`).
//! * [`kg`]: ConceptNet and VG parse throughput, the default `build_external` (`ksgn-kg-build`).
//! * [`model`]: SGPN, SGFN and KSGN step times, PointNet GFLOP/s against the CPU peak (`ksgn-model`).
//! * [`predict`]: inference latency and the online frame rate (`ksgn-predict`).
//! * [`resources`]: peak memory of `ksgn prep` and `ksgn predict` children (run from `ksgn`).
//!
//! Only the binary calls this crate, so, like the binary, it reports errors with `anyhow`.

pub mod kg;
pub mod model;
pub mod pointcloud;
pub mod predict;
pub mod resources;
pub mod synth;

use anyhow::Context;
use ksgn_plumbing::machine;
use std::path::PathBuf;
use std::time::Instant;

/// The sections in the order BENCHMARKS.md has them.
pub const SECTIONS: [&str; 6] = ["synth", "pointcloud", "kg", "model", "predict", "resources"];

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Comma-separated sections to run (synth, pointcloud, kg, model, predict, resources);
    /// default all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Output Markdown file.
    #[arg(long, default_value = "BENCHMARKS.md")]
    pub out: PathBuf,
    /// A synthetic dataset root for the preprocessing bench (default: scans generated on the fly).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Seed of every generated input.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
}

/// Runs the wanted sections and writes their Markdown to `args.out`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let wanted: Vec<&str> =
        if args.only.is_empty() { SECTIONS.to_vec() } else { args.only.iter().map(|s| s.as_str()).collect() };
    if let Some(bad) = wanted.iter().find(|s| !SECTIONS.contains(s)) {
        anyhow::bail!("unknown bench section '{bad}' (known: {})", SECTIONS.join(", "));
    }
    let mut doc = format!(
        "# ksgn benchmarks\n\nWritten by `ksgn bench{}` (seed {}) on {}. Every figure below was measured in that run; \
         ratios compare against a baseline measured in the same run. Load average at the start: {}.\n\n",
        if args.only.is_empty() { String::new() } else { format!(" --only {}", wanted.join(",")) },
        args.seed,
        machine::describe(),
        machine::load_average()
    );
    for s in wanted {
        eprintln!("[bench] {s} ...");
        let t = Instant::now();
        let section = match s {
            "synth" => synth::run(4, args.seed).context("synth bench")?,
            "pointcloud" => pointcloud::run(&pointcloud::BenchOptions {
                data_root: args.data.clone(),
                seed: args.seed,
                ..Default::default()
            })
            .context("pointcloud bench")?,
            "kg" => {
                kg::run(&kg::BenchConfig { seed: args.seed, ..Default::default() }).context("knowledge-graph bench")?
            }
            "model" => model::run(&model::BenchOptions { seed: args.seed as i64, ..Default::default() }),
            "predict" => predict::run(&predict::BenchOptions {
                seed: args.seed,
                plot: Some(PathBuf::from("results/bench/predict_latency.png")),
                ..Default::default()
            })
            .context("predict bench")?,
            "resources" => resources::run(args.seed).context("resources bench")?,
            _ => unreachable!("checked above"),
        };
        eprintln!("[bench] {s} done in {:.0} s", t.elapsed().as_secs_f64());
        doc.push_str(section.trim_end());
        doc.push_str("\n\n");
    }
    doc.push_str(&format!("Load average at the end: {}.\n", machine::load_average()));
    ksgn_plumbing::write_atomic(&args.out, doc.as_bytes())?;
    println!("wrote {}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_section_is_refused_before_anything_runs() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("BENCHMARKS.md");
        let args = BenchArgs { only: vec!["synth".into(), "gpu".into()], out: out.clone(), data: None, seed: 7 };
        let e = run(&args).unwrap_err().to_string();
        assert!(e.contains("unknown bench section 'gpu'") && e.contains(&SECTIONS.join(", ")), "{e}");
        assert!(!out.exists());
    }
}
