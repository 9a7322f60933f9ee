//! The knowledge probe: a test of the knowledge machinery, not of the data.
//!
//! [`run_probe`] generates the probe dataset (`ksgn_synth::probe`: twin classes with one
//! geometry that only their parent class tells apart), preps it, builds the probe graph from the
//! generator's own rule table (`ksgn_kg_build::build_probe`) and its internal twin
//! (`KnowledgeGraph::internal`), trains KSGN (quick preset, O160R26) with `kg_mode` none,
//! internal and external, evaluates each best checkpoint on the test split and reports per mode
//! RE and Obj@1 of the twin classes, with scene-level paired bootstrap differences to `none`.
//! External must beat none on both with an interval above 0 ([`ProbeReport::external_beats_none`]),
//! else the knowledge path is broken whatever the default dataset shows.
//!
//! The probe is O160R26-only (RIO27 maps cushion onto pillow). What makes knowledge matter is
//! stated, not hidden: a small training split (half the scans) and a short budget.
//! [`ProbeOptions::deep_supervision`] trains every mode with KSGN's deep supervision; the
//! external graph beats none only with it (`tests/probe.rs` says what was measured).

use crate::significance::pooled_over_seeds;
use crate::{Launcher, Result};
use ksgn_eval::{paired_bootstrap, BootstrapConfig, Metrics, PairedDifference, RatioMetric, RunResult, SceneCounts};
use ksgn_kg_build::{build_probe, KgSources, KnowledgeGraph, RuleTriplet};
use ksgn_model::{KgMode, ModelKind};
use ksgn_plumbing::{create_dir_all, write_atomic};
use ksgn_run::{Preset, TrainConfig};
use ksgn_synth::probe::ProbeConfig;
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The probe's one setting.
pub const PROBE_SETTING: Setting = Setting::O160R26;

/// The generator's rules as the knowledge graph's plain triplets (`twin predicate parent`).
pub fn rule_triplets() -> Vec<RuleTriplet> {
    ksgn_synth::probe::rules().iter().map(|r| RuleTriplet::new(r.twin, r.predicate_name(), r.parent)).collect()
}

/// Class indices (O160R26) of the twin classes.
pub fn twin_class_indices() -> Vec<usize> {
    let labels = PROBE_SETTING.labels();
    ksgn_synth::probe::twin_classes()
        .iter()
        .map(|t| labels.classes.iter().position(|c| c == t).expect("twins are O160R26 classes"))
        .collect()
}

/// Sizes and budget of one probe.
#[derive(Debug, Clone)]
pub struct ProbeOptions {
    /// `small` (CI) or `full` (the study): [`ProbeConfig::preset`].
    pub size: String,
    /// Data, graphs, runs and the report go here.
    pub out: PathBuf,
    /// Dataset seed.
    pub data_seed: u64,
    /// Run seeds 1..=seeds for every mode.
    pub seeds: u64,
    pub modes: Vec<KgMode>,
    /// Training iterations of every run (the quick preset's other settings).
    pub iterations: u64,
    pub validation_interval: u64,
    /// libtorch threads per run.
    pub threads: usize,
    /// Runs trained at once (through the launcher, as the study's).
    pub jobs: usize,
    pub bootstrap: BootstrapConfig,
    pub progress: bool,
    /// Edge sources left out of the graph modes (ablations of the probe graph: `manual` = the
    /// predicate category matrix, `visual_genome` = the rule edges); runs go to `<mode>-drop-…`.
    pub drop_sources: Vec<ksgn_kg_build::EdgeSource>,
    /// KSGN's readout for every mode (`None` = the preset's, the paper's MLP heads); runs of
    /// another readout go to `<mode>-<readout>-…`. `dot` needs a graph, so `none` keeps `mlp`.
    pub readout: Option<ksgn_model::ksgn::Readout>,
    /// KSGN's deep supervision for every mode, `none` included (`ksgn_model::ksgn::Config::
    /// deep_supervision`); runs go to `<mode>-deep-…`.
    pub deep_supervision: bool,
}

impl ProbeOptions {
    /// The CI size: 48 scans (24 train), one seed, 600 iterations per run.
    pub fn small(out: &Path) -> Self {
        ProbeOptions {
            size: "small".into(),
            out: out.to_path_buf(),
            data_seed: 0,
            seeds: 1,
            modes: vec![KgMode::None, KgMode::Internal, KgMode::External],
            iterations: 600,
            validation_interval: 200,
            threads: 1,
            jobs: 1,
            bootstrap: BootstrapConfig { resamples: 2_000, seed: 0, confidence: 0.95 },
            progress: false,
            drop_sources: Vec::new(),
            readout: None,
            deep_supervision: false,
        }
    }

    /// The study size: 240 scans (120 train), three seeds, 2,000 iterations per run.
    pub fn full(out: &Path) -> Self {
        ProbeOptions {
            size: "full".into(),
            seeds: 3,
            iterations: 2_000,
            validation_interval: 500,
            bootstrap: crate::significance::BOOTSTRAP,
            ..ProbeOptions::small(out)
        }
    }

    /// The training config of one probe run.
    pub fn run_config(&self, mode: KgMode, seed: u64, prep_dir: &Path, kg: Option<PathBuf>) -> TrainConfig {
        let mut cfg = TrainConfig::preset(Preset::Quick, ModelKind::Ksgn, Some(mode), PROBE_SETTING);
        cfg.data = prep_dir.to_path_buf();
        cfg.seed = seed;
        cfg.threads = self.threads;
        let mut name = mode_name(mode).to_string();
        if let ksgn_model::ModelConfig::Ksgn(c) = &mut cfg.model {
            c.deep_supervision = self.deep_supervision;
            if self.deep_supervision {
                name.push_str("-deep");
            }
            // Graph edges and the dot readout exist only with a graph.
            if mode != KgMode::None {
                c.drop_sources = self.drop_sources.clone();
                for s in &self.drop_sources {
                    name.push_str(&format!(
                        "-drop-{}",
                        serde_json::to_string(s).expect("serialises").trim_matches('"')
                    ));
                }
                if let Some(r) = self.readout.filter(|r| Some(*r) != c.readout) {
                    c.readout = Some(r);
                    name.push_str(&format!("-{}", serde_json::to_string(&r).expect("serialises").trim_matches('"')));
                }
            }
        }
        cfg.out = self.out.join("runs").join(format!("{name}-seed{seed}"));
        cfg.knowledge_graph = kg;
        cfg.optim.iterations = self.iterations;
        cfg.validation.interval = self.validation_interval;
        cfg
    }
}

pub fn mode_name(mode: KgMode) -> &'static str {
    match mode {
        KgMode::External => "external",
        KgMode::Internal => "internal",
        KgMode::Stats => "stats",
        KgMode::None => "none",
    }
}

/// One mode's test results, pooled over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct ModeResult {
    pub mode: String,
    pub seeds: u64,
    pub re: f64,
    pub twin_obj_at_1: f64,
    pub obj_at_1: f64,
    /// Per seed: (RE, twin Obj@1).
    pub per_seed: Vec<(f64, f64)>,
    /// Training + evaluation wall time over the seeds.
    pub seconds: f64,
}

/// `a − b` on one metric.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeDifference {
    pub a: String,
    pub b: String,
    /// `re` or `twin_obj_at_1`.
    pub metric: String,
    pub difference: PairedDifference,
}

/// What [`run_probe`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeReport {
    pub size: String,
    /// Scans per split (train, validation, test).
    pub scans: [usize; 3],
    /// Twin objects in the test scans (the Obj@1 denominator per seed).
    pub test_twins: u64,
    /// Ground-truth pairs in the test scans (the RE denominator per seed).
    pub test_pairs: u64,
    pub iterations: u64,
    /// Every mode trained with KSGN's deep supervision ([`ProbeOptions::deep_supervision`]).
    pub deep_supervision: bool,
    pub seeds: u64,
    pub rules: Vec<RuleTriplet>,
    pub modes: Vec<ModeResult>,
    pub differences: Vec<ProbeDifference>,
    pub bootstrap: BootstrapConfig,
    /// Stage wall times: data, prep, graphs.
    pub stage_seconds: Vec<(String, f64)>,
    pub total_seconds: f64,
}

impl ProbeReport {
    pub fn difference(&self, a: &str, b: &str, metric: &str) -> Option<&PairedDifference> {
        self.differences.iter().find(|d| d.a == a && d.b == b && d.metric == metric).map(|d| &d.difference)
    }

    /// External − none has an interval above 0 on both twin Obj@1 and RE.
    pub fn external_beats_none(&self) -> bool {
        ["twin_obj_at_1", "re"].iter().all(|m| self.difference("external", "none", m).is_some_and(|d| d.lower > 0.0))
    }

    /// `probe.md`.
    pub fn markdown(&self) -> String {
        let pct = |x: f64| if x.is_finite() { format!("{:.1}", 100.0 * x) } else { "–".into() };
        let mut s = String::from("# Knowledge probe (O160R26, test split)\n\n");
        let _ = writeln!(
            s,
            "Twin classes share one geometry (shape, size, height above the floor) and differ only in what they rest \
             on; the external graph holds exactly the generator's rules. Size `{}`: {} / {} / {} train / validation / \
             test scans, {} twin objects and {} ground-truth pairs in the test scans; KSGN quick preset{}, {} iterations, \
             seeds 1..={}. Knowledge is made to matter by a small training split and a short budget.\n",
            self.size,
            self.scans[0],
            self.scans[1],
            self.scans[2],
            self.test_twins,
            self.test_pairs,
            if self.deep_supervision { " with deep supervision in every mode" } else { "" },
            self.iterations,
            self.seeds
        );
        s.push_str("Rules (twin, predicate, parent):\n\n");
        for r in &self.rules {
            let _ = writeln!(s, "- {} — {} — {}", r.subject, r.predicate, r.object);
        }
        s.push_str("\n| kg_mode | seeds | RE | Obj@1 (twins) | Obj@1 (all) | per seed (RE / twin Obj@1) | seconds |\n");
        s.push_str("|---|---:|---:|---:|---:|---|---:|\n");
        for m in &self.modes {
            let per: Vec<String> = m.per_seed.iter().map(|(a, b)| format!("{} / {}", pct(*a), pct(*b))).collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {:.0} |",
                m.mode,
                m.seeds,
                pct(m.re),
                pct(m.twin_obj_at_1),
                pct(m.obj_at_1),
                per.join(", "),
                m.seconds
            );
        }
        let _ = writeln!(
            s,
            "\nPaired differences (points; pooled over seeds; {:.0} % percentile interval of {} resamples of test \
             scenes, seed {}; **bold** when it excludes 0):\n",
            100.0 * self.bootstrap.confidence,
            self.bootstrap.resamples,
            self.bootstrap.seed
        );
        s.push_str("| difference | RE | Obj@1 (twins) |\n|---|---|---|\n");
        let mut pairs: Vec<(&str, &str)> = Vec::new();
        for d in &self.differences {
            if !pairs.contains(&(d.a.as_str(), d.b.as_str())) {
                pairs.push((&d.a, &d.b));
            }
        }
        for (a, b) in pairs {
            let cell = |m: &str| match self.difference(a, b, m) {
                Some(d) => {
                    let t = format!("{:+.1} [{:+.1}, {:+.1}]", 100.0 * d.difference, 100.0 * d.lower, 100.0 * d.upper);
                    if d.lower > 0.0 || d.upper < 0.0 {
                        format!("**{t}**")
                    } else {
                        t
                    }
                }
                None => "–".into(),
            };
            let _ = writeln!(s, "| {a} − {b} | {} | {} |", cell("re"), cell("twin_obj_at_1"));
        }
        let verdict = if self.external_beats_none() {
            "external beats none on both (the knowledge path carries the rules)"
        } else {
            "external does NOT beat none on both: the knowledge path is broken or too weak at this size"
        };
        let _ = writeln!(s, "\nVerdict: {verdict}.\n");
        let stages: Vec<String> = self.stage_seconds.iter().map(|(k, v)| format!("{k} {v:.0} s")).collect();
        let _ = writeln!(
            s,
            "Time: {:.0} s of stages ({}; the runs' training and evaluation as in the table, each counted though they run `jobs` at a time; summed over invocations).",
            self.total_seconds,
            stages.join(", ")
        );
        s
    }
}

/// Generates, preps, builds the graphs, trains every mode and seed through `launcher`,
/// evaluates on the test split and writes `probe.md` and `probe.json` into `opts.out`.
/// Finished stages (dataset, graphs, evaluated runs) are kept on a rerun.
pub fn run_probe(opts: &ProbeOptions, launcher: &dyn Launcher) -> Result<ProbeReport> {
    create_dir_all(&opts.out)?;
    // Stage times are summed over invocations (`stages.json`), so a rerun that finds the probe
    // done reports what it cost, not the seconds of finding it done.
    let times_path = opts.out.join("stages.json");
    let mut times = crate::StageTimes::load(&times_path);

    let t = Instant::now();
    let data = opts.out.join("data");
    let synth = ProbeConfig { seed: opts.data_seed, ..ProbeConfig::preset(&opts.size)? };
    // The split lists are written last: their presence marks a complete dataset.
    if !data.join(Split::Test.scans_file()).exists() {
        ksgn_synth::probe::generate_probe(&data, &synth, opts.progress)?;
    }
    times.add("data", t.elapsed().as_secs_f64(), &times_path)?;

    let t = Instant::now();
    let base = opts.run_config(KgMode::None, 1, &data, None);
    let prep = ksgn_pointcloud::cache::prepare(
        &data,
        &base.prep.prep_config(PROBE_SETTING),
        &data.join(".ksgn-cache"),
        opts.progress,
    )?;
    times.add("prep", t.elapsed().as_secs_f64(), &times_path)?;

    let t = Instant::now();
    let kg_dir = opts.out.join("kg");
    create_dir_all(&kg_dir)?;
    let ext_path = kg_dir.join("probe-external.safetensors");
    let int_path = kg_dir.join("probe-internal.safetensors");
    if !ext_path.exists() || !int_path.exists() {
        let (ext, _, _) = build_probe(PROBE_SETTING, &rule_triplets(), &KgSources::default())?;
        KnowledgeGraph::internal(PROBE_SETTING, &ext)?.save(&int_path)?;
        ext.save(&ext_path)?;
    }
    times.add("graphs", t.elapsed().as_secs_f64(), &times_path)?;

    // Every run first, `jobs` at a time; the loop below reads their test metrics.
    let mut jobs = Vec::new();
    for &mode in &opts.modes {
        let kg = match mode {
            KgMode::External => Some(ext_path.clone()),
            KgMode::Internal => Some(int_path.clone()),
            KgMode::None => None,
            KgMode::Stats => return Err(crate::StudyError::Probe("kg_mode stats has no probe graph".into())),
        };
        for seed in 1..=opts.seeds.max(1) {
            jobs.push((
                format!("probe {} seed {seed}", mode_name(mode)),
                opts.run_config(mode, seed, &prep.dir, kg.clone()),
            ));
        }
    }
    let seeds = opts.seeds.max(1) as usize;
    let times = crate::run_all(launcher, &jobs, opts.jobs, times, &times_path)?;
    let stage = |name: &str| times.stages.get(name).copied().unwrap_or(0.0);
    let runs: f64 =
        jobs.iter().flat_map(|(name, _)| [format!("train {name}"), format!("eval {name}")]).map(|s| stage(&s)).sum();
    let stages: Vec<(String, f64)> = ["data", "prep", "graphs"]
        .iter()
        .map(|&k| (k.to_string(), stage(k)))
        .chain([("runs".to_string(), runs)])
        .collect();

    let twins = twin_class_indices();
    let mut modes = Vec::new();
    let mut pooled: Vec<(String, Vec<SceneCounts>)> = Vec::new();
    let (mut test_twins, mut test_pairs) = (0, 0);
    // `jobs` holds each mode's seeds in order; `run_all` has trained and evaluated them all.
    for (&mode, mode_jobs) in opts.modes.iter().zip(jobs.chunks(seeds)) {
        // Training and test evaluation of the mode's runs, summed over invocations.
        let seconds: f64 = mode_jobs
            .iter()
            .flat_map(|(name, _)| [format!("train {name}"), format!("eval {name}")])
            .filter_map(|stage| times.stages.get(&stage))
            .sum();
        let mut results = Vec::new();
        for (seed, (_, cfg)) in (1..).zip(mode_jobs) {
            let metrics = Metrics::read_json(cfg.out.join("eval-test").join("metrics.json"))?;
            results.push(RunResult { model: mode_name(mode).into(), setting: PROBE_SETTING, seed, metrics });
        }
        let restricted: Vec<RunResult> = results
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.metrics.per_scene = r.metrics.per_scene.iter().map(|s| s.restricted_to_classes(&twins)).collect();
                r
            })
            .collect();
        let counts = pooled_over_seeds(&restricted.iter().collect::<Vec<_>>());
        test_twins = RatioMetric::ObjAt1.total(&restricted[0].metrics.per_scene).total;
        test_pairs = RatioMetric::Re.total(&restricted[0].metrics.per_scene).total;
        modes.push(ModeResult {
            mode: mode_name(mode).into(),
            seeds: results.len() as u64,
            re: RatioMetric::Re.value(&counts),
            twin_obj_at_1: RatioMetric::ObjAt1.value(&counts),
            obj_at_1: RatioMetric::ObjAt1.value(&pooled_over_seeds(&results.iter().collect::<Vec<_>>())),
            per_seed: restricted
                .iter()
                .map(|r| (RatioMetric::Re.value(&r.metrics.per_scene), RatioMetric::ObjAt1.value(&r.metrics.per_scene)))
                .collect(),
            seconds,
        });
        pooled.push((mode_name(mode).into(), counts));
    }

    let mut differences = Vec::new();
    for (a, b) in [("external", "none"), ("internal", "none"), ("external", "internal")] {
        let (Some(ca), Some(cb)) =
            (pooled.iter().find(|p| p.0 == a).map(|p| &p.1), pooled.iter().find(|p| p.0 == b).map(|p| &p.1))
        else {
            continue;
        };
        for (metric, name) in [(RatioMetric::Re, "re"), (RatioMetric::ObjAt1, "twin_obj_at_1")] {
            let difference = paired_bootstrap(ca, cb, metric, &opts.bootstrap)?;
            differences.push(ProbeDifference { a: a.into(), b: b.into(), metric: name.into(), difference });
        }
    }
    let splits = ksgn_pointcloud::cache::list_scans(&data)?;
    let count = |s: Split| splits.iter().filter(|(x, _)| *x == s).count();
    let report = ProbeReport {
        size: opts.size.clone(),
        scans: [count(Split::Train), count(Split::Validation), count(Split::Test)],
        test_twins,
        test_pairs,
        iterations: opts.iterations,
        deep_supervision: opts.deep_supervision,
        seeds: opts.seeds.max(1),
        rules: rule_triplets(),
        modes,
        differences,
        bootstrap: opts.bootstrap,
        total_seconds: stages.iter().map(|s| s.1).sum(),
        stage_seconds: stages,
    };
    write_atomic(&opts.out.join("probe.md"), report.markdown().as_bytes())?;
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    write_atomic(&opts.out.join("probe.json"), json.as_bytes())?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_synth::probe::TWIN_PAIRS;

    /// The probe graph built from the generator's table has a subject→object edge exactly for
    /// every rule and nowhere else, with the rule's predicate.
    #[test]
    fn probe_graph_encodes_exactly_the_generator_rules() {
        let (kg, _, _) = build_probe(PROBE_SETTING, &rule_triplets(), &KgSources::default()).unwrap();
        let labels = PROBE_SETTING.labels();
        let preds = labels.kg_predicate_names();
        let id = |n: &str| labels.classes.iter().position(|c| c == n).unwrap();
        let mut want: Vec<(usize, usize)> = Vec::new();
        for pair in &TWIN_PAIRS {
            for r in pair.rules {
                want.push((id(r.twin), id(r.parent)));
                let p = preds.iter().position(|x| *x == r.predicate_name()).unwrap();
                assert!(kg.obj_pred.get(0, id(r.twin), p) > 0.0 && kg.pred_obj.get(1, p, id(r.parent)) > 0.0);
            }
        }
        let c = labels.n_classes();
        let got: Vec<(usize, usize)> =
            (0..c).flat_map(|s| (0..c).map(move |o| (s, o))).filter(|&(s, o)| kg.obj_obj.get(0, s, o) > 0.0).collect();
        want.sort();
        assert_eq!(got, want);
        assert_eq!(twin_class_indices().len(), 4);
    }
}
