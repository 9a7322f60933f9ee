//! `ksgn train`, `ksgn eval` and `ksgn reproduce`: flag parsing only; the work is in `ksgn-train`
//! and `ksgn-study`.

use anyhow::Context;
use ksgn_model::{KgMode, ModelKind};
use ksgn_run::{Preset, TrainConfig};
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;
use std::path::PathBuf;

/// A split by name; `val` is accepted for `validation` (3DSSG reports on its validation split
/// and names it so).
pub(crate) fn parse_split(s: &str) -> Result<Split, String> {
    let s = if s == "val" { "validation" } else { s };
    Split::ALL
        .into_iter()
        .find(|x| x.name() == s)
        .ok_or_else(|| format!("unknown split '{s}' (train, validation (or val) or test)"))
}

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// The network [default: ksgn]. With --config it must agree with the config's model.
    #[arg(long, value_enum, ignore_case = true)]
    pub model: Option<ModelKind>,
    /// KSGN's knowledge-graph mode.
    #[arg(long, value_enum, ignore_case = true)]
    pub kg: Option<KgMode>,
    /// The knowledge-graph file KSGN loads (written by `ksgn kg --out kg` as
    /// `kg/o160r26-external.safetensors`), relative to the working directory; needed unless --kg none.
    #[arg(long)]
    pub knowledge_graph: Option<PathBuf>,
    /// Label setting: o160r26 or o27r7 [default: o160r26]. With --config it must agree with the
    /// config's setting.
    #[arg(long)]
    pub setting: Option<Setting>,
    /// Dataset root (3RScan + 3DSSG layout or synthetic) or a prep cache directory.
    #[arg(long, conflicts_with = "scans")]
    pub data: Option<PathBuf>,
    /// The 3RScan root of a download, as for `ksgn prep`: the run's samples are prepared from it
    /// with the run's prep settings (or found, when that cache exists) and the run trains on
    /// that cache.
    #[arg(long)]
    pub scans: Option<PathBuf>,
    /// The 3DSSG root, when it is not the --scans root.
    #[arg(long, requires = "scans")]
    pub annotations: Option<PathBuf>,
    /// With --scans: the cache folder (default `<scans>/.ksgn-cache`, as `ksgn prep`'s).
    #[arg(long, requires = "scans")]
    pub cache: Option<PathBuf>,
    /// Recipe: quick (CPU-sized, synthetic default data) or paper (the paper's settings)
    /// [default: quick]. With --config it must agree with the config's preset.
    #[arg(long)]
    pub preset: Option<Preset>,
    /// Seed of every random choice (initialisation, scene order, sub-graphs, dropout).
    #[arg(long)]
    pub seed: Option<u64>,
    /// libtorch threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Device: cpu (default: the committed results and every bit-for-bit check are CPU runs),
    /// cuda or cuda:N (an error when libtorch sees no such GPU), or auto (the first GPU if any).
    #[arg(long, default_value = "cpu")]
    pub device: ksgn_model::DeviceChoice,
    /// Run directory (config.toml, metrics.csv, checkpoints/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// TOML config holding the whole run (see `config.toml` of any run); --kg, --knowledge-graph,
    /// --data, --seed, --threads, --out and --iterations given on the command line override it;
    /// --model, --setting and --preset must agree with it (a conflict is an error).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the run in --out from its last checkpoint; without --config the run's own saved
    /// config.toml is the recipe (flags as with --config).
    #[arg(long)]
    pub resume: bool,
    /// With --resume: train a finished run further, to a larger --iterations (the result equals
    /// a run given that budget from the start).
    #[arg(long, requires = "resume")]
    pub extend: bool,
    /// Override the iteration budget (the run's total, also with --resume --extend).
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Override the validation interval (validate and checkpoint every this many iterations,
    /// and at the end).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub validation_interval: Option<u64>,
    /// Hide the progress bar (and the progress lines).
    #[arg(long)]
    pub quiet: bool,
    /// Plain progress lines instead of a bar, even on a terminal (off a terminal they are the
    /// default): iteration, loss, it/s, ETA and the last validation.
    #[arg(long, conflicts_with = "quiet")]
    pub progress_lines: bool,
    /// Print the run's config (the preset's, or --config's, with the flags applied) as a
    /// commented TOML template, every key with its value, and exit without training.
    #[arg(long, conflicts_with_all = ["resume", "extend"])]
    pub print_config: bool,
}

/// A run stopped by Ctrl-C or SIGTERM after saving its state (the binary exits with 130).
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    // `--resume --out DIR` without --config continues DIR's own run: its saved config is the recipe.
    let saved = match (&args.out, args.resume && args.config.is_none()) {
        (Some(dir), true) => Some(dir.join("config.toml")).filter(|p| p.is_file()),
        _ => None,
    };
    let mut cfg = match args.config.as_ref().or(saved.as_ref()) {
        Some(p) => {
            let mut cfg = TrainConfig::load(p).with_context(|| format!("reading config {}", p.display()))?;
            check_agrees_with_config(args, &cfg, p)?;
            if let Some(dir) = saved.as_ref().and_then(|s| s.parent()) {
                // The run's own config: its paths as its readers find them, from any directory.
                let stored = cfg.clone();
                let find = |p: &std::path::Path| ksgn_run::resolve_run_path(dir, &stored, p);
                cfg.data = find(&stored.data).unwrap_or(stored.data.clone());
                cfg.knowledge_graph = stored.knowledge_graph.as_deref().map(|k| find(k).unwrap_or_else(|| k.into()));
            }
            cfg
        }
        None => TrainConfig::preset(
            args.preset.unwrap_or(Preset::Quick),
            args.model.unwrap_or(ModelKind::Ksgn),
            args.kg,
            args.setting.unwrap_or(Setting::O160R26),
        ),
    };
    if args.config.is_some() || saved.is_some() {
        // explicit flags still win over the file for the run-specific fields
        if let Some(kg) = args.kg {
            if let ksgn_model::ModelConfig::Ksgn(c) = &mut cfg.model {
                c.kg_mode = kg;
            }
        }
    }
    if let Some(k) = &args.knowledge_graph {
        // Relative to where the user typed it, whatever --out is.
        if !k.is_file() {
            anyhow::bail!(
                "--knowledge-graph {} does not exist (resolved from the working directory {}); `ksgn kg --out <dir>` writes <dir>/<setting>-<variant>.safetensors",
                k.display(),
                std::env::current_dir().unwrap_or_default().display()
            );
        }
        cfg.knowledge_graph = Some(k.clone());
    }
    if let Some(d) = &args.data {
        cfg.data = d.clone();
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(t) = args.threads {
        cfg.threads = t;
    }
    if let Some(o) = &args.out {
        cfg.out = o.clone();
    }
    if let Some(i) = args.iterations {
        cfg.optim.iterations = i;
    }
    if let Some(v) = args.validation_interval {
        cfg.validation.interval = v;
    }
    anchor_paths(&mut cfg)?;
    if args.print_config {
        print!("{}", ksgn_run::template::commented(&cfg).context("a config key has no comment (a bug)")?);
        return Ok(());
    }
    let progress =
        if args.progress_lines { ksgn_train::Progress::Lines } else { ksgn_train::Progress::auto(!args.quiet) };
    if let Some(scans) = &args.scans {
        cfg.data = prepare_download(scans, args, &cfg, progress != ksgn_train::Progress::Hidden)?;
        anchor_paths(&mut cfg)?;
    }
    let opts = ksgn_train::RunOptions {
        resume: args.resume,
        progress,
        stop: Some(ksgn_plumbing::interrupt::flag()),
        extend: args.extend,
        device: args.device,
    };
    let summary = match ksgn_train::train(&cfg, &opts) {
        Ok(s) => s,
        Err(e) => {
            let hint = resume_hint(&e, args);
            let e = anyhow::Error::from(e).context(format!("training in {}", cfg.out.display()));
            return Err(match hint {
                Some(h) => anyhow::anyhow!("{e:#}\n{h}"),
                None => e,
            });
        }
    };
    if summary.interrupted {
        return Err(Interrupted(format!(
            "{}\n(`ksgn train --resume --out {}` continues it)",
            summary.describe(),
            cfg.out.display()
        ))
        .into());
    }
    println!("{}", summary.describe());
    if summary.already_finished {
        let (done, dir) = (summary.state.iteration, cfg.out.display());
        eprintln!(
            "{dir} had already finished its {done} iterations; nothing was trained. To train it further, \
             to e.g. {} iterations in all: `ksgn train --resume --extend --out {dir} --iterations {}`",
            2 * done,
            2 * done
        );
    }
    Ok(())
}

/// A saved config's relative paths are relative to the directory its relative `out` is relative
/// to (`ksgn_run`'s `resolve`: a reader finds that directory from the run directory's path). With
/// an absolute `out`, or one that climbs with `..`, no such directory can be recovered, so the
/// data and knowledge-graph paths are stored absolute.
fn anchor_paths(cfg: &mut TrainConfig) -> anyhow::Result<()> {
    use std::path::Component;
    let plain = cfg.out.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if plain {
        return Ok(());
    }
    let absolute = |p: &std::path::Path| std::path::absolute(p).with_context(|| format!("resolving {}", p.display()));
    cfg.data = absolute(&cfg.data)?;
    if let Some(k) = &cfg.knowledge_graph {
        cfg.knowledge_graph = Some(absolute(k)?);
    }
    Ok(())
}

/// `--scans` (and `--annotations`, `--cache`): the prep cache of the download under the run's
/// own prep settings, prepared now unless it exists.
fn prepare_download(
    scans: &std::path::Path,
    args: &TrainArgs,
    cfg: &TrainConfig,
    progress: bool,
) -> anyhow::Result<PathBuf> {
    let roots = ksgn_pointcloud::cache::DatasetRoots::new(scans, args.annotations.as_deref());
    let cache = args.cache.clone().unwrap_or_else(|| scans.join(".ksgn-cache"));
    let ds = ksgn_pointcloud::cache::prepare_with_threads(
        &roots,
        &cfg.prep.prep_config(cfg.setting),
        &cache,
        progress,
        None,
        ksgn_pointcloud::drops::DropPolicy::default(),
    )
    .with_context(|| format!("preparing {} for the run", scans.display()))?;
    if progress {
        let how = if ds.summary.from_cache { "found" } else { "prepared" };
        eprintln!("[train] samples {how}: {}", ds.dir.display());
    }
    Ok(ds.dir)
}

/// The one command that does what a refused `--resume` most likely meant.
fn resume_hint(e: &ksgn_train::TrainError, args: &TrainArgs) -> Option<String> {
    use ksgn_train::TrainError as E;
    let cmd = |dir: &std::path::Path, total: u64| {
        format!("`ksgn train --resume --extend --out {} --iterations {total}`", dir.display())
    };
    Some(match e {
        E::BudgetChange { run_dir, saved, trained, finished: true, requested } if requested < saved => format!(
            "--iterations is the run's total budget, not the iterations to add; to train it {requested} iterations \
             further: {}",
            cmd(run_dir, trained + requested)
        ),
        E::BudgetChange { run_dir, saved, requested, .. } if requested < saved => {
            format!("to continue it to its {saved} iterations: `ksgn train --resume --out {}`", run_dir.display())
        }
        E::BudgetChange { run_dir, requested, .. } | E::FinishedShort { run_dir, requested, .. } => {
            format!("to train it on to {requested} iterations: {}", cmd(run_dir, *requested))
        }
        E::ResumeConflict { run_dir, field, requested, .. } => {
            let recipe = args.config.clone().unwrap_or_else(|| run_dir.join("config.toml"));
            let seed = if *field == "seed" { format!(" --seed {requested}") } else { String::new() };
            format!(
                "a run with that {field} is a new run: `ksgn train --config {}{seed} --out <new run directory>`",
                recipe.display()
            )
        }
        _ => return None,
    })
}

/// `--model`, `--setting` and `--preset` select a recipe; with `--config` the file is the recipe,
/// so a flag that names another one is refused rather than silently ignored.
fn check_agrees_with_config(args: &TrainArgs, cfg: &TrainConfig, path: &std::path::Path) -> anyhow::Result<()> {
    let conflict = |flag: &str, given: String, found: String| {
        anyhow::anyhow!(
            "--{flag} {given} conflicts with {}, which trains {flag} {found}: drop --{flag} or edit the config",
            path.display()
        )
    };
    if let Some(m) = args.model.filter(|m| *m != cfg.model.kind()) {
        return Err(conflict("model", m.to_string(), cfg.model.kind().to_string()));
    }
    if let Some(s) = args.setting.filter(|s| *s != cfg.setting) {
        return Err(conflict("setting", s.to_string(), cfg.setting.to_string()));
    }
    if let Some(p) = args.preset.filter(|p| *p != cfg.preset) {
        return Err(conflict("preset", p.name().to_string(), cfg.preset.name().to_string()));
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// A run directory written by `ksgn train` (its best checkpoint is evaluated).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Which split: test, validation (or val) or train (whole scans).
    #[arg(long, value_parser = parse_split, default_value = "test")]
    pub split: Split,
    /// Output directory of metrics.json, metrics.csv and per_class.csv (default: <run>/eval-<split>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Dataset root or prep cache to evaluate on instead of the one in the run's config (a
    /// dataset moved, or a run trained on another machine).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Inference precision: fp32, or bf16 weights and activations (fast only on CPUs with a bf16
    /// GEMM: AVX-512-BF16 or AMX; elsewhere libtorch's fallback is far slower than fp32).
    #[arg(long, value_enum, default_value_t = ksgn_model::Precision::Fp32)]
    pub precision: ksgn_model::Precision,
    /// Device: cpu (default: the committed results and every bit-for-bit check are CPU runs),
    /// cuda or cuda:N (an error when libtorch sees no such GPU), or auto (the first GPU if any).
    #[arg(long, default_value = "cpu")]
    pub device: ksgn_model::DeviceChoice,
}

pub fn run_eval(args: &EvalArgs) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| args.checkpoint.join(format!("eval-{}", args.split.name())));
    let pictures = ksgn_train::EvalPictures { top_confused: Some(TOP_CONFUSED), learned_graph: true };
    let e = ksgn_train::evaluate_run(
        &args.checkpoint,
        args.data.as_deref(),
        args.split,
        args.precision,
        args.device,
        &out,
        &pictures,
    )
    .with_context(|| format!("evaluating {}", args.checkpoint.display()))?;
    print!("{}", evaluated_header(&e, args.split, args.device));
    print!("{}", metric_lines(&e.metrics));
    println!("wrote:");
    for f in &e.files {
        println!("  {}", f.display());
    }
    Ok(())
}

/// Classes in `confusion-top<N>.png`: as many as stay legible beside each other.
const TOP_CONFUSED: usize = 30;

/// What `ksgn eval` evaluated: the checkpoint with its iteration, the split and the device.
fn evaluated_header(e: &ksgn_train::Evaluation, split: Split, device: ksgn_model::DeviceChoice) -> String {
    let name = ksgn_model::device_name(e.device);
    let device = match device {
        ksgn_model::DeviceChoice::Auto => format!("{name} (chosen by --device auto)"),
        _ => name,
    };
    let kind = e.checkpoint.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
    let kind = if kind.starts_with("best") { "best validation checkpoint" } else { "last checkpoint" };
    format!(
        "checkpoint  {} ({kind}, iteration {})\nsplit       {} ({} scans)\ndevice      {device}\n",
        e.checkpoint.display(),
        e.iteration,
        split.name(),
        e.metrics.counts.scenes
    )
}

/// One line per metric; the counts (`count_*`) as integers.
fn metric_lines(m: &ksgn_eval::Metrics) -> String {
    m.scalars()
        .into_iter()
        .map(|(k, v)| if k.starts_with("count_") { format!("{k:<34} {v:.0}\n") } else { format!("{k:<34} {v:.4}\n") })
        .collect()
}

#[derive(clap::Args, Debug)]
pub struct ReproduceArgs {
    /// Recipe: quick (CPU-sized, embedded synthetic default dataset; Table II's 8 rows × 3 seeds
    /// = 24 runs take about 45 min on 2 cores, by the stage times in results/README.md) or paper.
    #[arg(long, default_value = "quick")]
    pub preset: Preset,
    /// Real 3RScan root (`--scans` is the same flag; also the 3DSSG files unless --annotations
    /// names their folder); without it the embedded synthetic default dataset is generated.
    #[arg(long, visible_alias = "scans")]
    pub data: Option<PathBuf>,
    /// The 3DSSG root, when it is not the 3RScan root.
    #[arg(long, requires = "data")]
    pub annotations: Option<PathBuf>,
    /// Where the prepared samples go (default `<data>/.ksgn-cache`, inside the dataset).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Number of seeds per run (tables report mean ± SD; differences pool the seeds).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Seeds of the ablation rows (default: --seeds).
    #[arg(long, requires = "ablate")]
    pub ablation_seeds: Option<u64>,
    /// libtorch threads per run. Small graphs gain nothing from a second thread (measured: a
    /// second OpenMP thread slows the quick runs down), so the default is 1 with `--jobs` runs at once.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Device of every run's training and evaluation (and of a `--plan`'s tasks): cpu (default,
    /// as the committed study), cuda, cuda:N or auto. With a GPU, keep `--jobs` at 1 per GPU.
    #[arg(long, default_value = "cpu")]
    pub device: ksgn_model::DeviceChoice,
    /// Runs trained at once, each in its own `ksgn train` process (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory of tables, plots, runs and README.md, and of the synthetic default
    /// dataset (`<out>/data/synth-default`, about 2 GB) unless --data-dir names another place.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Where the synthetic default dataset is generated (default `<out>/data/synth-default`);
    /// the start of the study names it.
    #[arg(long, conflicts_with = "data")]
    pub data_dir: Option<PathBuf>,
    /// Add the ablation table: `knowledge` (the default of a bare --ablate: KSGN with no graph,
    /// and external without deep supervision) or `full` (also the statistics graph, the dot
    /// readout, each source left out, T = 1, 2, internal / no graph without deep supervision).
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "knowledge")]
    pub ablate: Option<AblationArg>,
    /// Iterations of every run instead of the preset's (a first look; results/README.md quotes
    /// the command line).
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Validation interval of every run instead of the preset's.
    #[arg(long)]
    pub validation_interval: Option<u64>,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// A committed table2.csv (e.g. results/table2.csv) to compare the fresh Table II with:
    /// prints "identical" or every cell that differs and by how much.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Also train seed 1 of every Table II run on to twice its budget and report in plateau.md
    /// whether that moves any row beyond its bootstrap interval.
    #[arg(long)]
    pub plateau_check: bool,
    /// Also run the knowledge probe at full size: KSGN with the probe's external graph against
    /// internal and no graph where only knowledge can decide, trained as the study trains KSGN
    /// (probe/, probe.md) and with deep supervision (probe-deep/, probe-deep-supervision.md).
    #[arg(long)]
    pub probe: bool,
    /// Write the study's runs as independent tasks into DIR instead of training them: a SLURM
    /// job array (DIR/study.sbatch) and a job list for GNU parallel (DIR/jobs.txt), each task one
    /// `ksgn train` and `ksgn eval`; then `--collect` (DIR/collect.sh) builds the tables. The
    /// dataset, prep and knowledge graphs are made now.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["collect", "plateau_check", "probe", "compare"])]
    pub plan: Option<PathBuf>,
    /// Build the tables from the run directories that a plan's tasks finished (trains nothing:
    /// an unfinished run is an error naming it).
    #[arg(long, conflicts_with_all = ["plateau_check", "probe"])]
    pub collect: bool,
    /// Sources of the external knowledge graph (real Visual Genome / ConceptNet dumps, 300-d
    /// GloVe), as for `ksgn kg`.
    #[command(flatten)]
    pub kg_sources: crate::kg::KgSourceArgs,
}

/// The ablation rows of `ksgn reproduce --ablate` (`ksgn_study::Ablation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AblationArg {
    Knowledge,
    Full,
}

pub fn run_reproduce(args: &ReproduceArgs) -> anyhow::Result<()> {
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let opts = ksgn_study::ReproduceOptions {
        preset: args.preset,
        data: args.data.clone(),
        seeds: args.seeds,
        ablation_seeds: args.ablation_seeds,
        threads: args.threads,
        out: args.out.clone(),
        ablate: match args.ablate {
            None => ksgn_study::Ablation::Off,
            Some(AblationArg::Knowledge) => ksgn_study::Ablation::Knowledge,
            Some(AblationArg::Full) => ksgn_study::Ablation::Full,
        },
        progress: !args.quiet,
        jobs: args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
        iterations: args.iterations,
        validation_interval: args.validation_interval,
        command,
        compare: args.compare.clone(),
        kg_sources: args.kg_sources.to_sources(!args.quiet),
        plateau_check: args.plateau_check,
        probe: args.probe,
        device: args.device,
        annotations: args.annotations.clone(),
        cache: args.cache.clone(),
        data_dir: args.data_dir.clone(),
    };
    let exe = std::env::current_exe().context("locating the ksgn executable")?;
    let report = if let Some(dir) = &args.plan {
        // The same study, collected: every flag but --plan, with --collect.
        let mut collect: Vec<String> = Vec::new();
        let mut words = std::env::args().skip(1);
        while let Some(w) = words.next() {
            if w == "--plan" {
                words.next();
            } else if !w.starts_with("--plan=") {
                collect.push(w);
            }
        }
        collect.insert(0, exe.display().to_string());
        collect.push("--collect".into());
        let collect: Vec<String> = collect.iter().map(|w| ksgn_study::plan::shell_word(w)).collect();
        ksgn_study::plan::write_plan(&opts, dir, &exe, &collect.join(" ")).context("planning the study")?
    } else if args.collect {
        ksgn_study::reproduce(&opts, &ksgn_study::plan::Collect).context("collecting the study")?
    } else {
        let launcher = ChildTrainer { exe, progress: !args.quiet, device: args.device };
        match ksgn_study::reproduce(&opts, &launcher) {
            Err(_) if ksgn_plumbing::interrupt::requested() => {
                return Err(Interrupted(
                    "reproduce: interrupted; every run saved its state, and the same command resumes the study".into(),
                )
                .into())
            }
            r => r.context("reproduction study")?,
        }
    };
    println!("{report}");
    Ok(())
}

/// Trains each run of the study as its own `ksgn train --resume --extend --quiet --config <run>/requested.toml`
/// process (the flag names are this binary's, so the launcher lives here).
struct ChildTrainer {
    exe: PathBuf,
    /// Progress lines from every child (several children share one terminal, so no bars).
    progress: bool,
    device: ksgn_model::DeviceChoice,
}

impl ksgn_study::Launcher for ChildTrainer {
    fn device(&self) -> ksgn_model::DeviceChoice {
        self.device
    }

    fn train(&self, cfg: &TrainConfig) -> ksgn_study::Result<()> {
        let failed = |msg: String| ksgn_study::StudyError::Launch { msg };
        if ksgn_plumbing::interrupt::requested() {
            return Err(failed(format!("interrupted before training {}", cfg.out.display())));
        }
        ksgn_plumbing::create_dir_all(&cfg.out)?;
        let requested = cfg.out.join(ksgn_study::plan::REQUESTED_CONFIG);
        cfg.save(&requested)?;
        let mut command = std::process::Command::new(&self.exe);
        command
            .args([
                "train",
                "--resume",
                "--extend",
                if self.progress { "--progress-lines" } else { "--quiet" },
                "--device",
                &self.device.to_string(),
                "--config",
            ])
            .arg(&requested)
            .stdout(std::process::Stdio::null());
        die_with_parent(&mut command);
        let status = command.status().map_err(|e| failed(format!("starting {}: {e}", self.exe.display())))?;
        if !status.success() {
            return Err(failed(format!(
                "`{} train --config {}` failed ({status})",
                self.exe.display(),
                requested.display()
            )));
        }
        Ok(())
    }
}

/// Makes the child get SIGKILL when this process dies, however it dies: a `ksgn reproduce`
/// killed between or during runs leaves no orphaned `ksgn train` behind (the rerun would find its
/// run directory locked). The signal follows the *thread* that spawned the child; the study's
/// worker thread that spawns it also waits for it.
#[cfg(target_os = "linux")]
fn die_with_parent(command: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: only async-signal-safe calls (getpid family, prctl, _exit) between fork and exec.
    let parent = unsafe { libc::getpid() };
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died before the prctl took effect.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_command: &mut std::process::Command) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_print_as_integers_and_metrics_with_four_decimals() {
        let committed =
            concat!(env!("CARGO_MANIFEST_DIR"), "/../../results/runs/o160r26/sgfn-seed1/eval-test/metrics.json");
        let mut m = ksgn_eval::Metrics::read_json(std::path::Path::new(committed)).unwrap();
        (m.re, m.counts.scenes) = (0.25, 240);
        let text = metric_lines(&m);
        assert!(text.lines().any(|l| l.split_whitespace().eq(["count_scenes", "240"])), "{text}");
        assert!(text.lines().any(|l| l.split_whitespace().eq(["re", "0.2500"])), "{text}");
        assert!(text.lines().filter(|l| l.starts_with("count_")).all(|l| !l.contains('.')), "{text}");
    }

    #[test]
    fn splits_parse_by_name_and_val_is_validation() {
        assert_eq!(parse_split("val"), Ok(Split::Validation));
        for s in Split::ALL {
            assert_eq!(parse_split(s.name()), Ok(s));
        }
        let e = parse_split("dev").unwrap_err();
        assert!(e.contains("'dev'") && e.contains("val"), "{e}");
    }
}
