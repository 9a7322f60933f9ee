//! `ksgn predict`: the scene graph of one scan (or, with `--online`, of a growing sweep) from a
//! trained run. Parses flags and forwards to `ksgn_predict`.

use anyhow::Context;
use ksgn_predict::render::DotBinary;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct PredictArgs {
    /// Training run directory (with config.toml and checkpoints/).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// A 3RScan scan folder (labels.instances.annotated.v2.ply) or a PLY with x, y, z and a
    /// per-vertex instance id. With --online: names the scene (optional).
    #[arg(long, required_unless_present = "online")]
    pub scan: Option<PathBuf>,
    /// Name of the per-vertex instance-id property of the PLY.
    #[arg(long, default_value = "objectId")]
    pub instance_property: String,
    /// Output directory (scene_graph.json, triplets.txt, scene_graph.dot/.svg/.png, scan_by_class.ply
    /// and its legend).
    #[arg(long)]
    pub out: PathBuf,
    /// A triplet is reported iff its predicate score is at least this.
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f32,
    /// Online mode: consume the growing partial scans in --frames and update the graph per frame
    /// (also writes online_frames.tsv, the per-frame timings, and online_graphs.jsonl, one graph
    /// per frame and line). Without --scan the scene is named after the folder holding --frames.
    #[arg(long, requires = "frames")]
    pub online: bool,
    /// Directory of frame PLYs (frame-000NNN.ply, each the points seen so far), for --online.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Render the SVG with Graphviz `dot` when it is on PATH (auto) or always with the built-in
    /// renderer (never).
    #[arg(long, default_value = "auto")]
    pub dot_binary: DotBinary,
    /// Fail unless the checkpoint is of this setting (o160r26, o27r7, scannet20).
    #[arg(long)]
    pub setting: Option<ksgn_vocab::Setting>,
    /// Fail unless the checkpoint is of this model.
    #[arg(long, value_enum, ignore_case = true)]
    pub model: Option<ksgn_model::ModelKind>,
    /// libtorch threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Inference precision: fp32, or bf16 weights and activations (fast only on CPUs with a bf16
    /// GEMM: AVX-512-BF16 or AMX; elsewhere libtorch's fallback is far slower than fp32).
    #[arg(long, value_enum, default_value_t = ksgn_model::Precision::Fp32)]
    pub precision: ksgn_model::Precision,
    /// Device: cpu (default: the committed results and every bit-for-bit check are CPU runs),
    /// cuda or cuda:N (an error when libtorch sees no such GPU), or auto (the first GPU if any).
    #[arg(long, default_value = "cpu")]
    pub device: ksgn_model::DeviceChoice,
    #[command(flatten)]
    pub limits: crate::limits::LimitArgs,
    /// Do not print the triplets (or online mode's per-frame lines) on stdout.
    #[arg(long)]
    pub quiet: bool,
    /// Print the triplets on stdout also on a terminal (they are always in triplets.txt, and
    /// printed when stdout is a file or a pipe).
    #[arg(long, conflicts_with = "quiet")]
    pub verbose: bool,
}

/// Whether the triplet lines go to stdout: asked for, or stdout is being written to a file or
/// a pipe; a terminal gets the summary only (a scan's triplets run to hundreds of lines).
fn prints_triplets(args: &PredictArgs, stdout_is_terminal: bool) -> bool {
    !args.quiet && (args.verbose || !stdout_is_terminal)
}

pub fn run(args: &PredictArgs) -> anyhow::Result<()> {
    let req = ksgn_predict::pipeline::PredictRequest {
        run_dir: args.checkpoint.clone(),
        scan: args.scan.clone(),
        instance_property: args.instance_property.clone(),
        limits: args.limits.limits(),
        out: args.out.clone(),
        threshold: args.threshold,
        frames: if args.online { args.frames.clone() } else { None },
        dot_binary: args.dot_binary,
        expect: ksgn_run::Expect { setting: args.setting, model: args.model },
        threads: args.threads,
        precision: args.precision,
        device: args.device,
    };
    let print_lines = prints_triplets(args, std::io::IsTerminal::is_terminal(&std::io::stdout()));
    let summary = ksgn_predict::pipeline::run_request(&req, |line| {
        if print_lines {
            print!("{line}");
        }
    })
    .with_context(|| format!("ksgn predict with run {}", args.checkpoint.display()))?;
    eprintln!("{summary}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{prints_triplets, PredictArgs};
    use clap::Parser;

    #[derive(Parser)]
    struct Predict {
        #[command(flatten)]
        args: PredictArgs,
    }

    #[test]
    fn triplets_reach_a_terminal_only_with_verbose() {
        let parse = |extra: &[&str]| {
            Predict::try_parse_from(
                [&["predict", "--checkpoint", "r", "--scan", "s", "--out", "o"][..], extra].concat(),
            )
        };
        let plain = parse(&[]).unwrap().args;
        assert!(!prints_triplets(&plain, true), "a terminal gets the summary only");
        assert!(prints_triplets(&plain, false), "a file or pipe gets the triplets");
        assert!(prints_triplets(&parse(&["--verbose"]).unwrap().args, true));
        assert!(!prints_triplets(&parse(&["--quiet"]).unwrap().args, false));
        assert!(parse(&["--quiet", "--verbose"]).is_err());
    }
}
