//! The benchmarks of the ksgn workspace, one module per section of BENCHMARKS.md, and [`run`],
//! the body of `ksgn bench`, which runs the chosen sections and writes the file.
//!
//! * [`synth`]: generation throughput and the statistics match (`ksgn-synth`).
//! * [`pointcloud`]: PLY parse and preprocessing throughput (`ksgn-pointcloud`).
//! * [`kg`]: ConceptNet and VG parse throughput, the default `build_external` (`ksgn-kg-build`).
//! * [`model`]: SGPN, SGFN and KSGN step times, PointNet GFLOP/s against the CPU peak (`ksgn-model`).
//! * [`profile`]: where a training step's time goes per model and component, with GFLOP/s.
//! * [`predict`]: inference latency and the online frame rate (`ksgn-predict`).
//! * [`resources`]: peak memory of `ksgn prep` and `ksgn predict` children (run from `ksgn`).
//!
//! Only the binary calls this crate, so, like the binary, it reports errors with `anyhow`.
//!
//! The model section runs each `--threads` count in a fresh `ksgn bench` child (hidden flag
//! `--child-out`), so one count's warm caches, allocator state and thread pools cannot reach the
//! next. BENCHMARKS.md is regenerated, on a quiet machine, with the one line
//!
//! ```text
//! cargo run --release -p ksgn -- bench --threads 1,2
//! ```

pub mod kg;
pub mod model;
pub mod pointcloud;
pub mod predict;
pub mod profile;
pub mod resources;
pub mod synth;

use anyhow::Context;
use ksgn_plumbing::machine;
use std::path::PathBuf;
use std::time::Instant;

/// The one command that regenerates BENCHMARKS.md (the crate doc and the file's header say it).
pub const REGENERATE: &str = "cargo run --release -p ksgn -- bench --threads 1,2";

/// The sections in the order BENCHMARKS.md has them.
pub const SECTIONS: [&str; 7] = ["synth", "pointcloud", "kg", "model", "profile", "predict", "resources"];

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Comma-separated sections to run (synth, pointcloud, kg, model, profile, predict, resources);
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
    /// Comma-separated libtorch thread counts; the model section measures each in its own
    /// process.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<i32>,
    /// Model section only at size a with quick widths and 3 timed runs (the profile section: 20
    /// timed steps): a smoke test of the
    /// bench in seconds, not a benchmark.
    #[arg(long)]
    pub quick: bool,
    /// Internal: run as the child that measures the model section at the one `--threads` count
    /// and writes its JSON here.
    #[arg(long, hide = true)]
    pub child_out: Option<PathBuf>,
    /// Device of the model section's whole-model rows: cpu (default), cuda, cuda:N or auto. The
    /// other sections and rows measure the CPU (their figures are against its measured peak).
    #[arg(long, default_value = "cpu")]
    pub device: ksgn_model::DeviceChoice,
}

/// The child of [`model_in_fresh_processes`]: one thread count, set before any tensor exists.
fn model_child(args: &BenchArgs, out: &std::path::Path) -> anyhow::Result<()> {
    let &[threads] = args.threads.as_slice() else {
        anyhow::bail!("a bench child measures one thread count, got --threads {:?}", args.threads);
    };
    tch::set_num_threads(threads);
    let run = model::measure(&model_options(args)?, threads);
    ksgn_plumbing::write_atomic(out, &serde_json::to_vec(&run)?)?;
    Ok(())
}

/// The model section's options: seed, quick, and the resolved `--device` (a GPU this machine
/// lacks is an error before anything is measured).
fn model_options(args: &BenchArgs) -> anyhow::Result<model::BenchOptions> {
    let cuda = match args.device.resolve()? {
        tch::Device::Cuda(i) => Some(i),
        _ => None,
    };
    Ok(model::BenchOptions { cuda, ..model::BenchOptions::new(args.seed as i64, args.quick) })
}

/// The model section: one child of this executable per thread count, then one Markdown section.
fn model_in_fresh_processes(args: &BenchArgs) -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("locating the ksgn executable")?;
    let dir = tempfile::tempdir().context("bench scratch folder")?;
    let mut runs = Vec::new();
    for &t in &args.threads {
        let out = dir.path().join(format!("model-{t}-threads.json"));
        let mut child = std::process::Command::new(&exe);
        child.args(["bench", "--only", "model", "--threads", &t.to_string(), "--seed", &args.seed.to_string()]);
        child.arg("--child-out").arg(&out).arg("--device").arg(args.device.to_string());
        if args.quick {
            child.arg("--quick");
        }
        eprintln!("[bench] model, {t} thread(s), fresh process ...");
        let status =
            child.status().with_context(|| format!("starting {} bench (model, {t} threads)", exe.display()))?;
        if !status.success() {
            anyhow::bail!("the model bench child for {t} thread(s) failed ({status})");
        }
        let bytes = std::fs::read(&out).with_context(|| format!("reading {}", out.display()))?;
        runs.push(
            serde_json::from_slice::<model::ThreadRun>(&bytes).with_context(|| format!("parsing {}", out.display()))?,
        );
    }
    Ok(model::render(&model_options(args)?, &runs))
}

/// Runs the wanted sections and writes their Markdown to `args.out`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if let Some(bad) = args.threads.iter().find(|&&t| t < 1) {
        anyhow::bail!("--threads {bad}: a thread count is at least 1");
    }
    if args.threads.is_empty() {
        anyhow::bail!("--threads needs at least one thread count");
    }
    args.device.resolve()?;
    if let Some(out) = &args.child_out {
        return model_child(args, out);
    }
    let wanted: Vec<&str> =
        if args.only.is_empty() { SECTIONS.to_vec() } else { args.only.iter().map(|s| s.as_str()).collect() };
    if let Some(bad) = wanted.iter().find(|s| !SECTIONS.contains(s)) {
        anyhow::bail!("unknown bench section '{bad}' (known: {})", SECTIONS.join(", "));
    }
    let load_start = machine::load_average();
    let tuning = ksgn_plumbing::numerics::process_tuning();
    let on = |v: Option<bool>| match v {
        Some(true) => "on",
        Some(false) => "off",
        None => "not set",
    };
    let mut flags = String::new();
    if !args.only.is_empty() {
        flags.push_str(&format!(" --only {}", wanted.join(",")));
    }
    flags.push_str(&format!(" --threads {}", args.threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(",")));
    if args.quick {
        flags.push_str(" --quick");
    }
    let mut doc = String::new();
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
            "model" => model_in_fresh_processes(args)?,
            "profile" => profile::run(&profile::ProfileOptions {
                seed: args.seed,
                threads: args.threads.clone(),
                steps: if args.quick { 20 } else { 200 },
                warmups: if args.quick { 5 } else { 20 },
                ..Default::default()
            })
            .context("training-step profile")?,
            "predict" => predict::run(&predict::BenchOptions {
                seed: args.seed,
                threads: args.threads.iter().map(|&t| t as usize).collect(),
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
    let header = format!(
        "# ksgn benchmarks\n\nRegenerate (on a quiet machine): `{REGENERATE}`.\n\nWritten by `ksgn bench{flags}` (seed {}) on {}. Every figure below was measured in that run; \
         ratios compare against a baseline measured in the same run.\n\n\
         Settings: flush-to-zero {}, heap-only allocations {} (`ksgn_plumbing::numerics`); precision fp32; \
         threads {} (the model section: one fresh process per count; the predict section: one process). \
         Load average at the start {load_start}, at the end {}.\n\n",
        args.seed,
        machine::describe(),
        on(tuning.map(|t| t.flush_denormals)),
        on(tuning.map(|t| t.heap_only_allocations)),
        args.threads.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(", "),
        machine::load_average()
    );
    doc.insert_str(0, &header);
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
        let args = BenchArgs {
            only: vec!["synth".into(), "gpu".into()],
            out: out.clone(),
            data: None,
            seed: 7,
            threads: vec![1, 2],
            quick: false,
            child_out: None,
            device: Default::default(),
        };
        let e = run(&args).unwrap_err().to_string();
        assert!(e.contains("unknown bench section 'gpu'") && e.contains(&SECTIONS.join(", ")), "{e}");
        // A GPU this machine lacks is refused before any section runs.
        if !tch::Cuda::is_available() {
            let gpu = BenchArgs { only: vec!["model".into()], device: ksgn_model::DeviceChoice::Cuda(0), ..args };
            let e = run(&gpu).unwrap_err().to_string();
            assert!(e.contains("--device cuda:0") && e.contains("no CUDA device"), "{e}");
        }
        assert!(!out.exists());
        assert!(!out.exists());
    }
}
