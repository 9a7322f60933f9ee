//! `ksgn bench`: runs every crate's benchmark section and writes BENCHMARKS.md.

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;

const SECTIONS: [&str; 6] = ["synth", "pointcloud", "kg", "model", "predict", "resources"];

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

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("{cpu}, {cores} cores")
}

/// The 1-minute load average, so that a reader can tell whether other work shared the cores.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(String::from))
        .unwrap_or_else(|| "unknown".into())
}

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
        machine(),
        load_average()
    );
    for s in wanted {
        eprintln!("[bench] {s} ...");
        let t = Instant::now();
        let section = match s {
            "synth" => ksgn_synth::bench::run(4, args.seed).context("synth bench")?,
            "pointcloud" => ksgn_pointcloud::bench::run(&ksgn_pointcloud::bench::BenchOptions {
                data_root: args.data.clone(),
                seed: args.seed,
                ..Default::default()
            })
            .context("pointcloud bench")?,
            "kg" => {
                ksgn_kg_build::bench::run(&ksgn_kg_build::bench::BenchConfig { seed: args.seed, ..Default::default() })
                    .context("knowledge-graph bench")?
            }
            "model" => ksgn_model::bench::run(&ksgn_model::bench::BenchOptions {
                seed: args.seed as i64,
                ..Default::default()
            }),
            "predict" => ksgn_predict::bench::run(&ksgn_predict::bench::BenchOptions {
                seed: args.seed,
                plot: Some(PathBuf::from("results/bench/predict_latency.png")),
                ..Default::default()
            })
            .context("predict bench")?,
            "resources" => crate::bench_resources::run(args.seed).context("resources bench")?,
            _ => unreachable!("checked above"),
        };
        eprintln!("[bench] {s} done in {:.0} s", t.elapsed().as_secs_f64());
        doc.push_str(section.trim_end());
        doc.push_str("\n\n");
    }
    doc.push_str(&format!("Load average at the end: {}.\n", load_average()));
    let tmp = args.out.with_extension("md.tmp");
    std::fs::write(&tmp, doc).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &args.out).with_context(|| format!("renaming to {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
