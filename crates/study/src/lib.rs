//! `ksgn reproduce`: the whole Table II study in one resumable command. Stages: dataset
//! (embedded synthetic default unless `--data`), prep for both settings, knowledge graphs, the 8
//! runs (SGPN, SGFN, KSGN internal KG, KSGN external KG × O160R26, O27R7) per seed, test
//! evaluation, Table II (Markdown, LaTeX, CSV), convergence plots, error analysis and
//! `README.md`. Finished runs and evaluations are skipped on a rerun.

mod compare;
mod error;
pub mod identity;
pub mod plan;
pub mod plots;
pub mod probe;
pub mod significance;
pub mod table;
pub mod variants;

pub use compare::{compare_tables, describe as describe_differences, CellDiff};

pub use error::{Result, StudyError};
use ksgn_eval::{CurvePoint, Metrics, RunResult};
use ksgn_kg_build::{EdgeSource, KgSources, KnowledgeGraph};
use ksgn_model::{KgMode, ModelConfig, ModelKind};
use ksgn_plumbing::{create_dir_all, write_atomic};
use ksgn_run::metrics_log::read_metrics_csv;
use ksgn_run::{Preset, TrainConfig};
use ksgn_train::{evaluate_checkpoint, RunOptions};
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The study's options (the CLI's `ReproduceArgs`).
#[derive(Debug, Clone)]
pub struct ReproduceOptions {
    pub preset: Preset,
    /// Real 3RScan + 3DSSG root; `None` = generate the embedded synthetic default dataset.
    pub data: Option<PathBuf>,
    pub seeds: u64,
    /// Seeds of the ablation rows (default: `seeds`).
    pub ablation_seeds: Option<u64>,
    pub threads: usize,
    pub out: PathBuf,
    pub ablate: Ablation,
    pub progress: bool,
    /// Runs trained at once (each with `threads` libtorch threads), each through the
    /// [`Launcher`].
    pub jobs: usize,
    /// Overrides the preset's iteration count of every run (a first look, tests).
    pub iterations: Option<u64>,
    /// Overrides the preset's validation interval of every run.
    pub validation_interval: Option<u64>,
    /// The command line, quoted in README.md.
    pub command: String,
    /// A committed `table2.csv` to compare the fresh one with (the main command's check that the
    /// study was reproduced).
    pub compare: Option<PathBuf>,
    /// Where the external graph's sources come from (default: the embedded and installed ones).
    pub kg_sources: KgSources,
    /// Also train every Table II run of seed 1 on to twice its budget (a copy, in `plateau/`)
    /// and report how far that moves each row (`plateau.md`).
    pub plateau_check: bool,
    /// Also run the knowledge probe at full size, as the study trains KSGN (`probe/`, `probe.md`)
    /// and with deep supervision (`probe-deep/`, `probe-deep-supervision.md`).
    pub probe: bool,
    /// The 3DSSG annotations' folder when it is not `data` (the real downloads unpack separately).
    pub annotations: Option<PathBuf>,
    /// Where the prepared samples go (default `<data>/.ksgn-cache`, inside the dataset).
    pub cache: Option<PathBuf>,
    /// Where the synthetic default dataset is generated when `data` is `None` (default
    /// `<out>/`[`SYNTH_DEFAULT_DIR`]: everything the study writes is under `out`).
    pub data_dir: Option<PathBuf>,
    /// Where the planned tasks train and evaluate (`--plan`); the launcher of an in-place study
    /// carries its own ([`Launcher::device`]).
    pub device: ksgn_model::DeviceChoice,
}

/// How the study trains one run. The binary launches each run as its own `ksgn train` process
/// (libtorch's random generator is process-global, so runs in one process at once would not be
/// deterministic); [`InProcess`] trains in this process, one run at a time.
pub trait Launcher: Sync {
    /// Trains the run of `cfg` (its directory is `cfg.out`) to the end of its budget, resuming
    /// whatever the directory holds and extending a finished run whose budget was smaller.
    fn train(&self, cfg: &TrainConfig) -> Result<()>;

    /// Where its runs train; the study evaluates them there too.
    fn device(&self) -> ksgn_model::DeviceChoice {
        ksgn_model::DeviceChoice::Cpu
    }
}

/// Trains in this process (deterministic with `jobs = 1`), on the CPU.
pub struct InProcess {
    pub progress: bool,
}

impl Launcher for InProcess {
    fn train(&self, cfg: &TrainConfig) -> Result<()> {
        let progress = ksgn_train::Progress::auto(self.progress);
        ksgn_train::train(cfg, &RunOptions { resume: true, progress, extend: true, ..Default::default() })?;
        Ok(())
    }
}

/// Where the synthetic default dataset is generated, under the study's output directory.
pub const SYNTH_DEFAULT_DIR: &str = "data/synth-default";

/// The study's dataset root and whether it is the synthetic default (generated there): `data`,
/// else `data_dir`, else `<out>/`[`SYNTH_DEFAULT_DIR`].
pub fn dataset_root(opts: &ReproduceOptions) -> (PathBuf, bool) {
    match (&opts.data, &opts.data_dir) {
        (Some(d), _) => (d.clone(), false),
        (None, Some(d)) => (d.clone(), true),
        (None, None) => (opts.out.join(SYNTH_DEFAULT_DIR), true),
    }
}
pub const SETTINGS: [Setting; 2] = [Setting::O160R26, Setting::O27R7];

/// One training run of the study.
#[derive(Debug, Clone)]
pub struct StudyRun {
    /// Directory name (`<name>-seed<N>`) and table label, both [`identity::run_identity`] of
    /// the run's config.
    pub name: String,
    pub label: String,
    pub kind: ModelKind,
    pub kg: Option<KgMode>,
    pub steps: Option<usize>,
    /// KSGN's readout instead of the preset's (the paper's MLP heads).
    pub readout: Option<ksgn_model::ksgn::Readout>,
    pub drop_sources: Vec<EdgeSource>,
    /// KSGN's deep supervision (`ksgn_model::ksgn::Config::deep_supervision`).
    pub deep_supervision: bool,
    /// The knowledge-graph file's variant (`kg/<setting>-<graph>.safetensors`): `external`,
    /// `internal`, `stats` or `external-no-fallback`; empty without a graph.
    pub graph: &'static str,
    pub ablation: bool,
}

/// Which ablation rows the study adds to Table II's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ablation {
    /// Table II only.
    #[default]
    Off,
    /// The knowledge rows: KSGN with no graph, and KSGN external without deep supervision (the
    /// paper's training, under which the knowledge probe fails).
    Knowledge,
    /// The knowledge rows, then the statistics graph, GB-Net's dot readout, each source left out,
    /// the ConceptNet block without WordNet fallback, T = 1 and 2, and internal / no graph
    /// without deep supervision.
    Full,
}

impl Ablation {
    pub fn is_on(self) -> bool {
        self != Ablation::Off
    }
}

/// The four Table II rows, then the ablation runs of `ablation`.
///
/// KSGN trains with deep supervision in Table II, a deviation from the paper: without it the
/// knowledge probe finds the knowledge path inert (external − none twin Obj@1 −14.7 without,
/// +29.7 with; `results/probe.md`, `results/probe-deep-supervision.md`, docs/findings.md).
pub fn study_runs(ablation: Ablation) -> Vec<StudyRun> {
    let run = |kind, kg: Option<KgMode>, deep, ablation| StudyRun {
        name: String::new(),
        label: String::new(),
        kind,
        kg,
        steps: None,
        readout: None,
        drop_sources: Vec::new(),
        deep_supervision: deep,
        graph: match kg {
            Some(KgMode::External) => "external",
            Some(KgMode::Internal) => "internal",
            Some(KgMode::Stats) => "stats",
            Some(KgMode::None) | None => "",
        },
        ablation,
    };
    let mut runs = vec![
        run(ModelKind::Sgpn, None, false, false),
        run(ModelKind::Sgfn, None, false, false),
        run(ModelKind::Ksgn, Some(KgMode::Internal), true, false),
        run(ModelKind::Ksgn, Some(KgMode::External), true, false),
    ];
    if ablation.is_on() {
        runs.push(run(ModelKind::Ksgn, Some(KgMode::None), true, true));
        runs.push(run(ModelKind::Ksgn, Some(KgMode::External), false, true));
    }
    if ablation == Ablation::Full {
        for kg in [KgMode::Internal, KgMode::None] {
            runs.push(run(ModelKind::Ksgn, Some(kg), false, true));
        }
        runs.push(run(ModelKind::Ksgn, Some(KgMode::Stats), true, true));
        // GB-Net's dot readout needs the commonsense nodes, so it exists with the external graph only.
        let mut dot = run(ModelKind::Ksgn, Some(KgMode::External), true, true);
        dot.readout = Some(ksgn_model::ksgn::Readout::Dot);
        runs.push(dot);
        for src in [EdgeSource::VisualGenome, EdgeSource::ConceptNet, EdgeSource::WordNet] {
            let mut r = run(ModelKind::Ksgn, Some(KgMode::External), true, true);
            r.drop_sources = vec![src];
            runs.push(r);
        }
        // The ConceptNet block is mostly WordNet fallback with the embedded ConceptNet sample;
        // this row removes the fallback alone.
        let mut r = run(ModelKind::Ksgn, Some(KgMode::External), true, true);
        r.graph = "external-no-fallback";
        runs.push(r);
        // T = 3 is the external row itself (the preset's steps).
        for t in [1usize, 2] {
            let mut r = run(ModelKind::Ksgn, Some(KgMode::External), true, true);
            r.steps = Some(t);
            runs.push(r);
        }
    }
    for r in &mut runs {
        // The identity does not depend on the preset or the setting (only on what differs from
        // the preset), so one of each names the run for all.
        let mut cfg = r.config(Preset::Quick, Setting::O160R26);
        cfg.knowledge_graph =
            (!r.graph.is_empty()).then(|| PathBuf::from(format!("{}-{}.safetensors", Setting::O160R26, r.graph)));
        let id = identity::run_identity(&cfg);
        (r.name, r.label) = (id.name, id.label);
    }
    runs
}

impl StudyRun {
    /// The preset's config of this run's model with the run's variations (steps, readout,
    /// dropped sources, deep supervision); no data, seed or graph file yet.
    pub fn config(&self, preset: Preset, setting: Setting) -> TrainConfig {
        let mut cfg = TrainConfig::preset(preset, self.kind, self.kg, setting);
        if let ModelConfig::Ksgn(c) = &mut cfg.model {
            if let Some(t) = self.steps {
                c.steps = t;
            }
            c.drop_sources = self.drop_sources.clone();
            if let Some(r) = self.readout {
                c.readout = Some(r);
            }
            c.deep_supervision = self.deep_supervision;
        }
        cfg
    }
}

/// Wall time of each stage, summed over invocations (kept in `stages.json`).
#[derive(Debug, Default, Serialize, Deserialize)]
pub(crate) struct StageTimes {
    pub(crate) stages: BTreeMap<String, f64>,
    order: Vec<String>,
}

impl StageTimes {
    pub(crate) fn load(path: &Path) -> StageTimes {
        std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default()
    }
    fn add(&mut self, stage: &str, secs: f64, path: &Path) -> Result<()> {
        if !self.stages.contains_key(stage) {
            self.order.push(stage.to_string());
        }
        *self.stages.entry(stage.to_string()).or_default() += secs;
        Ok(write_atomic(path, serde_json::to_string_pretty(self).expect("serialises").as_bytes())?)
    }
}

fn timed<T>(times: &mut StageTimes, path: &Path, stage: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let t = Instant::now();
    let r = f()?;
    times.add(stage, t.elapsed().as_secs_f64(), path)?;
    eprintln!("[reproduce] {stage}: {:.1} s", t.elapsed().as_secs_f64());
    Ok(r)
}

/// The config of one study run.
pub fn run_config(
    opts: &ReproduceOptions,
    run: &StudyRun,
    setting: Setting,
    seed: u64,
    prep_dir: &Path,
    kg: Option<PathBuf>,
    run_dir: PathBuf,
) -> TrainConfig {
    let mut cfg = run.config(opts.preset, setting);
    cfg.data = prep_dir.to_path_buf();
    cfg.seed = seed;
    cfg.threads = opts.threads;
    cfg.out = run_dir;
    cfg.knowledge_graph = kg;
    cfg.validation.interval =
        validation_interval(cfg.optim.iterations, cfg.validation.interval, opts.iterations, opts.validation_interval);
    if let Some(i) = opts.iterations {
        cfg.optim.iterations = i;
    }
    cfg
}

/// The fewest validations of a run whose budget `--iterations` shortened: its curves need
/// points to be curves (a 100-iteration first look at the preset's 1,000-iteration interval
/// would validate once, at the end).
pub const MIN_VALIDATIONS: u64 = 5;

/// A run's validation interval: the explicit one if given; else the preset's, scaled down to
/// [`MIN_VALIDATIONS`] validations when `requested` iterations shorten the preset's budget (a
/// budget kept or lengthened keeps the preset's interval, so the committed study is unchanged).
pub fn validation_interval(
    preset_iterations: u64,
    preset_interval: u64,
    requested: Option<u64>,
    explicit: Option<u64>,
) -> u64 {
    if let Some(v) = explicit {
        return v;
    }
    match requested {
        Some(i) if i < preset_iterations => preset_interval.min((i / MIN_VALIDATIONS).max(1)),
        _ => preset_interval,
    }
}

/// One run of the study: what it is, where, and the config it is trained with.
pub(crate) type StudyJob = (StudyRun, Setting, u64, TrainConfig);

/// The study up to its runs: the dataset, prep and knowledge graphs made (each skipped when
/// present), and every run's config.
pub(crate) struct PreparedStudy {
    /// Wall time of every stage so far (`stages.json` in the output directory).
    times: StageTimes,
    times_path: PathBuf,
    /// The dataset's scan and annotation folders.
    roots: ksgn_pointcloud::cache::DatasetRoots,
    synthetic: bool,
    /// What the external graph's sources cover (the tables' footnote).
    knowledge: String,
    pub(crate) jobs: Vec<StudyJob>,
}

/// Stages 1–3 of the study and the list of its runs (stage 4).
pub(crate) fn prepare_study(opts: &ReproduceOptions) -> Result<PreparedStudy> {
    create_dir_all(&opts.out)?;
    let times_path = opts.out.join("stages.json");
    let mut times = StageTimes::load(&times_path);
    // 1. dataset
    let (data_root, synthetic) = dataset_root(opts);
    if synthetic {
        if opts.progress {
            eprintln!(
                "[reproduce] synthetic default dataset: {} (generated once, then reused; --data-dir puts it elsewhere)",
                data_root.display()
            );
        }
        timed(&mut times, &times_path, "dataset (synthetic default)", || {
            let cfg = ksgn_synth::SynthConfig::preset("default")?;
            let stats = ksgn_synth::stats::SceneStatistics::embedded();
            ksgn_synth::generate(&data_root, &stats, &cfg, opts.progress)?;
            Ok(())
        })?;
    }

    let roots = ksgn_pointcloud::cache::DatasetRoots::new(&data_root, opts.annotations.as_deref());
    let cache = opts.cache.clone().unwrap_or_else(|| data_root.join(".ksgn-cache"));
    // 2. prep, both settings
    let prep_recipe = TrainConfig::preset(opts.preset, ModelKind::Ksgn, None, Setting::O160R26);
    let mut prep_dirs = BTreeMap::new();
    for setting in SETTINGS {
        let dir = timed(&mut times, &times_path, &format!("prep {setting}"), || {
            let ds =
                ksgn_pointcloud::cache::prepare(&roots, &prep_recipe.prep.prep_config(setting), &cache, opts.progress)?;
            Ok(ds.dir)
        })?;
        prep_dirs.insert(setting, dir);
    }

    // 2b. how hard the data is (baselines/<setting>/): box-size 1-NN, class prior, geometry only.
    for setting in SETTINGS {
        let dir = opts.out.join("baselines").join(setting.name());
        if !dir.join("baselines.md").exists() {
            timed(&mut times, &times_path, &format!("baselines {setting}"), || {
                let b = ksgn_synth::baselines::prepared_baselines(&prep_dirs[&setting])?;
                create_dir_all(&dir)?;
                b.write(&dir, &format!("{} ({setting})", data_root.display()))?;
                Ok(())
            })?;
        }
    }

    // 3. knowledge graphs, and what their knowledge is (kg/<setting>-external-sources.md)
    let kg_dir = opts.out.join("kg");
    create_dir_all(&kg_dir)?;
    let kg_path = |setting: Setting, variant: &str| kg_dir.join(format!("{setting}-{variant}.safetensors"));
    for setting in SETTINGS {
        timed(&mut times, &times_path, &format!("knowledge graphs {setting}"), || {
            let ext_path = kg_path(setting, "external");
            let declared = kg_dir.join(format!("{setting}-external-sources.md"));
            if !ext_path.exists() || !declared.exists() {
                let sources = KgSources { progress: opts.progress, ..opts.kg_sources.clone() };
                let (kg, manifest, coverage) = ksgn_kg_build::build_external(setting, &sources)?;
                kg.save(&ext_path)?;
                write_atomic(&declared, ksgn_kg_build::declaration(&kg, &manifest, &coverage).as_bytes())?;
            }
            let int_path = kg_path(setting, "internal");
            if !int_path.exists() {
                let ext = KnowledgeGraph::load(&ext_path)?;
                KnowledgeGraph::internal(setting, &ext)?.save(&int_path)?;
            }
            let no_fallback = kg_path(setting, "external-no-fallback");
            if opts.ablate == Ablation::Full && !no_fallback.exists() {
                let sources =
                    KgSources { no_wordnet_fallback: true, progress: opts.progress, ..opts.kg_sources.clone() };
                ksgn_kg_build::build_external(setting, &sources)?.0.save(&no_fallback)?;
            }
            let stats_path = kg_path(setting, "stats");
            let relationships = roots.annotations.join(ksgn_vocab::formats::RELATIONSHIPS_FILE);
            if opts.ablate == Ablation::Full && !stats_path.exists() && relationships.exists() {
                stats_graph(setting, &roots)?.save(&stats_path)?;
            }
            Ok(())
        })?;
    }
    let mut knowledge = String::new();
    for setting in SETTINGS {
        knowledge.push_str(&ksgn_plumbing::read_to_string(&kg_dir.join(format!("{setting}-external-sources.md")))?);
        knowledge.push('\n');
    }

    // 4. the runs
    let runs = study_runs(opts.ablate);
    let mut jobs: Vec<StudyJob> = Vec::new();
    for setting in SETTINGS {
        for run in &runs {
            let seeds = if run.ablation { opts.ablation_seeds.unwrap_or(opts.seeds) } else { opts.seeds };
            for seed in 1..=seeds.max(1) {
                let run_dir = opts.out.join("runs").join(setting.name()).join(format!("{}-seed{seed}", run.name));
                let kg = (!run.graph.is_empty()).then(|| kg_path(setting, run.graph));
                if let Some(k) = &kg {
                    if !k.exists() {
                        eprintln!("[reproduce] skipping {}: {} is absent", run_dir.display(), k.display());
                        continue;
                    }
                }
                let cfg = run_config(opts, run, setting, seed, &prep_dirs[&setting], kg, run_dir);
                jobs.push((run.clone(), setting, seed, cfg));
            }
        }
    }
    Ok(PreparedStudy { times, times_path, roots, synthetic, knowledge, jobs })
}

/// Runs the study; returns a short summary.
pub fn reproduce(opts: &ReproduceOptions, launcher: &dyn Launcher) -> Result<String> {
    let started = Instant::now();
    let PreparedStudy { times, times_path, roots, synthetic, knowledge, jobs } = prepare_study(opts)?;

    // 5. the runs and their test evaluation, `jobs` at a time through the launcher.
    let named: Vec<(String, TrainConfig)> = jobs
        .iter()
        .map(|(run, setting, seed, cfg)| (format!("{setting} {} seed {seed}", run.name), cfg.clone()))
        .collect();
    let mut times = run_all(launcher, &named, opts.jobs, times, &times_path)?;
    let mut results: Vec<(StudyRun, RunResult, PathBuf)> = Vec::new();
    for (run, setting, seed, cfg) in &jobs {
        let metrics = Metrics::read_json(cfg.out.join("eval-test").join("metrics.json"))?;
        let result = RunResult { model: run.label.clone(), setting: *setting, seed: *seed, metrics };
        results.push((run.clone(), result, cfg.out.clone()));
    }

    // 5b. the plateau check: seed 1 of every Table II run, trained on to twice its budget.
    if opts.plateau_check {
        let mut doubled = Vec::new();
        for (run, setting, seed, cfg) in jobs.iter().filter(|(r, _, seed, _)| !r.ablation && *seed == 1) {
            let dir = opts.out.join("plateau").join(setting.name()).join(format!("{}-seed{seed}-x2", run.name));
            if !dir.exists() {
                copy_run(&cfg.out, &dir)?;
            }
            let mut long = cfg.clone();
            long.out = dir;
            long.optim.iterations = 2 * cfg.optim.iterations;
            doubled.push((format!("{setting} {} seed {seed} x2", run.name), long));
        }
        times = run_all(launcher, &doubled, opts.jobs, times, &times_path)?;
        let mut pairs = Vec::new();
        for ((run, res, _), (_, long)) in results.iter().filter(|(r, x, _)| !r.ablation && x.seed == 1).zip(&doubled) {
            let metrics = Metrics::read_json(long.out.join("eval-test").join("metrics.json"))?;
            pairs.push((run.label.clone(), res.clone(), RunResult { metrics, ..res.clone() }, long.out.clone()));
        }
        write_atomic(&opts.out.join("plateau.md"), significance::plateau_markdown(&pairs).as_bytes())?;
    }

    // 5c. the knowledge probe, where only knowledge can decide: trained as the study trains KSGN
    // (probe.md) and with deep supervision in every mode (probe-deep-supervision.md).
    let mut probe_verdicts = Vec::new();
    if opts.probe {
        for (deep, dir, stage, file) in [
            (false, "probe", "knowledge probe", "probe.md"),
            (true, "probe-deep", "knowledge probe, deep supervision", "probe-deep-supervision.md"),
        ] {
            let probe_opts = probe::ProbeOptions {
                jobs: opts.jobs,
                threads: opts.threads,
                progress: opts.progress,
                deep_supervision: deep,
                ..probe::ProbeOptions::full(&opts.out.join(dir))
            };
            let report = timed(&mut times, &times_path, stage, || probe::run_probe(&probe_opts, launcher))?;
            write_atomic(&opts.out.join(file), report.markdown().as_bytes())?;
            probe_verdicts.push((if deep { " with deep supervision" } else { "" }, report.external_beats_none(), file));
        }
    }

    // 6. tables, plots, error analysis, README
    let note = if synthetic {
        "Quick study on the embedded SYNTHETIC default dataset: these numbers come from synthetic scans and are NOT comparable with the paper's (real 3RScan/3DSSG)."
    } else {
        "Study on the dataset given with --data."
    };
    timed(&mut times, &times_path, "tables, plots, report", || {
        write_reports(&opts.out, &results, note, opts.ablate.is_on(), &knowledge)
    })?;
    let total = started.elapsed().as_secs_f64();
    let splits = split_sizes(&roots)?;
    let readme = results_readme(opts, &roots.scans, synthetic, note, &splits, &times, total);
    write_atomic(&opts.out.join("README.md"), readme.as_bytes())?;
    let mut summary = format!(
        "{} runs; tables, plots and README.md in {} ({total:.0} s this invocation)",
        results.len(),
        opts.out.display()
    );
    for (training, beats, file) in probe_verdicts {
        summary.push_str(&format!(
            "\nknowledge probe{training}: external KG {} no KG ({file})",
            if beats { "beats" } else { "does NOT beat" }
        ));
    }
    if let Some(committed) = &opts.compare {
        let read = |p: &Path| ksgn_plumbing::read_to_string(p);
        let diffs = compare_tables(&read(committed)?, &read(&opts.out.join("table2.csv"))?)
            .map_err(|msg| StudyError::Compare { path: committed.clone(), msg })?;
        summary.push_str(&format!("\nTable II against {}: {}", committed.display(), describe_differences(&diffs)));
    }
    Ok(summary)
}

/// The dataset-statistics knowledge graph of `data_root`, counted from its training split only:
/// nothing derived from validation or test annotations reaches a model.
pub fn stats_graph(setting: Setting, data: impl Into<ksgn_pointcloud::cache::DatasetRoots>) -> Result<KnowledgeGraph> {
    let roots = data.into();
    let train: std::collections::HashSet<String> = ksgn_pointcloud::cache::list_scans(&roots)?
        .into_iter()
        .filter(|(split, _)| *split == Split::Train)
        .map(|(_, id)| id)
        .collect();
    let rel = roots.annotations.join(ksgn_vocab::formats::RELATIONSHIPS_FILE);
    let sources = ksgn_kg_build::KgSources::default();
    Ok(ksgn_kg_build::build_stats_with(setting, &rel, Some(&train), &sources)?.0)
}

/// Trains `jobs` (stage name, config) `n_jobs` at a time through the launcher, each evaluated
/// on the test split when done; returns the stage times with theirs added.
pub(crate) fn run_all(
    launcher: &dyn Launcher,
    jobs: &[(String, TrainConfig)],
    n_jobs: usize,
    times: StageTimes,
    times_path: &Path,
) -> Result<StageTimes> {
    let times = std::sync::Mutex::new(times);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let first_error = std::sync::Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..n_jobs.clamp(1, jobs.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if i >= jobs.len() || first_error.lock().expect("not poisoned").is_some() {
                    break;
                }
                let (name, cfg) = &jobs[i];
                if let Err(e) = run_job(launcher, name, cfg, &times, times_path) {
                    first_error.lock().expect("not poisoned").get_or_insert(e);
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().expect("not poisoned") {
        return Err(e);
    }
    Ok(times.into_inner().expect("not poisoned"))
}

/// Trains one run (resuming, or extending a finished run to a larger budget) and evaluates its
/// best checkpoint on the test split, recording both wall times. A run evaluated at the
/// requested budget is left as it is.
fn run_job(
    launcher: &dyn Launcher,
    name: &str,
    cfg: &TrainConfig,
    times: &std::sync::Mutex<StageTimes>,
    times_path: &Path,
) -> Result<()> {
    let run_dir = &cfg.out;
    let eval_dir = run_dir.join("eval-test");
    let saved_budget = TrainConfig::load(&run_dir.join("config.toml")).map(|c| c.optim.iterations).ok();
    if eval_dir.join("metrics.json").exists() && saved_budget == Some(cfg.optim.iterations) {
        return Ok(());
    }
    let record = |stage: String, secs: f64| times.lock().expect("not poisoned").add(&stage, secs, times_path);
    let t = Instant::now();
    eprintln!("[reproduce] training {}", run_dir.display());
    launcher.train(cfg).map_err(|e| StudyError::Run { run: format!("train {name}"), source: Box::new(e) })?;
    record(format!("train {name}"), t.elapsed().as_secs_f64())?;
    let t = Instant::now();
    evaluate_checkpoint(run_dir, None, Split::Test, ksgn_model::Precision::Fp32, launcher.device(), &eval_dir)?;
    record(format!("eval {name}"), t.elapsed().as_secs_f64())?;
    eprintln!("[reproduce] finished {}", run_dir.display());
    Ok(())
}

/// Copies a finished run directory (config, metrics, checkpoints; not its evaluation or lock)
/// to `to`, which the plateau check then trains further.
fn copy_run(from: &Path, to: &Path) -> Result<()> {
    fn copy_tree(from: &Path, to: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(to)?;
        for entry in std::fs::read_dir(from)? {
            let entry = entry?;
            let name = entry.file_name();
            if ["eval-test", ksgn_plumbing::LOCK_FILE, "requested.toml"].iter().any(|n| name == *n) {
                continue;
            }
            if entry.file_type()?.is_dir() {
                copy_tree(&entry.path(), &to.join(&name))?;
            } else {
                std::fs::copy(entry.path(), to.join(&name))?;
            }
        }
        Ok(())
    }
    // Into a temporary sibling first, so an interrupted copy is never taken for a run.
    let tmp = to.with_extension("copying");
    let _ = std::fs::remove_dir_all(&tmp);
    copy_tree(from, &tmp).map_err(ksgn_plumbing::IoError::at(&tmp))?;
    std::fs::rename(&tmp, to).map_err(ksgn_plumbing::IoError::at(to))?;
    Ok(())
}

/// Scans per split of the dataset, in split order (train, validation, test).
fn split_sizes(data_root: &ksgn_pointcloud::cache::DatasetRoots) -> Result<Vec<(Split, usize)>> {
    let scans = ksgn_pointcloud::cache::list_scans(data_root)?;
    Ok([Split::Train, Split::Validation, Split::Test]
        .into_iter()
        .map(|split| (split, scans.iter().filter(|(s, _)| *s == split).count()))
        .collect())
}

/// Table II (md, tex, csv), the ablation table, convergence plots and the error analysis of
/// finished runs `(run, test result, run dir)`. `knowledge` (what the external graph's sources
/// cover, from `ksgn_kg_build::declaration`) is the footnote of the Markdown tables.
pub fn write_reports(
    out: &Path,
    results: &[(StudyRun, RunResult, PathBuf)],
    note: &str,
    ablate: bool,
    knowledge: &str,
) -> Result<()> {
    let main: Vec<RunResult> = results.iter().filter(|(r, _, _)| !r.ablation).map(|(_, x, _)| x.clone()).collect();
    let refs = ksgn_eval::paper_reference_rows();
    let footnote = |table: String| format!("{table}\n{knowledge}");
    // What each Table II row was trained with, from the config of its first run.
    let mut training = String::from(
        "Training of each row (its runs' config.toml; SGPN's mask encoding, SGFN's dropout and \
         KSGN's deep supervision were selected on the validation split, results/tuning/variants.md; \
         the mask indicators and deep supervision are deviations from the references, and under \
         deep supervision the knowledge probe finds the knowledge path working: docs/findings.md):\n",
    );
    let mut seen = Vec::new();
    for (run, _, dir) in results.iter().filter(|(r, _, _)| !r.ablation) {
        if !seen.contains(&run.label) {
            let cfg = TrainConfig::load(&dir.join("config.toml"))?;
            let _ = writeln!(training, "- {}: {}", run.label, identity::training_summary(&cfg));
            seen.push(run.label.clone());
        }
    }
    write_atomic(
        &out.join("table2.md"),
        format!("{}\n{training}", footnote(ksgn_eval::table2_markdown(&main, &refs, note))).as_bytes(),
    )?;
    write_atomic(&out.join("table2.tex"), ksgn_eval::table2_latex(&main, &refs, note).as_bytes())?;
    write_atomic(&out.join("table2.csv"), ksgn_eval::table2_csv(&main, &refs).as_bytes())?;
    if ablate {
        let abl: Vec<RunResult> = results
            .iter()
            .filter(|(r, _, _)| r.ablation || r.kind == ModelKind::Ksgn)
            .map(|(_, x, _)| x.clone())
            .collect();
        write_atomic(&out.join("ablation.md"), footnote(ksgn_eval::ablation_markdown(&abl)).as_bytes())?;
    }
    let mut comparison = significance::comparison_markdown(results);
    comparison.push_str(&convergence_markdown(results)?);
    write_atomic(&out.join("comparison.md"), comparison.as_bytes())?;
    write_plots(out, results)?;
    Ok(write_atomic(&out.join("error_analysis.md"), error_analysis(results).as_bytes())?)
}

/// The first validation iteration whose RE reaches `fraction` of the run's final validation RE
/// (`None` when the final RE is not positive).
pub fn iteration_reaching(curve: &[(u64, f64)], fraction: f64) -> Option<u64> {
    let &(_, last) = curve.last()?;
    if last.is_nan() || last <= 0.0 {
        return None;
    }
    curve.iter().find(|(_, re)| *re >= fraction * last).map(|(it, _)| *it)
}

/// The first iteration of `curve` at which the value reaches `target` (an absolute level, e.g.
/// SGFN's final validation RE); `None` when it never does or the target is undefined.
pub fn iteration_reaching_level(curve: &[(u64, f64)], target: f64) -> Option<u64> {
    if !target.is_finite() {
        return None;
    }
    curve.iter().find(|(_, v)| *v >= target).map(|(it, _)| *it)
}

/// The validation curve `(iteration, value)` of column `column` of a run's `metrics.csv`.
pub(crate) fn validation_curve(run_dir: &Path, column: &str) -> Result<Vec<CurvePoint>> {
    let (header, rows) = read_metrics_csv(&run_dir.join("metrics.csv"))?;
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(it), Some(c)) = (col("iteration"), col(column)) else { return Ok(Vec::new()) };
    Ok(rows.iter().map(|r| CurvePoint::new(r[it] as u64, r[c])).collect())
}

/// The iteration of a run's best checkpoint (the one the test split evaluates): from the
/// checkpoint's state, or for a run whose checkpoints are not there (the repository keeps only
/// seed 1's of the Table II rows) the validation of `metrics.csv` the trainer picked: the first
/// with the best value of the config's `best_metric` (RE unless set; losses lower, others higher).
pub(crate) fn best_iteration(run_dir: &Path) -> Option<u64> {
    let kept = ksgn_run::checkpoint::current(run_dir, ksgn_run::checkpoint::CheckpointKind::Best).ok().flatten();
    if let Some(state) = kept.and_then(|dir| ksgn_run::checkpoint::read_state(&dir).ok()) {
        return state.best_iteration;
    }
    let metric = TrainConfig::load(&run_dir.join("config.toml")).map_or("re".to_string(), |c| c.validation.best_metric);
    let sign = if metric.contains("loss") { -1.0 } else { 1.0 };
    let curve = validation_curve(run_dir, &metric).ok()?;
    let mut best: Option<&CurvePoint> = None;
    for p in curve.iter().filter(|p| p.value.is_finite()) {
        if best.is_none_or(|b| sign * p.value > sign * b.value) {
            best = Some(p);
        }
    }
    best.map(|p| p.iteration)
}

/// Per Table II row (mean over seeds, then each seed): the budget, the iteration of the best
/// checkpoint, the iteration at which validation RE first reaches 90 % of its own final value
/// (the paper's Fig. 4 claim, §IV: KSGN "reaches convergence in earlier epochs" than SGFN, i.e.
/// its own curve levels off sooner), and the iteration at which it first reaches SGFN's final
/// validation RE (mean over SGFN's seeds; an absolute level: how soon a model is as good as SGFN).
fn convergence_markdown(results: &[(StudyRun, RunResult, PathBuf)]) -> Result<String> {
    let mut s = String::from(
        "## Convergence (validation RE at every validation of `metrics.csv`)\n\n\
         Per row, over its seeds: the budget, the iteration of the best validation checkpoint (the one \
         evaluated on the test split), the first iteration at which validation RE reaches 90 % of \
         its own final value (the paper's Fig. 4 claim, §IV: KSGN reaches convergence in earlier epochs \
         than SGFN, i.e. its own curve levels off sooner), and the first iteration at which it reaches \
         SGFN's final validation RE (the mean over SGFN's seeds: how soon a model is as good as SGFN; \
         – where it never does). Every row has the same budget.\n\n\
         | setting | model | seeds | iterations | final validation RE, mean (min–max) | best checkpoint at (per seed) | 90 % of final reached at, mean (per seed) | SGFN's final reached at, mean (per seed) |\n\
         |---|---|---:|---:|---:|---|---|---|\n",
    );
    let mut rows: BTreeMap<(Setting, usize), Vec<(u64, f64, Option<u64>, Option<u64>, Vec<(u64, f64)>)>> =
        BTreeMap::new();
    let main: Vec<_> = results.iter().filter(|(r, _, _)| !r.ablation).collect();
    let order: Vec<&str> = main.iter().map(|(r, _, _)| r.name.as_str()).fold(Vec::new(), |mut v, n| {
        if !v.contains(&n) {
            v.push(n);
        }
        v
    });
    for (run, res, dir) in &main {
        let curve: Vec<(u64, f64)> = validation_curve(dir, "re")?.iter().map(|p| (p.iteration, p.value)).collect();
        let (last_it, last_re) = curve.last().copied().unwrap_or((0, f64::NAN));
        let idx = order.iter().position(|n| *n == run.name).expect("listed");
        rows.entry((res.setting, idx)).or_default().push((
            last_it,
            last_re,
            best_iteration(dir),
            iteration_reaching(&curve, 0.9),
            curve,
        ));
    }
    // SGFN's final validation RE per setting (mean over its seeds): the absolute level.
    let sgfn_final: BTreeMap<Setting, f64> = rows
        .iter()
        .filter(|((_, idx), _)| {
            main.iter().any(|(r, _, _)| r.name == order[*idx] && r.label == significance::BASELINE_LABEL)
        })
        .map(|((setting, _), seeds)| (*setting, seeds.iter().map(|x| x.1).sum::<f64>() / seeds.len() as f64))
        .collect();
    let show = |v: Option<u64>| v.map_or("–".to_string(), |i| i.to_string());
    let mean_of = |v: &[Option<u64>]| -> String {
        let reached: Vec<u64> = v.iter().flatten().copied().collect();
        if reached.len() == v.len() && !v.is_empty() {
            format!("{:.0}", reached.iter().sum::<u64>() as f64 / reached.len() as f64)
        } else {
            "–".into()
        }
    };
    for ((setting, idx), seeds) in &rows {
        let label = &main.iter().find(|(r, _, _)| r.name == order[*idx]).expect("listed").0.label;
        let res: Vec<f64> = seeds.iter().map(|x| 100.0 * x.1).collect();
        let (lo, hi) = res.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let mean_re = res.iter().sum::<f64>() / res.len() as f64;
        let budgets: Vec<String> =
            seeds.iter().map(|x| x.0.to_string()).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
        let own: Vec<Option<u64>> = seeds.iter().map(|x| x.3).collect();
        let level = sgfn_final.get(setting).copied().unwrap_or(f64::NAN);
        let sgfn: Vec<Option<u64>> = seeds.iter().map(|x| iteration_reaching_level(&x.4, level)).collect();
        let per_seed = |v: &[Option<u64>]| v.iter().map(|&x| show(x)).collect::<Vec<_>>().join(", ");
        let _ = writeln!(
            s,
            "| {setting} | {label} | {} | {} | {mean_re:.1} ({lo:.1}–{hi:.1}) | {} | {} ({}) | {} ({}) |",
            seeds.len(),
            budgets.join(", "),
            seeds.iter().map(|x| show(x.2)).collect::<Vec<_>>().join(", "),
            mean_of(&own),
            per_seed(&own),
            mean_of(&sgfn),
            per_seed(&sgfn),
        );
    }
    Ok(s)
}

/// Validation RE and training loss against iteration per setting: per Table II model the mean
/// over its seeds with a min–max band.
fn write_plots(out: &Path, results: &[(StudyRun, RunResult, PathBuf)]) -> Result<()> {
    let plots = out.join("plots");
    create_dir_all(&plots)?;
    for setting in SETTINGS {
        let mut rows: Vec<plots::PlotRow> = Vec::new();
        for (run, _, dir) in results.iter().filter(|(r, x, _)| !r.ablation && x.setting == setting) {
            match rows.iter_mut().find(|(label, _)| *label == run.label) {
                Some((_, dirs)) => dirs.push(dir.clone()),
                None => rows.push((run.label.clone(), vec![dir.clone()])),
            }
        }
        if !rows.is_empty() {
            plots::write_convergence_plots(&plots, setting, &rows, plots::LossCurve::Validations)?;
        }
    }
    Ok(())
}

/// The top object and predicate confusions of every Table II run (seed 1), as the paper's error analysis.
fn error_analysis(results: &[(StudyRun, RunResult, PathBuf)]) -> String {
    let mut s = String::from("# Error analysis (test split, top confusions)\n\n");
    for (run, res, _) in results.iter().filter(|(r, x, _)| !r.ablation && x.seed == 1) {
        let _ = writeln!(s, "## {} — {}\n", run.label, res.setting);
        for (title, list) in
            [("objects", &res.metrics.object_confusions), ("predicates", &res.metrics.predicate_confusions)]
        {
            let _ = writeln!(
                s,
                "| {title}: ground truth | predicted | count | share of the ground truth (%) |\n|---|---|---:|---:|"
            );
            for c in list {
                let _ = writeln!(s, "| {} | {} | {} | {:.1} |", c.gt, c.predicted, c.count, 100.0 * c.fraction);
            }
            s.push('\n');
        }
    }
    s
}

fn results_readme(
    opts: &ReproduceOptions,
    data_root: &Path,
    synthetic: bool,
    note: &str,
    splits: &[(Split, usize)],
    times: &StageTimes,
    total: f64,
) -> String {
    let cpu = ksgn_plumbing::machine::cpu();
    let (cpu, nproc) = (cpu.model, cpu.cores);
    let mut s = String::new();
    let _ = writeln!(s, "# Reproduction results ({} preset)\n", opts.preset.name());
    let _ = writeln!(s, "> **{note}**\n");
    let _ = writeln!(s, "- Command: `{}`", opts.command);
    let _ = writeln!(
        s,
        "- Seeds: 1..={} (run seed; prep seed 0){}",
        opts.seeds.max(1),
        match (opts.ablate, opts.ablation_seeds) {
            (a, Some(n)) if a.is_on() && n != opts.seeds => format!("; ablation rows 1..={n}"),
            _ => String::new(),
        }
    );
    let _ = writeln!(
        s,
        "- Dataset: `{}`{}",
        data_root.display(),
        if synthetic { " (embedded synthetic default, generated by `ksgn-synth`)" } else { "" }
    );
    let sizes: Vec<String> = splits.iter().map(|(split, n)| format!("{} {n}", split.name())).collect();
    let _ = writeln!(s, "- Scans per split: {} (GT pairs of the test split: `comparison.md`)", sizes.join(", "));
    let _ = writeln!(
        s,
        "- Machine: {cpu}, nproc {nproc}, libtorch threads {} per run, {} runs at once",
        opts.threads, opts.jobs
    );
    let _ = writeln!(
        s,
        "- Wall time of this invocation: {total:.0} s (it trains only the runs not yet done; the stages \
         below are summed over every invocation that built this directory)\n"
    );
    let _ = writeln!(s, "Files: `table2.md` / `table2.tex` / `table2.csv` (Table II with the paper's reference rows), `comparison.md` (each row's difference to SGFN with a 95 % two-level bootstrap interval over seeds and test scenes, the knowledge pairs with their power, RE per predicate group, triplet recall, convergence both ways), `plots/` (validation RE and training loss), `error_analysis.md`, `runs/<setting>/<run>/` (config.toml, metrics.csv, eval-test/), `kg/` (the graphs and what their sources cover), `baselines/<setting>/` (how hard the data is){}{}.\n", if opts.ablate.is_on() { ", `ablation.md`" } else { "" }, if opts.plateau_check { ", `plateau.md` (the budget against twice it)" } else { "" });
    // The baselines beside the models: how much of Table II the boxes or the classes alone give.
    for setting in SETTINGS {
        let path = opts.out.join("baselines").join(setting.name()).join("baselines.md");
        if let Ok(text) = std::fs::read_to_string(&path) {
            let body = text.split_once('\n').map_or("", |(_, rest)| rest).trim();
            let _ = writeln!(s, "## How hard the data is: baselines, {setting}\n\n{body}\n");
        }
    }
    let _ = writeln!(s, "## Wall time per stage (seconds, summed over invocations; a stage that was already done, e.g. an existing dataset, takes ~0 s; training runs overlap when several run at once)\n\n| stage | seconds |\n|---|---:|");
    let mut sum = 0.0;
    for k in &times.order {
        let v = times.stages[k];
        sum += v;
        let _ = writeln!(s, "| {k} | {v:.1} |");
    }
    let _ = writeln!(s, "| **sum of stages** | {sum:.1} |");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_run::config::{ClassWeighting, OptimConfig, ValidationConfig};
    use ksgn_train::engine::{train_loop, LoopHooks, ModelFactory};
    use ksgn_train::testing::{random_scene, TinyModel};
    use ksgn_train::validate::{evaluate_scans, EvalValidator};

    /// The options of `ksgn reproduce --preset quick` with nothing else given.
    fn test_options() -> ReproduceOptions {
        ReproduceOptions {
            preset: Preset::Quick,
            data: None,
            seeds: 3,
            ablation_seeds: None,
            threads: 1,
            out: PathBuf::from("results"),
            ablate: Ablation::Off,
            progress: false,
            jobs: 1,
            iterations: None,
            validation_interval: None,
            command: String::new(),
            compare: None,
            kg_sources: KgSources::default(),
            plateau_check: false,
            probe: false,
            annotations: None,
            cache: None,
            data_dir: None,
            device: ksgn_model::DeviceChoice::Cpu,
        }
    }

    /// The synthetic default dataset goes under `--out` (not into the working directory), or
    /// into `--data-dir`; a real dataset is used where it is.
    #[test]
    fn the_default_dataset_is_generated_under_out() {
        let mut opts = ReproduceOptions { out: PathBuf::from("runs/study"), seeds: 1, ..test_options() };
        assert_eq!(dataset_root(&opts), (PathBuf::from("runs/study/data/synth-default"), true));
        opts.data_dir = Some("elsewhere/synth".into());
        assert_eq!(dataset_root(&opts), (PathBuf::from("elsewhere/synth"), true));
        opts.data = Some("3RScan".into());
        assert_eq!(dataset_root(&opts), (PathBuf::from("3RScan"), false));
    }

    #[test]
    fn iteration_reaching_ninety_percent_of_the_final_value() {
        // 90 % of the final 0.4 is 0.36: first reached at 1,000 (a later dip does not matter).
        let curve = [(500, 0.1), (1000, 0.37), (1500, 0.30), (2000, 0.4)];
        assert_eq!(iteration_reaching(&curve, 0.9), Some(1000));
        assert_eq!(iteration_reaching(&curve[..1], 0.9), Some(500));
        assert_eq!(iteration_reaching(&[(500, 0.0)], 0.9), None);
        assert_eq!(iteration_reaching(&[], 0.9), None);
        // An absolute level: the first validation at or above it, none when never reached.
        assert_eq!(iteration_reaching_level(&curve, 0.36), Some(1000));
        assert_eq!(iteration_reaching_level(&curve, 0.4), Some(2000));
        assert_eq!(iteration_reaching_level(&curve, 0.5), None);
        assert_eq!(iteration_reaching_level(&curve, f64::NAN), None);
    }

    /// The stats graph sees the training split only: rewriting a test scan's relationships
    /// leaves it byte for byte the same, rewriting a training scan's changes it.
    #[test]
    fn stats_graph_is_counted_from_the_training_split_only() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("synth");
        let mut synth = ksgn_synth::SynthConfig::preset("small").unwrap();
        synth.scans = 8;
        synth.target_vertices = 2_000;
        ksgn_synth::generate(&root, &ksgn_synth::SceneStatistics::embedded(), &synth, false).unwrap();
        let graph_bytes = || {
            let p = dir.path().join("stats.safetensors");
            stats_graph(Setting::O160R26, &root).unwrap().save(&p).unwrap();
            std::fs::read(&p).unwrap()
        };
        let before = graph_bytes();
        let scans = ksgn_pointcloud::cache::list_scans(&root).unwrap();
        let first_of = |split: Split| scans.iter().find(|(s, _)| *s == split).unwrap().1.clone();
        let rel_path = root.join(ksgn_vocab::formats::RELATIONSHIPS_FILE);
        let original = std::fs::read_to_string(&rel_path).unwrap();
        // Drop every relationship of one scan of `split`.
        let without_relationships_of = |scan: &str| {
            let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
            for s in v["scans"].as_array_mut().unwrap() {
                if s["scan"] == scan {
                    s["relationships"] = serde_json::json!([]);
                }
            }
            serde_json::to_string(&v).unwrap()
        };
        std::fs::write(&rel_path, without_relationships_of(&first_of(Split::Test))).unwrap();
        assert_eq!(graph_bytes(), before, "a test scan's relationships changed the stats graph");
        std::fs::write(&rel_path, without_relationships_of(&first_of(Split::Train))).unwrap();
        assert_ne!(graph_bytes(), before, "the check cannot fail: a training scan's relationships are not counted");
    }

    /// A shortened budget validates at least five times; the preset's budget (the committed
    /// study), a longer one and an explicit interval keep their interval.
    #[test]
    fn short_budgets_validate_at_least_five_times() {
        assert_eq!(validation_interval(5000, 1000, Some(100), None), 20);
        assert_eq!(validation_interval(5000, 1000, Some(3), None), 1);
        assert_eq!(validation_interval(5000, 1000, Some(4000), None), 800);
        assert_eq!(validation_interval(5000, 1000, Some(4999), None), 999);
        assert_eq!(validation_interval(5000, 1000, None, None), 1000);
        assert_eq!(validation_interval(5000, 1000, Some(5000), None), 1000);
        assert_eq!(validation_interval(5000, 1000, Some(10_000), None), 1000);
        assert_eq!(validation_interval(5000, 1000, Some(100), Some(50)), 50);
        let opts = ReproduceOptions { iterations: Some(100), ..test_options() };
        let run = &study_runs(Ablation::Off)[0];
        let cfg = run_config(&opts, run, Setting::O160R26, 1, Path::new("p"), None, PathBuf::from("r"));
        assert_eq!((cfg.optim.iterations, cfg.validation.interval), (100, 20));
        let committed = run_config(&test_options(), run, Setting::O160R26, 1, Path::new("p"), None, PathBuf::from("r"));
        let preset = TrainConfig::preset(Preset::Quick, run.kind, run.kg, Setting::O160R26);
        assert_eq!(committed.validation, preset.validation, "the committed study's runs keep the preset's validation");
    }

    /// Without its checkpoints a run's best iteration comes from metrics.csv: the first validation
    /// with the best RE, as the trainer keeps it (a later tie is no new best).
    #[test]
    fn best_iteration_without_checkpoints_reads_the_validations() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(best_iteration(dir.path()), None);
        std::fs::write(
            dir.path().join("metrics.csv"),
            "iteration,train_loss,re\n1000,2.0,0.10\n2000,1.5,0.30\n3000,1.2,0.30\n4000,1.1,0.20\n",
        )
        .unwrap();
        assert_eq!(best_iteration(dir.path()), Some(2000));
    }

    /// The report stage on tiny real runs: tables, plots and error analysis are written and
    /// name every Table II model of both settings.
    #[test]
    fn reports_from_tiny_runs() {
        let _guard = ksgn_train::testing::torch_lock();
        let dir = tempfile::tempdir().unwrap();
        let mut results = Vec::new();
        for setting in SETTINGS {
            let labels = setting.labels();
            let (c, r) = (labels.n_classes(), labels.n_predicates());
            let train: Vec<_> = (0..4).map(|i| random_scene(&format!("t{i}"), 4, c, r, i)).collect();
            let test: Vec<_> = (0..2).map(|i| random_scene(&format!("s{i}"), 5, c, r, 50 + i)).collect();
            for run in
                study_runs(Ablation::Full).into_iter().filter(|r| !r.ablation || r.name == "ksgn-deep-external-t1")
            {
                let run_dir = dir.path().join(setting.name()).join(&run.name);
                std::fs::create_dir_all(&run_dir).unwrap();
                run.config(Preset::Quick, setting).save(&run_dir.join("config.toml")).unwrap();
                let factory: Box<ModelFactory> = Box::new(move |p: &tch::nn::Path| {
                    Ok(Box::new(TinyModel::new(p, c, r)) as Box<dyn ksgn_model::SceneGraphModel>)
                });
                let o = OptimConfig {
                    iterations: 6,
                    learning_rate: 0.01,
                    lambda_obj: 0.5,
                    class_weighting: ClassWeighting::None,
                };
                let v = ValidationConfig { interval: 3, ..ValidationConfig::default() };
                let validator = EvalValidator { labels, config: Default::default() };
                train_loop(&run_dir, &o, &v, 1, &train, &test, c, &*factory, None, &validator, &LoopHooks::default())
                    .unwrap();
                let vs = tch::nn::VarStore::new(tch::Device::Cpu);
                let model = factory(&vs.root()).unwrap();
                let metrics = evaluate_scans(model.as_ref(), &test, labels, &Default::default()).unwrap();
                let res = RunResult { model: run.label.clone(), setting, seed: 1, metrics };
                results.push((run, res, run_dir));
            }
        }
        write_reports(dir.path(), &results, "SYNTHETIC test note", true, "Knowledge sources: test\n").unwrap();
        let md = std::fs::read_to_string(dir.path().join("table2.md")).unwrap();
        for run in study_runs(Ablation::Off) {
            assert!(md.contains(&format!("| {} |", run.label)), "{} missing from\n{md}", run.label);
            assert!(
                md.contains(&format!("- {}: 5000 iterations", run.label)),
                "no training line of {}:\n{md}",
                run.label
            );
        }
        assert!(md.contains("- SGFN: 5000 iterations, atten_dropout = 0.0, classifier_dropout = 0.0, gnn_dropout = 0.0, class_weighting = none"), "{md}");
        assert!(md.contains("SYNTHETIC test note") && md.contains("Knowledge sources: test"));
        assert!(!md.contains("T = 1"), "ablation runs stay out of Table II");
        assert!(std::fs::read_to_string(dir.path().join("ablation.md")).unwrap().contains("T = 1"));
        for f in
            ["table2.tex", "table2.csv", "error_analysis.md", "plots/o160r26-val-re.png", "plots/o27r7-train-loss.svg"]
        {
            assert!(dir.path().join(f).exists(), "{f}");
        }
        let cmp = std::fs::read_to_string(dir.path().join("comparison.md")).unwrap();
        assert!(cmp.contains("| KSGN (external KG, deep supervision) | 1 | 2 |") && cmp.contains("; Δ "), "{cmp}");
        assert!(cmp.contains("| model | support | viewpoint | comparative | semantic |"), "{cmp}");
        assert!(cmp.contains("- viewpoint = left, right, front, behind, close by"), "{cmp}");
        assert!(cmp.contains("| o27r7 | KSGN (external KG, deep supervision) | 1 | 6 |"), "{cmp}");
        assert!(
            cmp.contains("KSGN (external KG, deep supervision) − KSGN (internal KG, deep supervision): RE Δ "),
            "{cmp}"
        );
        let ea = std::fs::read_to_string(dir.path().join("error_analysis.md")).unwrap();
        assert!(ea.contains("KSGN (external KG, deep supervision) — o27r7"), "{ea}");
    }
}
