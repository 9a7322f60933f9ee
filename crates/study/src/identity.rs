//! A run's identity: its directory name (without the `-seed<N>` suffix) and its table label,
//! both derived from its [`TrainConfig`] alone, so the study (which names the runs it trains)
//! and `ksgn table` (which reads any runs back) cannot disagree on which runs form one row.
//!
//! Every field that makes two runs different rows is part of it: the model, KSGN's graph mode,
//! readout, deep supervision, message-passing steps, dropped edge sources and graph file, and
//! any other model or optimiser field that differs from the run's preset (dropout, widths,
//! learning rate, λ, class weighting). The seed, the setting, the data and the budget
//! (iterations, validation) are not: runs that differ only in those are seeds or settings of
//! one row, or the same row trained for longer.
//!
//! The spelling keeps the study's record: variations of the network (readout, deep supervision)
//! keep the graph in the label (`KSGN (external KG, dot readout)`, `ksgn-dot-external`), while
//! variations of the recipe on the external graph (steps, sources, graph file) say `external`
//! and leave it out of the name (`KSGN (external, T = 1)`, `ksgn-t1`).

use ksgn_kg_build::EdgeSource;
use ksgn_model::ksgn::Readout;
use ksgn_model::{KgMode, ModelConfig};
use ksgn_run::{Preset, TrainConfig};
use std::collections::BTreeMap;

/// A run's name (its directory is `<name>-seed<seed>`) and its row label.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunIdentity {
    pub name: String,
    pub label: String,
}

/// The identity of the run `cfg` trains (module doc).
pub fn run_identity(cfg: &TrainConfig) -> RunIdentity {
    let kind = cfg.model.kind();
    let mut name = vec![kind.id().to_string()];
    let mut label_parts = Vec::new();
    if let ModelConfig::Ksgn(k) = &cfg.model {
        ksgn_parts(cfg, k, &mut name, &mut label_parts);
    }
    for (key, value) in tuning_differences(cfg) {
        name.push(format!("{}-{}", key.replace('_', "-"), name_token(&value)));
        label_parts.push(format!("{key} = {value}"));
    }
    let label = if label_parts.is_empty() {
        kind.name().to_string()
    } else {
        format!("{} ({})", kind.name(), label_parts.join(", "))
    };
    RunIdentity { name: name.join("-"), label }
}

/// KSGN's graph mode and variations, in the study's spelling (module doc).
fn ksgn_parts(cfg: &TrainConfig, k: &ksgn_model::ksgn::Config, name: &mut Vec<String>, label: &mut Vec<String>) {
    let mut network = Vec::new();
    if k.readout() == Readout::Dot {
        network.push(("dot", "dot readout".to_string()));
    }
    if k.deep_supervision {
        network.push(("deep", "deep supervision".to_string()));
    }
    let mut recipe: Vec<(String, String)> = Vec::new();
    if k.steps != preset_ksgn(cfg.preset).steps {
        recipe.push((format!("t{}", k.steps), format!("T = {}", k.steps)));
    }
    for s in &k.drop_sources {
        recipe.push((format!("no-{}", source_id(*s)), format!("without {}", source_label(*s))));
    }
    if let Some(g) = graph_variation(cfg) {
        recipe.push(match g.as_str() {
            "external-no-fallback" => ("no-fallback".into(), "ConceptNet without WordNet fallback".into()),
            _ => (format!("graph-{}", name_token(&g)), format!("graph {g}")),
        });
    }
    let (mode_id, mode_label, mode_short) = match k.kg_mode {
        KgMode::External => ("external", "external KG", "external"),
        KgMode::Internal => ("internal", "internal KG", "internal"),
        KgMode::Stats => ("stats", "statistics KG", "statistics"),
        KgMode::None => ("none", "no KG", "no KG"),
    };
    // Names: a network variation names its graph (`ksgn-dot-external`, `ksgn-deep-none`); a
    // recipe variation of the external graph does not (`ksgn-t1`); a bare `none`/`stats` would
    // read as a model name (`ksgn-kg-none`).
    if !network.is_empty() {
        name.extend(network.iter().map(|(n, _)| n.to_string()));
        name.push(mode_id.to_string());
    } else if recipe.is_empty() || k.kg_mode != KgMode::External {
        name.push(match k.kg_mode {
            KgMode::None | KgMode::Stats => format!("kg-{mode_id}"),
            _ => mode_id.to_string(),
        });
    }
    label.push(if recipe.is_empty() { mode_label } else { mode_short }.to_string());
    label.extend(network.into_iter().map(|(_, l)| l));
    for (n, l) in recipe {
        name.push(n);
        label.push(l);
    }
}

fn preset_ksgn(preset: Preset) -> ksgn_model::ksgn::Config {
    match preset {
        Preset::Paper => ksgn_model::ksgn::Config::default(),
        Preset::Quick => ksgn_model::ksgn::Config::quick(),
    }
}

fn source_id(s: EdgeSource) -> &'static str {
    match s {
        EdgeSource::VisualGenome => "vg",
        EdgeSource::ConceptNet => "conceptnet",
        EdgeSource::WordNet => "wordnet",
        EdgeSource::Manual => "manual",
        EdgeSource::DatasetStatistics => "stats",
    }
}

fn source_label(s: EdgeSource) -> &'static str {
    match s {
        EdgeSource::VisualGenome => "VG",
        EdgeSource::ConceptNet => "ConceptNet",
        EdgeSource::WordNet => "WordNet",
        EdgeSource::Manual => "manual edges",
        EdgeSource::DatasetStatistics => "dataset statistics",
    }
}

/// The knowledge-graph variant when it is not the standard one of the run's mode: the file stem
/// without its setting prefix (`<setting>-<variant>` of the study, `kg_<setting>_<variant>` of
/// `ksgn kg`), or the whole stem when it has neither. A graph built with other options (e.g.
/// the study's `external-no-fallback`) makes its own row.
fn graph_variation(cfg: &TrainConfig) -> Option<String> {
    let ModelConfig::Ksgn(k) = &cfg.model else { return None };
    let stem = cfg.knowledge_graph.as_ref()?.file_stem()?.to_string_lossy().into_owned();
    let standard: &[&str] = match k.kg_mode {
        KgMode::External | KgMode::Internal => &["external", "internal"],
        KgMode::Stats => &["stats"],
        KgMode::None => return None,
    };
    let s = cfg.setting.name();
    let variant =
        stem.strip_prefix(&format!("{s}-")).or_else(|| stem.strip_prefix(&format!("kg_{s}_"))).map(str::to_string);
    match variant {
        Some(v) if standard.contains(&v.as_str()) => None,
        Some(v) if v == "external-no-fallback" => Some(v),
        _ => Some(stem),
    }
}

/// Model and optimiser fields (other than those [`ksgn_parts`] spells) that differ from the
/// preset's, as `(key, value)` in key order.
fn tuning_differences(cfg: &TrainConfig) -> Vec<(String, String)> {
    let preset = TrainConfig::preset(cfg.preset, cfg.model.kind(), None, cfg.setting);
    let spelled = ["model", "kg_mode", "steps", "readout", "deep_supervision", "drop_sources"];
    let mut out = Vec::new();
    let mut diff = |ours: serde_json::Value, theirs: serde_json::Value| {
        let (serde_json::Value::Object(a), serde_json::Value::Object(b)) = (ours, theirs) else { return };
        let a: BTreeMap<_, _> = a.into_iter().collect();
        for (key, value) in a {
            if !spelled.contains(&key.as_str()) && b.get(&key) != Some(&value) {
                out.push((key, value.to_string().trim_matches('"').to_string()));
            }
        }
    };
    diff(json(&cfg.model), json(&preset.model));
    let optim = |o: &ksgn_run::config::OptimConfig| ksgn_run::config::OptimConfig { iterations: 0, ..o.clone() };
    diff(json(&optim(&cfg.optim)), json(&optim(&preset.optim)));
    out
}

/// What a run was trained with, for a table's footnote: its budget, every dropout, SGPN's mask
/// encoding, KSGN's deep supervision and the class weighting, from its config.
pub fn training_summary(cfg: &TrainConfig) -> String {
    let mut parts = vec![format!("{} iterations", cfg.optim.iterations)];
    if let serde_json::Value::Object(model) = json(&cfg.model) {
        let model: BTreeMap<_, _> = model.into_iter().collect();
        for (key, value) in model {
            if key.ends_with("dropout") || key == "mask_encoding" || key == "deep_supervision" {
                parts.push(format!("{key} = {}", value.to_string().trim_matches('"')));
            }
        }
    }
    parts.push(format!("class_weighting = {}", json(&cfg.optim.class_weighting).to_string().trim_matches('"')));
    parts.join(", ")
}

/// Lowercase letters, digits, `.` and `-` only (a directory name).
fn name_token(s: &str) -> String {
    let t: String =
        s.to_lowercase().chars().map(|c| if c.is_ascii_alphanumeric() || c == '.' { c } else { '-' }).collect();
    t.split('-').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("-")
}

/// A config as a JSON value (the configs always serialise).
fn json<T: serde::Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).expect("a config serialises to JSON")
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_model::ModelKind;
    use ksgn_vocab::Setting;
    use std::path::{Path, PathBuf};

    fn record() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/runs")
    }

    /// The study's runs keep the names and labels of the committed record.
    #[test]
    fn study_runs_keep_the_record_names_and_labels() {
        let got: Vec<(String, String)> =
            crate::study_runs(crate::Ablation::Full).into_iter().map(|r| (r.name, r.label)).collect();
        let want = [
            ("sgpn", "SGPN"),
            ("sgfn", "SGFN"),
            ("ksgn-deep-internal", "KSGN (internal KG, deep supervision)"),
            ("ksgn-deep-external", "KSGN (external KG, deep supervision)"),
            ("ksgn-deep-none", "KSGN (no KG, deep supervision)"),
            ("ksgn-external", "KSGN (external KG)"),
            ("ksgn-internal", "KSGN (internal KG)"),
            ("ksgn-kg-none", "KSGN (no KG)"),
            ("ksgn-deep-stats", "KSGN (statistics KG, deep supervision)"),
            ("ksgn-dot-deep-external", "KSGN (external KG, dot readout, deep supervision)"),
            ("ksgn-deep-external-no-vg", "KSGN (external, deep supervision, without VG)"),
            ("ksgn-deep-external-no-conceptnet", "KSGN (external, deep supervision, without ConceptNet)"),
            ("ksgn-deep-external-no-wordnet", "KSGN (external, deep supervision, without WordNet)"),
            (
                "ksgn-deep-external-no-fallback",
                "KSGN (external, deep supervision, ConceptNet without WordNet fallback)",
            ),
            ("ksgn-deep-external-t1", "KSGN (external, deep supervision, T = 1)"),
            ("ksgn-deep-external-t2", "KSGN (external, deep supervision, T = 2)"),
        ];
        let want: Vec<(String, String)> = want.iter().map(|(n, l)| (n.to_string(), l.to_string())).collect();
        assert_eq!(got, want);
    }

    /// Every committed run directory is `<identity of its config.toml>-seed<seed>`.
    #[test]
    fn committed_runs_are_named_by_their_configs() {
        let runs = crate::table::find_runs(&[record()]).unwrap();
        // The record: Table II and the knowledge ablation rows, 2 settings, 3 seeds.
        assert_eq!(runs.len(), crate::study_runs(crate::Ablation::Knowledge).len() * 2 * 3, "{runs:?}");
        for run in runs {
            let cfg = TrainConfig::load(&run.join("config.toml")).unwrap();
            let dir = run.file_name().unwrap().to_string_lossy().into_owned();
            assert_eq!(format!("{}-seed{}", run_identity(&cfg).name, cfg.seed), dir, "{}", run.display());
        }
    }

    /// Fields outside the study's variations still make their own row, by name and by label,
    /// and the budget does not.
    #[test]
    fn tuning_fields_and_graph_files_make_their_own_rows() {
        let base = TrainConfig::preset(Preset::Quick, ModelKind::Ksgn, Some(KgMode::External), Setting::O27R7);
        let id = |f: &dyn Fn(&mut TrainConfig)| {
            let mut c = base.clone();
            f(&mut c);
            run_identity(&c)
        };
        let plain = id(&|_| {});
        assert_eq!((plain.name.as_str(), plain.label.as_str()), ("ksgn-external", "KSGN (external KG)"));
        assert_eq!(id(&|c| c.optim.iterations *= 2), plain);
        assert_eq!(id(&|c| c.knowledge_graph = Some("kg/kg_o27r7_external.safetensors".into())), plain);
        let dropout = id(&|c| {
            if let ModelConfig::Ksgn(k) = &mut c.model {
                k.dropout = 0.1;
            }
        });
        assert_eq!(
            (dropout.name.as_str(), dropout.label.as_str()),
            ("ksgn-external-dropout-0.1", "KSGN (external KG, dropout = 0.1)")
        );
        let weighted = id(&|c| c.optim.class_weighting = ksgn_run::config::ClassWeighting::Reference);
        assert_eq!(weighted.label, "KSGN (external KG, class_weighting = reference)");
        let graph = id(&|c| c.knowledge_graph = Some("kg/mine.safetensors".into()));
        assert_eq!((graph.name.as_str(), graph.label.as_str()), ("ksgn-graph-mine", "KSGN (external, graph mine)"));
        let sgpn = TrainConfig::preset(Preset::Paper, ModelKind::Sgpn, None, Setting::O27R7);
        assert_eq!(run_identity(&sgpn), RunIdentity { name: "sgpn".into(), label: "SGPN".into() });
    }

    /// `ksgn table` on the committed runs rebuilds the committed Table II and ablation rows.
    #[test]
    fn tables_from_the_committed_runs_rebuild_the_record() {
        let t = crate::table::tables_from_runs(
            &[record()],
            ksgn_vocab::formats::Split::Test,
            &ksgn_eval::paper_reference_rows(),
        )
        .unwrap();
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results");
        assert_eq!(t.table2_csv, std::fs::read_to_string(results.join("table2.csv")).unwrap());
        let rows = |s: &str| s.lines().take_while(|l| l.starts_with('|')).map(str::to_string).collect::<Vec<_>>();
        let committed = std::fs::read_to_string(results.join("ablation.md")).unwrap();
        assert_eq!(rows(&t.ablation_md.unwrap()), rows(&committed));
        let ksgn_rows =
            crate::study_runs(crate::Ablation::Knowledge).iter().filter(|r| r.kind == ModelKind::Ksgn).count();
        assert_eq!(rows(&committed).len(), 2 + ksgn_rows, "header, separator and every KSGN row");
    }
}
