//! Every row of a set of runs side by side (`variants.md` of `ksgn table`): a tuning grid or
//! any set of variants. Per setting and row: its seeds, the best validation RE of each seed's
//! curve (`metrics.csv`), the test metrics (mean ± SD over seeds), RE per predicate group, and
//! the difference to the reference row with the two-level bootstrap interval (seeds, then test
//! scenes; [`ksgn_eval::seeded_paired_bootstrap`]). Within each model family (a model, and for
//! KSGN its graph) the row whose lowest seed (the seed every cell of a grid has) has the highest
//! best validation RE is **selected**: the setting chosen on the validation split only, never on
//! the test split, and not favoured by having more seeds. The reference row is SGFN's selected
//! row. Rows are listed by family, then by label.

use crate::significance::{difference, pct};
use crate::Result;
use ksgn_eval::{mean_sd, PredicateGroup, RatioMetric, RunResult};
use std::fmt::Write as _;
use std::path::PathBuf;

/// One run of a row.
#[derive(Debug, Clone)]
pub struct VariantRun {
    pub dir: PathBuf,
    /// The row (the run's label).
    pub label: String,
    /// The rows that compete for selection: the model, and for KSGN its graph mode.
    pub family: String,
    pub result: RunResult,
}

/// The family whose selected row every other row is compared with.
pub const REFERENCE_FAMILY: &str = "SGFN";

/// The best value of a run's validation RE curve (NaN without validations).
fn best_validation_re(run: &VariantRun) -> Result<f64> {
    let curve = crate::validation_curve(&run.dir, "re")?;
    Ok(curve.iter().map(|p| p.value).filter(|v| v.is_finite()).fold(f64::NAN, f64::max))
}

fn mean_sd_cell(values: &[f64]) -> String {
    match mean_sd(values) {
        Some(m) => match m.sd {
            Some(sd) => format!("{} ± {}", pct(m.mean), pct(sd)),
            None => pct(m.mean),
        },
        None => "–".into(),
    }
}

/// The report (module doc) of `runs`.
pub fn variants_markdown(runs: &[VariantRun]) -> Result<String> {
    let mut s = String::from("# Variants side by side (validation selects, test reports)\n\n");
    let _ = writeln!(
        s,
        "Per row: its seeds; the best validation RE of each seed's curve (mean ± SD, the selection criterion); \
         the test metrics (mean ± SD over seeds); RE per predicate group (pooled over seeds, hits of the group's \
         GT pairs in brackets). **selected**: the row of its family (a model, and for KSGN its graph) whose \
         lowest seed has the highest best validation RE (the seed every cell of a grid has). Δ: the difference to {REFERENCE_FAMILY}'s selected row with its 95 % \
         two-level bootstrap interval (each model's runs drawn from its seeds, then the test scenes; bold when \
         it excludes 0).\n"
    );
    let mut settings: Vec<ksgn_vocab::Setting> = Vec::new();
    for r in runs {
        if !settings.contains(&r.result.setting) {
            settings.push(r.result.setting);
        }
    }
    for setting in settings {
        // Rows in order of first appearance, each with its runs and their best validation RE.
        let mut rows: Vec<(String, String, Vec<(&RunResult, f64)>)> = Vec::new();
        for r in runs.iter().filter(|r| r.result.setting == setting) {
            let v = best_validation_re(r)?;
            match rows.iter_mut().find(|(label, _, _)| *label == r.label) {
                Some((_, _, v2)) => v2.push((&r.result, v)),
                None => rows.push((r.label.clone(), r.family.clone(), vec![(&r.result, v)])),
            }
        }
        rows.sort_by(|a, b| (&a.1, &a.0).cmp(&(&b.1, &b.0)));
        // The selection criterion: the best validation RE of the row's lowest seed.
        let first_seed_val =
            |runs: &[(&RunResult, f64)]| runs.iter().min_by_key(|x| x.0.seed).map_or(f64::NAN, |x| x.1);
        let mut selected: Vec<usize> = Vec::new();
        for (i, (_, family, v)) in rows.iter().enumerate() {
            let best = rows
                .iter()
                .enumerate()
                .filter(|(_, (_, f, _))| f == family)
                .max_by(|a, b| first_seed_val(&a.1 .2).total_cmp(&first_seed_val(&b.1 .2)).then(b.0.cmp(&a.0)))
                .map(|(j, _)| j);
            if best == Some(i) && first_seed_val(v).is_finite() {
                selected.push(i);
            }
        }
        let reference = selected.iter().copied().find(|&i| rows[i].1 == REFERENCE_FAMILY);
        let groups = PredicateGroup::present(setting.labels());
        let _ = writeln!(s, "## {setting}\n");
        let group_names: Vec<&str> = groups.iter().map(|(g, _)| g.name()).collect();
        let _ = writeln!(
            s,
            "| row | seeds | best validation RE | test RE | test Obj@1 | {} |",
            group_names.iter().map(|g| format!("RE {g}")).collect::<Vec<_>>().join(" | ")
        );
        let _ = writeln!(s, "|---|---:|---|---|---|{}", "---:|".repeat(groups.len()));
        for (i, (label, _, v)) in rows.iter().enumerate() {
            let results: Vec<&RunResult> = v.iter().map(|x| x.0).collect();
            let val: Vec<f64> = v.iter().map(|x| x.1).collect();
            let mut cells = Vec::new();
            for m in [RatioMetric::Re, RatioMetric::ObjAt1] {
                let per_seed: Vec<f64> = results.iter().map(|r| m.value(&r.metrics.per_scene)).collect();
                let mut cell = mean_sd_cell(&per_seed);
                if let Some(b) = reference.filter(|&b| b != i) {
                    let base: Vec<&RunResult> = rows[b].2.iter().map(|x| x.0).collect();
                    let _ = write!(cell, "; Δ {}", difference(&results, &base, m));
                }
                cells.push(cell);
            }
            let pooled = crate::significance::pooled_over_seeds(&results);
            for (g, _) in &groups {
                let h = RatioMetric::GroupRe(*g).total(&pooled);
                cells.push(format!("{} ({})", pct(h.ratio()), h.hits));
            }
            let name = if selected.contains(&i) { format!("**{label}** (selected)") } else { label.clone() };
            let _ = writeln!(s, "| {name} | {} | {} | {} |", v.len(), mean_sd_cell(&val), cells.join(" | "));
        }
        s.push('\n');
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_eval::{HitCount, SceneCounts};

    /// A run whose test RE is `hits`/10 on each of two scenes and whose validation RE curve
    /// peaks at `best_val`.
    fn run(dir: &std::path::Path, label: &str, family: &str, seed: u64, hits: u64, best_val: f64) -> VariantRun {
        let dir = dir.join(format!("{label}-{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("metrics.csv"), format!("iteration,re\n1000,{}\n2000,{best_val}\n", best_val / 2.0))
            .unwrap();
        let setting = ksgn_vocab::Setting::O27R7;
        let mut metrics = ksgn_eval::evaluate(&[], setting.labels(), &ksgn_eval::EvalConfig::default()).unwrap();
        metrics.per_scene = (0..2)
            .map(|i| SceneCounts {
                scan_id: format!("s{i}"),
                re: HitCount { hits, total: 10 },
                obj_at_1: HitCount { hits, total: 10 },
                ..SceneCounts::default()
            })
            .collect();
        let result = RunResult { model: label.into(), setting: ksgn_vocab::Setting::O27R7, seed, metrics };
        VariantRun { dir, label: label.into(), family: family.into(), result }
    }

    #[test]
    fn selects_by_validation_and_compares_with_the_selected_reference() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        let runs = vec![
            // SGFN: the dropout-0 cell validates better at seed 1, though the reference cell tests
            // better; its seed 2 validates worse, which does not count (only seed 1 is compared).
            run(d, "SGFN", "SGFN", 1, 6, 0.30),
            run(d, "SGFN (dropout 0)", "SGFN", 2, 4, 0.10),
            run(d, "SGFN (dropout 0)", "SGFN", 1, 4, 0.40),
            run(d, "SGPN", "SGPN", 1, 7, 0.20),
            run(d, "SGPN (dropout 0)", "SGPN", 1, 9, 0.15),
        ];
        let md = variants_markdown(&runs).unwrap();
        assert!(md.contains("| **SGFN (dropout 0)** (selected) | 2 | 25.0 ± 21.2 | 40.0 ± 0.0 |"), "{md}");
        assert!(md.contains("| SGFN | 1 | 30.0 | 60.0; Δ **+20.0 [+20.0, +20.0]**"), "{md}");
        assert!(md.contains("| **SGPN** (selected) | 1 | 20.0 | 70.0; Δ **+30.0 [+30.0, +30.0]**"), "{md}");
        assert!(md.contains("| SGPN (dropout 0) | 1 | 15.0 | 90.0;"), "{md}");
        // By family, then label: SGFN's rows before SGPN's.
        assert!(md.find("| SGFN |").unwrap() < md.find("| **SGPN**").unwrap(), "{md}");
    }
}
