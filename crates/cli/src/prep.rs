//! `ksgn prep`: preprocess a 3RScan + 3DSSG dataset root into the cached training samples.

use anyhow::Context;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use ksgn_pointcloud::cache::prepare_with_threads;
use ksgn_pointcloud::config::{EdgeRule, PrepConfig};
use ksgn_pointcloud::drops::DropPolicy;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct PrepArgs {
    /// The 3RScan root (`--scans` is the same flag): `<root>/<scan_id>/labels.instances.annotated.v2.ply`,
    /// `semseg.v2.json` and `3RScan.json`; also the 3DSSG files (`relationships.json` or
    /// `relationships_{train,validation}.json`, split lists) unless --annotations names their folder.
    #[arg(long, visible_alias = "scans")]
    pub data: PathBuf,
    /// The 3DSSG root, when it is not the 3RScan root (the downloads unpack separately).
    #[arg(long)]
    pub annotations: Option<PathBuf>,
    /// Label setting: o160r26, o27r7 or scannet20.
    #[arg(long, default_value = "o160r26")]
    pub setting: ksgn_vocab::Setting,
    /// Cache folder (default `<data>/.ksgn-cache`).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Points sampled per object.
    #[arg(long, default_value_t = 128)]
    pub points: usize,
    /// Points sampled per union cloud of an edge.
    #[arg(long, default_value_t = 256)]
    pub union_points: usize,
    /// Candidate-edge rule: `distance` (min point distance < 0.5 m, the paper) or `bbox`
    /// (AABBs grown by 0.5 m overlap, 3DSSG).
    #[arg(
        long,
        default_value = "distance",
        value_parser = PossibleValuesParser::new(EdgeRule::NAMES).try_map(|name| name.parse::<EdgeRule>())
    )]
    pub edge_rule: EdgeRule,
    /// Distance (distance rule) or box margin (bbox rule) in metres.
    #[arg(long, default_value_t = 0.5)]
    pub edge_m: f32,
    /// Add rgb point channels.
    #[arg(long)]
    pub rgb: bool,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub limits: crate::limits::LimitArgs,
    /// Refuse the run if any input record (vertex, relationship) would be dropped.
    #[arg(long)]
    pub strict: bool,
    /// Accept scans that lose more than half of their relationships (refused by default).
    #[arg(long)]
    pub allow_lossy: bool,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: &PrepArgs) -> anyhow::Result<()> {
    let cfg = PrepConfig {
        setting: args.setting,
        points_per_object: args.points,
        points_per_union: args.union_points,
        edge_rule: args.edge_rule.with_metres(args.edge_m),
        use_rgb: args.rgb,
        seed: args.seed,
        limits: args.limits.limits(),
        ..PrepConfig::default()
    };
    let cache = args.cache.clone().unwrap_or_else(|| args.data.join(".ksgn-cache"));
    let policy = DropPolicy { strict: args.strict, allow_lossy: args.allow_lossy };
    let roots = ksgn_pointcloud::cache::DatasetRoots::new(&args.data, args.annotations.as_deref());
    let ds = prepare_with_threads(&roots, &cfg, &cache, !args.quiet, args.threads, policy)
        .with_context(|| format!("preprocessing {}", args.data.display()))?;
    print!("{}", ds.summary);
    println!("cache: {}", ds.dir.display());
    Ok(())
}

/// `ksgn check-data`: verify a download before anything trains (`ksgn_pointcloud::check`).
#[derive(clap::Args, Debug)]
pub struct CheckDataArgs {
    /// The 3RScan root (scan folders, `3RScan.json`); `--data` is the same flag.
    #[arg(long, visible_alias = "data")]
    pub scans: PathBuf,
    /// The 3DSSG root (relationships files, split lists), when it is not the 3RScan root.
    #[arg(long)]
    pub annotations: Option<PathBuf>,
    /// Also write the check as JSON here (per split, and per scan: files, rescan, relationship count).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run_check(args: &CheckDataArgs) -> anyhow::Result<()> {
    let roots = ksgn_pointcloud::cache::DatasetRoots::new(&args.scans, args.annotations.as_deref());
    let check = ksgn_pointcloud::check::check_data(&roots)
        .with_context(|| format!("checking the dataset in {}", args.scans.display()))?;
    print!("{check}");
    if let Some(path) = &args.json {
        ksgn_plumbing::write_atomic(path, serde_json::to_string_pretty(&check)?.as_bytes())?;
    }
    if !check.problems.is_empty() {
        anyhow::bail!("{} problem(s) in the dataset (listed above)", check.problems.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{EdgeRule, PrepArgs};
    use clap::Parser;

    #[derive(Parser)]
    struct Prep {
        #[command(flatten)]
        args: PrepArgs,
    }

    #[test]
    fn edge_rule_flag_is_an_edge_rule_and_an_unknown_one_is_refused() {
        let parse = |rule: &[&str]| Prep::try_parse_from([&["prep", "--data", "d"][..], rule].concat());
        assert_eq!(parse(&[]).unwrap().args.edge_rule, EdgeRule::default());
        assert_eq!(
            parse(&["--edge-rule", "bbox"]).unwrap().args.edge_rule.with_metres(0.5),
            EdgeRule::BBoxOverlap { margin_m: 0.5 }
        );
        let e = parse(&["--edge-rule", "box"]).err().unwrap().to_string();
        assert!(e.contains("'box'") && e.contains("distance") && e.contains("bbox"), "{e}");
    }
}
