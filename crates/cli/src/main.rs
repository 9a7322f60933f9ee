//! `ksgn`: the thin command-line front of the workspace. Each subcommand module parses its flags
//! and forwards to a library crate; no pipeline logic lives here.

mod kg;
mod limits;
mod predict;
mod prep;
mod synth;
mod table;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ksgn",
    version,
    about = "3D scene graph prediction on point clouds with commonsense knowledge graphs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write a synthetic dataset in the exact 3RScan/3DSSG layout.
    Synth(synth::SynthArgs),
    /// Fit the synthetic generator's scene statistics to a 3DSSG relationships file.
    SynthStats(synth::SynthStatsArgs),
    /// Preprocess a 3RScan/3DSSG dataset into cached training samples.
    Prep(prep::PrepArgs),
    /// Check a 3RScan + 3DSSG download (files, splits, annotations) before anything trains.
    CheckData(prep::CheckDataArgs),
    /// Build the commonsense knowledge graph (external, internal or dataset statistics).
    Kg(kg::KgArgs),
    /// Train SGPN, SGFN or KSGN.
    Train(train::TrainArgs),
    /// Evaluate a trained run on whole scans.
    Eval(train::EvalArgs),
    /// Run the whole Table II study: data, prep, knowledge graphs, 4 models × 2 settings × --seeds
    /// runs, tables, plots.
    Reproduce(train::ReproduceArgs),
    /// Table II and the ablation table from any evaluated runs (yours, a study's, several machines').
    Table(table::TableArgs),
    /// Convergence plots (validation RE, training loss; mean over seeds with a min–max band) of any runs.
    Plot(table::PlotArgs),
    /// Predict the scene graph of a scan (one-shot or online over growing frames).
    Predict(predict::PredictArgs),
    /// Run the benchmarks and write BENCHMARKS.md.
    #[cfg(feature = "bench")]
    Bench(ksgn_bench::BenchArgs),
    /// Print the label sets of a setting (classes and predicates) as JSON.
    Vocab {
        /// o160r26, o27r7 or scannet20
        #[arg(long, default_value = "o160r26")]
        setting: ksgn_vocab::Setting,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    if matches!(cli.command, Command::Train(_) | Command::Reproduce(_)) {
        // Ctrl-C / SIGTERM: the run saves its last checkpoint and stops (see `train::Interrupted`).
        ksgn_plumbing::interrupt::install();
    }
    match cli.command {
        Command::Synth(a) => synth::run(&a),
        Command::SynthStats(a) => synth::run_stats(&a),
        Command::Prep(a) => prep::run(&a),
        Command::CheckData(a) => prep::run_check(&a),
        Command::Kg(a) => kg::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Eval(a) => train::run_eval(&a),
        Command::Reproduce(a) => train::run_reproduce(&a),
        Command::Table(a) => table::run(&a),
        Command::Plot(a) => table::run_plot(&a),
        Command::Predict(a) => predict::run(&a),
        #[cfg(feature = "bench")]
        Command::Bench(a) => ksgn_bench::run(&a),
        Command::Vocab { setting } => {
            let l = setting.labels();
            let preds: Vec<_> = (0..l.n_predicates()).map(|k| l.predicate_name(k)).collect();
            let v = serde_json::json!({"setting": setting.name(), "classes": l.classes, "predicates": preds});
            println!("{}", serde_json::to_string_pretty(&v)?);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    // Before any thread exists, so libtorch's and rayon's workers inherit it.
    let tuning = match ksgn_plumbing::numerics::tune_process() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // A write past `ulimit -f` then fails with EFBIG, which the error path reports with the file,
    // instead of SIGXFSZ killing the process without a word.
    // SAFETY: installs no handler; SIG_IGN only changes this process's (and children's) disposition.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    // Output piped into a reader that stops (`ksgn vocab | head -1`) ends ksgn quietly, as it
    // ends any Unix tool, instead of a panic in `println!`; files are written atomically, so
    // nothing is left half-written.
    // SAFETY: as above, the default disposition, no handler.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    if std::env::var_os("KSGN_REPORT_TUNING").is_some() {
        // For tests and benchmark logs: what this process runs with.
        eprintln!(
            "ksgn process tuning: flush_denormals={} heap_only_allocations={}",
            tuning.flush_denormals, tuning.heap_only_allocations
        );
    }
    let code = match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<train::Interrupted>().is_some() => {
            eprintln!("{e:#}");
            ExitCode::from(130) // the shell's code for "ended by SIGINT"
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            // The library does not spell flags; a lossy scan can reach here from prep, train, eval
            // or reproduce, and only prep has the flag that accepts it.
            if e.chain().any(|c| matches!(c.downcast_ref(), Some(ksgn_pointcloud::PrepError::LossyScan { .. }))) {
                eprintln!(
                    "hint: `ksgn prep --allow-lossy` accepts such scans (other commands then take its cache folder as --data)"
                );
            }
            ExitCode::from(2)
        }
    };
    ksgn_plumbing::machine::report_peak_rss();
    code
}
