//! `ksgn prep`: preprocess a 3RScan + 3DSSG dataset root into the cached training samples.

use anyhow::Context;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use ksgn_pointcloud::cache::prepare_with_threads;
use ksgn_pointcloud::config::{EdgeRule, PrepConfig};
use ksgn_pointcloud::drops::DropPolicy;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct PrepArgs {
    /// Dataset root: `<root>/<scan_id>/labels.instances.annotated.v2.ply` + `semseg.v2.json`, and
    /// `relationships.json`, split files or `3RScan.json` at the root.
    #[arg(long)]
    pub data: PathBuf,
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
    let ds = prepare_with_threads(&args.data, &cfg, &cache, !args.quiet, args.threads, policy)
        .with_context(|| format!("preprocessing {}", args.data.display()))?;
    print!("{}", ds.summary);
    println!("cache: {}", ds.dir.display());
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
