//! `ksgn table`: Table II and the ablation table from any evaluated runs (`ksgn_study::table`);
//! `ksgn plot`: their convergence plots (`ksgn_study::plots`).

use anyhow::Context;
use ksgn_vocab::formats::Split;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct TableArgs {
    /// Run directories (with config.toml), or folders holding them (searched recursively), e.g.
    /// `results/runs` or `run-a run-b run-c`. Each run must be evaluated on --split (`ksgn eval`).
    #[arg(long, num_args = 1.., required = true)]
    pub runs: Vec<PathBuf>,
    /// The split whose evaluation is tabulated (`<run>/eval-<split>/metrics.json`).
    #[arg(long, value_parser = crate::train::parse_split, default_value = "test")]
    pub split: Split,
    /// Published rows printed beside ours: `paper` (the paper's Table II, embedded), `none`, or a
    /// CSV file in the format of `crates/eval/data/paper_table2.csv`.
    #[arg(long, default_value = "paper")]
    pub reference: String,
    /// Also write table2.md, table2.csv, table2.tex, variants.md (every row side by side, the
    /// validation-selected row of each model marked, differences to SGFN's selected row) and
    /// (with KSGN runs) ablation.md here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &TableArgs) -> anyhow::Result<()> {
    let reference = match args.reference.as_str() {
        "paper" => ksgn_eval::paper_reference_rows(),
        "none" => Vec::new(),
        file => {
            let text = std::fs::read_to_string(file).with_context(|| format!("reading --reference {file}"))?;
            ksgn_eval::parse_paper_table2(&text).with_context(|| format!("parsing --reference {file}"))?
        }
    };
    let t = ksgn_study::table::tables_from_runs(&args.runs, args.split, &reference)?;
    for (dir, label, setting, seed) in &t.runs {
        eprintln!("[table] {}: {label}, {setting}, seed {seed}", dir.display());
    }
    println!("{}", t.table2_md);
    if let Some(abl) = &t.ablation_md {
        println!("\n## KSGN rows\n\n{abl}");
    }
    if let Some(out) = &args.out {
        ksgn_plumbing::create_dir_all(out)?;
        ksgn_plumbing::write_atomic(&out.join("table2.md"), t.table2_md.as_bytes())?;
        ksgn_plumbing::write_atomic(&out.join("table2.csv"), t.table2_csv.as_bytes())?;
        ksgn_plumbing::write_atomic(&out.join("table2.tex"), t.table2_tex.as_bytes())?;
        if let Some(abl) = &t.ablation_md {
            ksgn_plumbing::write_atomic(&out.join("ablation.md"), abl.as_bytes())?;
        }
        ksgn_plumbing::write_atomic(&out.join("variants.md"), t.variants_md.as_bytes())?;
        eprintln!("[table] wrote {}", out.display());
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Run directories (with config.toml), or folders holding them (searched recursively), as
    /// for `ksgn table`; runs of one row (model and graph) and setting are its seeds.
    #[arg(long, num_args = 1.., required = true)]
    pub runs: Vec<PathBuf>,
    /// Output directory of `<setting>-val-re.{png,svg}` and `<setting>-train-loss.{png,svg}`.
    #[arg(long, default_value = "plots")]
    pub out: PathBuf,
}

pub fn run_plot(args: &PlotArgs) -> anyhow::Result<()> {
    let (files, runs) = ksgn_study::plots::plots_from_runs(&args.runs, &args.out).context("plotting the runs")?;
    for (dir, label, setting, seed) in &runs {
        eprintln!("[plot] {}: {label}, {setting}, seed {seed}", dir.display());
    }
    for f in &files {
        println!("wrote {}", f.display());
    }
    Ok(())
}
