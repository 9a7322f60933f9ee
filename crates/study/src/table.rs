//! `ksgn table`: Table II and the ablation table from any finished, evaluated runs (hand-made
//! `ksgn train` + `ksgn eval` runs, a study's `runs/`, runs from several machines), with the same
//! renderers as the study ([`ksgn_eval::table2_markdown`] and friends).
//!
//! A row is a run's identity ([`crate::identity::run_identity`], the study's label, read from
//! each run's `config.toml`); runs of one row and setting are its seeds (mean ± SD). The four rows of the
//! paper's Table II go into Table II; every KSGN row goes into the ablation table.

use crate::{Result, StudyError};
use ksgn_eval::{Metrics, ReferenceRow, RunResult};
use ksgn_model::ModelKind;
use ksgn_run::TrainConfig;
use ksgn_vocab::formats::Split;
use std::path::{Path, PathBuf};

/// The rendered tables, and which run went into which row.
#[derive(Debug)]
pub struct RunTables {
    pub table2_md: String,
    pub table2_csv: String,
    pub table2_tex: String,
    /// `None` without KSGN runs.
    pub ablation_md: Option<String>,
    /// Every row side by side with the validation-selected row of each model
    /// ([`crate::variants`]).
    pub variants_md: String,
    /// (run directory, row label, setting, seed), in the order found.
    pub runs: Vec<(PathBuf, String, ksgn_vocab::Setting, u64)>,
}

/// Run directories under `dirs`: each one that holds a `config.toml` is a run; any other folder
/// is searched (sorted, depth first) for them, so `results/runs` or a study's `runs/o160r26`
/// work as well as a list of run folders.
pub fn find_runs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        if dir.join("config.toml").is_file() {
            out.push(dir.to_path_buf());
            return Ok(());
        }
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(ksgn_plumbing::IoError::at(dir))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        entries.sort();
        for e in entries {
            walk(&e, out)?;
        }
        Ok(())
    }
    let mut runs = Vec::new();
    for d in dirs {
        if !d.is_dir() {
            return Err(StudyError::Table(format!("{}: not a directory", d.display())));
        }
        let before = runs.len();
        walk(d, &mut runs)?;
        if runs.len() == before {
            return Err(StudyError::Table(format!(
                "{}: no run directory (a folder with config.toml) in it",
                d.display()
            )));
        }
    }
    Ok(runs)
}

/// A run found under the folders given, with the row it belongs to.
#[derive(Debug, Clone)]
pub struct LabelledRun {
    pub dir: PathBuf,
    pub config: TrainConfig,
    /// Its row: [`crate::identity::run_identity`]'s label.
    pub label: String,
}

/// Every run under `dirs` ([`find_runs`]) with its row, in the order found; two runs of one
/// row, setting and seed are an error (a row cannot take a seed twice). `ksgn table` and
/// `ksgn plot` group runs by this.
pub fn labelled_runs(dirs: &[PathBuf]) -> Result<Vec<LabelledRun>> {
    let mut runs = Vec::new();
    let mut seen = std::collections::BTreeMap::new();
    for dir in find_runs(dirs)? {
        let config = TrainConfig::load(&dir.join("config.toml"))?;
        let label = crate::identity::run_identity(&config).label;
        if let Some(other) = seen.insert((label.clone(), config.setting, config.seed), dir.clone()) {
            return Err(StudyError::Table(format!(
                "{} and {} are both {label}, {}: one row cannot take seed {} twice",
                other.display(),
                dir.display(),
                config.setting,
                config.seed
            )));
        }
        runs.push(LabelledRun { dir, config, label });
    }
    Ok(runs)
}

/// A row's place: the study's rows first, in its order (Table II, then the ablation), then
/// every other row (by label, where the caller sorts).
pub(crate) fn row_rank(label: &str) -> usize {
    let study_rows: Vec<String> = crate::study_runs(crate::Ablation::Full).into_iter().map(|r| r.label).collect();
    study_rows.iter().position(|r| r == label).unwrap_or(study_rows.len())
}

/// The tables of the runs under `dirs`, from each run's evaluation on `split`
/// (`<run>/eval-<split>/metrics.json`, written by `ksgn eval`); `reference` rows are printed
/// beside ours in Table II (empty: none).
pub fn tables_from_runs(dirs: &[PathBuf], split: Split, reference: &[ReferenceRow]) -> Result<RunTables> {
    let mut results = Vec::new();
    let mut runs = Vec::new();
    let mut variants = Vec::new();
    for LabelledRun { dir: run, config: cfg, label } in labelled_runs(dirs)? {
        let metrics_path = run.join(format!("eval-{}", split.name())).join("metrics.json");
        if !metrics_path.is_file() {
            return Err(StudyError::Table(format!(
                "{}: not evaluated on the {} split (no {}); run `ksgn eval --checkpoint {} --split {}`",
                run.display(),
                split.name(),
                metrics_path.display(),
                run.display(),
                split.name()
            )));
        }
        let metrics = Metrics::read_json(&metrics_path)?;
        runs.push((run.clone(), label.clone(), cfg.setting, cfg.seed));
        let family = match &cfg.model {
            ksgn_model::ModelConfig::Ksgn(k) => format!("KSGN {:?}", k.kg_mode),
            m => m.kind().name().to_string(),
        };
        let result = RunResult { model: label.clone(), setting: cfg.setting, seed: cfg.seed, metrics };
        variants.push(crate::variants::VariantRun { dir: run.clone(), label, family, result: result.clone() });
        results.push((cfg.model.kind(), result));
    }
    // Rows in the study's order (the renderers keep the order of first appearance; rows the
    // study does not train after its own, by label), seeds in ascending order (so the means and
    // SDs sum as the study's do).
    let paper_rows: Vec<String> = crate::study_runs(crate::Ablation::Off).into_iter().map(|r| r.label).collect();
    results.sort_by(|(_, a), (_, b)| {
        (row_rank(&a.model), &a.model, a.setting.name(), a.seed).cmp(&(
            row_rank(&b.model),
            &b.model,
            b.setting.name(),
            b.seed,
        ))
    });
    let main: Vec<RunResult> =
        results.iter().filter(|(_, r)| paper_rows.contains(&r.model)).map(|(_, r)| r.clone()).collect();
    let ksgn: Vec<RunResult> = results.iter().filter(|(k, _)| *k == ModelKind::Ksgn).map(|(_, r)| r.clone()).collect();
    let note = format!(
        "Tables of {} run(s) given to `ksgn table`, evaluated on the {} split; each run's data are what its config.toml names.",
        runs.len(),
        split.name()
    );
    Ok(RunTables {
        table2_md: ksgn_eval::table2_markdown(&main, reference, &note),
        table2_csv: ksgn_eval::table2_csv(&main, reference),
        table2_tex: ksgn_eval::table2_latex(&main, reference, &note),
        ablation_md: (!ksgn.is_empty()).then(|| ksgn_eval::ablation_markdown(&ksgn)),
        variants_md: crate::variants::variants_markdown(&variants)?,
        runs,
    })
}
