//! `ksgn synth` (write a synthetic 3RScan/3DSSG dataset) and `ksgn synth-stats` (fit the scene
//! statistics to a 3DSSG relationships file, or `--baselines`: how hard a prepared dataset is).
//! All work is in `ksgn-synth`.

use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// Dataset root to write (scan folders and the 3DSSG files)
    #[arg(long)]
    pub out: PathBuf,
    /// Size preset: small, default or full
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Number of scans (overrides the preset)
    #[arg(long)]
    pub scans: Option<usize>,
    /// Random seed (same seed, same files)
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// PLY encoding: ascii (as 3RScan v2) or binary (little-endian)
    #[arg(long, default_value = "ascii")]
    pub format: String,
    /// Scene statistics file (default: the committed statistics fitted to real 3DSSG)
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Real 3DSSG relationships.json (with objects) whose graphs get synthetic geometry
    #[arg(long)]
    pub blueprints: Option<PathBuf>,
    /// Also write N camera-sweep frames per scan (<scan>/sweep/frame-000NNN.ply)
    #[arg(long)]
    pub sweep_frames: Option<usize>,
    /// Write every room with its walls on the axes; by default each room is turned by a random
    /// angle about the vertical, as a real capture's frame lies (axis-aligned boxes depend on it)
    #[arg(long)]
    pub axis_aligned_rooms: bool,
    /// Hide the progress bar
    #[arg(long)]
    pub quiet: bool,
    /// Write the knowledge probe instead: twin classes that only their parent tells apart
    /// (ksgn_synth::probe; --preset small or full, `default` = small; --scans and --seed apply)
    #[arg(long, conflicts_with_all = ["stats", "blueprints", "sweep_frames", "axis_aligned_rooms"])]
    pub probe: bool,
}

pub fn run(args: &SynthArgs) -> anyhow::Result<()> {
    if args.probe {
        return run_probe(args);
    }
    let mut cfg = ksgn_synth::SynthConfig::preset(&args.preset)?;
    if let Some(n) = args.scans {
        cfg.scans = n;
    }
    cfg.seed = args.seed;
    cfg.ply_format = ply_format(&args.format)?;
    cfg.blueprints = args.blueprints.clone();
    cfg.sweep_frames = args.sweep_frames;
    cfg.turn_rooms = !args.axis_aligned_rooms;
    let stats = match &args.stats {
        Some(p) => {
            ksgn_synth::SceneStatistics::load(p).with_context(|| format!("loading scene statistics {}", p.display()))?
        }
        None => ksgn_synth::SceneStatistics::embedded(),
    };
    let rep = ksgn_synth::generate(&args.out, &stats, &cfg, !args.quiet)
        .with_context(|| format!("writing synthetic dataset to {}", args.out.display()))?;
    let m = &rep.stats_match;
    println!(
        "{} scans ({} already complete), {} points in {:.1} s -> {}\nstatistics match: class-frequency r = {:.3}, predicate-frequency r = {:.3}, objects per scan {:.1} (source {:.1})",
        rep.scans,
        rep.scans_skipped,
        rep.points,
        rep.seconds,
        args.out.display(),
        m.class_frequency_r,
        m.predicate_frequency_r,
        m.mean_objects_generated,
        m.mean_objects_source
    );
    println!(
        "tuples per scan {:.1} (source {:.1}); what stands near what: close-by pairs per class pair r = {:.3}",
        m.tuples_per_scan_generated, m.tuples_per_scan_source, m.proximity_r
    );
    let mix: Vec<String> = m
        .predicate_mix_generated
        .entries()
        .iter()
        .zip(m.predicate_mix_source.entries())
        .map(|((name, g), (_, s))| format!("{name} {:.1} % (source {:.1} %)", 100.0 * g, 100.0 * s))
        .collect();
    println!("predicate mix: {}", mix.join(", "));
    Ok(())
}

/// The `--format` value as a PLY encoding.
fn ply_format(name: &str) -> anyhow::Result<ksgn_synth::PlyFormat> {
    Ok(match name {
        "ascii" => ksgn_synth::PlyFormat::Ascii,
        "binary" | "binary_little_endian" => ksgn_synth::PlyFormat::BinaryLittleEndian,
        f => anyhow::bail!("unknown --format '{f}' (expected ascii or binary)"),
    })
}

/// `ksgn synth --probe`.
fn run_probe(args: &SynthArgs) -> anyhow::Result<()> {
    let size = if args.preset == "default" { "small" } else { args.preset.as_str() };
    let mut cfg = ksgn_synth::probe::ProbeConfig::preset(size)?;
    if let Some(n) = args.scans {
        cfg.scans = n;
    }
    cfg.seed = args.seed;
    cfg.ply_format = ply_format(&args.format)?;
    let rep = ksgn_synth::probe::generate_probe(&args.out, &cfg, !args.quiet)
        .with_context(|| format!("writing the knowledge probe to {}", args.out.display()))?;
    let twins: Vec<String> = rep.twins.iter().map(|(t, n)| format!("{t} {n}")).collect();
    println!(
        "knowledge probe: {} scans, {} points in {:.1} s -> {}\ntwin instances: {}",
        rep.scans,
        rep.points,
        rep.seconds,
        args.out.display(),
        twins.join(", ")
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct SynthStatsArgs {
    /// 3DSSG relationships*.json with per-scan objects (e.g. relationships_train.json)
    #[arg(long, required_unless_present = "baselines", conflicts_with = "baselines")]
    pub relationships: Option<PathBuf>,
    /// Statistics file to write (compact JSON); with --baselines the folder that gets
    /// baselines.md, baselines.csv and box_nn_per_class.csv (the 1-NN's hits per class)
    #[arg(long)]
    pub out: PathBuf,
    /// Instead: how hard a prepared dataset is (box-size 1-NN, class-prior and geometry-only
    /// predicate baselines, trained on its train split, scored on its test split)
    #[arg(long, requires = "data")]
    pub baselines: bool,
    /// With --baselines: the prep cache folder (`ksgn prep`'s output, with manifest.json)
    #[arg(long)]
    pub data: Option<PathBuf>,
}

pub fn run_stats(args: &SynthStatsArgs) -> anyhow::Result<()> {
    if args.baselines {
        let data = args.data.as_ref().expect("clap requires --data with --baselines");
        if !data.join("manifest.json").is_file() {
            anyhow::bail!(
                "{}: not a prep cache folder (no manifest.json); run `ksgn prep --data <dataset>` and pass the \
                 cache folder it prints",
                data.display()
            );
        }
        let b = ksgn_synth::baselines::prepared_baselines(data)
            .with_context(|| format!("computing the baselines of {}", data.display()))?;
        b.write(&args.out, &data.display().to_string())
            .with_context(|| format!("writing the baselines to {}", args.out.display()))?;
        print!("{}", b.markdown(&data.display().to_string()));
        println!("written to {}", args.out.display());
        return Ok(());
    }
    let rel = args.relationships.as_ref().expect("clap requires --relationships without --baselines");
    let s = ksgn_synth::fit_statistics(rel).with_context(|| format!("fitting statistics to {}", rel.display()))?;
    s.save(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    print!("{}", s.summary());
    println!("written to {}", args.out.display());
    Ok(())
}
