//! `ksgn table`: Table II and the ablation table from any finished, evaluated runs (hand-made
//! `ksgn train` + `ksgn eval` runs, a study's `runs/`, runs from several machines), with the same
//! renderers as the study ([`ksgn_eval::table2_markdown`] and friends).
//!
//! A row is a model with its knowledge-graph variant ([`row_label`], read from each run's
//! `config.toml`); runs of one row and setting are its seeds (mean ± SD). The four rows of the
//! paper's Table II go into Table II; every KSGN row goes into the ablation table.

use crate::{Result, StudyError};
use ksgn_eval::{Metrics, ReferenceRow, RunResult};
use ksgn_model::{KgMode, ModelConfig, ModelKind};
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
    /// (run directory, row label, setting, seed), in the order found.
    pub runs: Vec<(PathBuf, String, ksgn_vocab::Setting, u64)>,
}

/// The row a run belongs to: `SGPN`, `SGFN`, or `KSGN (<graph> KG[, variations])` where the
/// variations are what differs from the preset's KSGN (readout, steps, dropped edge sources).
/// The paper's four rows get exactly the study's labels.
pub fn row_label(cfg: &TrainConfig) -> String {
    let ModelConfig::Ksgn(k) = &cfg.model else { return cfg.model.kind().name().to_string() };
    let mut parts = vec![match k.kg_mode {
        KgMode::External => "external KG".to_string(),
        KgMode::Internal => "internal KG".to_string(),
        KgMode::Stats => "statistics KG".to_string(),
        KgMode::None => "no KG".to_string(),
    }];
    if k.deep_supervision {
        parts.push("deep supervision".into());
    }
    let preset = ksgn_model::ksgn::Config::default();
    if k.readout() != ksgn_model::ksgn::Readout::Mlp {
        parts.push("dot readout".into());
    }
    if k.steps != preset.steps {
        parts.push(format!("T = {}", k.steps));
    }
    for s in &k.drop_sources {
        parts.push(format!("without {}", serde_json::to_string(s).expect("serialises").trim_matches('"')));
    }
    format!("KSGN ({})", parts.join(", "))
}

/// The knowledge-graph file's stem when it is not one of the standard names of the run's mode
/// (`<setting>-<graph>` of the study, `kg_<setting>_<graph>` of `ksgn kg`): a graph built with
/// other options (e.g. the study's `external-no-fallback`) makes its own row.
fn graph_variation(cfg: &TrainConfig) -> Option<String> {
    let ModelConfig::Ksgn(k) = &cfg.model else { return None };
    let stem = cfg.knowledge_graph.as_ref()?.file_stem()?.to_string_lossy().into_owned();
    let graph = match k.kg_mode {
        KgMode::External | KgMode::Internal => ["external", "internal"],
        KgMode::Stats => ["stats", "stats"],
        KgMode::None => return None,
    };
    let s = cfg.setting.name();
    let standard = graph.iter().any(|g| stem == format!("{s}-{g}") || stem == format!("kg_{s}_{g}"));
    (!standard).then_some(stem)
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
    /// [`row_label`], with the knowledge-graph file's stem when it is not a standard one.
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
        let label = row_label(&config);
        let label = match graph_variation(&config) {
            Some(g) => format!("{}, graph {g})", label.trim_end_matches(')')),
            None => label,
        };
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

/// The paper's Table II rows, in its order; other rows follow them.
const PAPER_ROWS: [&str; 4] = ["SGPN", "SGFN", "KSGN (internal KG)", "KSGN (external KG)"];

/// A row's place: the paper's rows first, in its order (then by label).
pub(crate) fn row_rank(label: &str) -> usize {
    PAPER_ROWS.iter().position(|r| *r == label).unwrap_or(PAPER_ROWS.len())
}

/// The tables of the runs under `dirs`, from each run's evaluation on `split`
/// (`<run>/eval-<split>/metrics.json`, written by `ksgn eval`); `reference` rows are printed
/// beside ours in Table II (empty: none).
pub fn tables_from_runs(dirs: &[PathBuf], split: Split, reference: &[ReferenceRow]) -> Result<RunTables> {
    let mut results = Vec::new();
    let mut runs = Vec::new();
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
        results.push((cfg.model.kind(), RunResult { model: label, setting: cfg.setting, seed: cfg.seed, metrics }));
    }
    // Rows in the study's order (the renderers keep the order of first appearance), seeds in
    // ascending order (so the means and SDs sum as the study's do).
    results.sort_by(|(_, a), (_, b)| {
        (row_rank(&a.model), &a.model, a.setting.name(), a.seed).cmp(&(
            row_rank(&b.model),
            &b.model,
            b.setting.name(),
            b.seed,
        ))
    });
    let main: Vec<RunResult> =
        results.iter().filter(|(_, r)| PAPER_ROWS.contains(&r.model.as_str())).map(|(_, r)| r.clone()).collect();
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
        runs,
    })
}
