//! Whether a row differs from SGFN beyond the noise: per (model, setting), the metric's mean ±
//! SD over seeds, and the paired difference to SGFN on the same test scenes with a 95 %
//! two-level bootstrap interval (training seeds within each model, then test scenes:
//! [`ksgn_eval::seeded_paired_bootstrap`]); RE per predicate group and triplet recall beside them.

use crate::StudyRun;
use ksgn_eval::{
    mean_sd, seeded_paired_bootstrap, BootstrapConfig, HitCount, PredicateGroup, RatioMetric, RunResult, SceneCounts,
    GROUP_RE_DEFINITION,
};
use ksgn_vocab::Setting;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The bootstrap of every comparison: 10,000 resamples of test scenes, seed 0, 95 %.
pub const BOOTSTRAP: BootstrapConfig = BootstrapConfig { resamples: 10_000, seed: 0, confidence: 0.95 };

/// The pairs that ask whether knowledge (and the deep supervision that makes its path work)
/// helps (left − right), where both were run.
pub const KNOWLEDGE_PAIRS: [(&str, &str); 5] = [
    ("KSGN (external KG, deep supervision)", "KSGN (internal KG, deep supervision)"),
    ("KSGN (external KG, deep supervision)", "KSGN (no KG, deep supervision)"),
    ("KSGN (external KG, deep supervision)", "KSGN (external KG)"),
    ("KSGN (external KG)", "KSGN (internal KG)"),
    ("KSGN (external KG)", "KSGN (no KG)"),
];

/// The reference row every other row is compared with.
pub const BASELINE_LABEL: &str = "SGFN";

fn add(a: HitCount, b: HitCount) -> HitCount {
    HitCount { hits: a.hits + b.hits, total: a.total + b.total }
}

/// One model's per-scene counts summed over its seeds (so a metric is the ratio of sums over
/// seeds and scenes, and the bootstrap resamples scenes with every seed's result of a scene).
pub fn pooled_over_seeds(runs: &[&RunResult]) -> Vec<SceneCounts> {
    let mut by_scan: BTreeMap<&str, SceneCounts> = BTreeMap::new();
    for r in runs {
        for s in &r.metrics.per_scene {
            match by_scan.get_mut(s.scan_id.as_str()) {
                None => {
                    by_scan.insert(&s.scan_id, s.clone());
                }
                Some(acc) => {
                    acc.obj_at_1 = add(acc.obj_at_1, s.obj_at_1);
                    acc.obj_at_5 = add(acc.obj_at_5, s.obj_at_5);
                    acc.re = add(acc.re, s.re);
                    acc.re_single = add(acc.re_single, s.re_single);
                    acc.triplet_recall = add(acc.triplet_recall, s.triplet_recall);
                    for ((g, h), (g2, h2)) in acc.groups.iter_mut().zip(&s.groups) {
                        debug_assert_eq!(g, g2);
                        *h = add(*h, *h2);
                    }
                }
            }
        }
    }
    by_scan.into_values().collect()
}

/// `a − b` in points with its two-level (seeds, then scenes) bootstrap interval, bold when the
/// interval excludes 0.
pub(crate) fn difference(a: &[&RunResult], b: &[&RunResult], metric: RatioMetric) -> String {
    let (a, b): (Vec<&[SceneCounts]>, Vec<&[SceneCounts]>) = (
        a.iter().map(|r| r.metrics.per_scene.as_slice()).collect(),
        b.iter().map(|r| r.metrics.per_scene.as_slice()).collect(),
    );
    match seeded_paired_bootstrap(&a, &b, metric, &BOOTSTRAP) {
        Ok(d) => {
            let diff = format!("{:+.1} [{:+.1}, {:+.1}]", 100.0 * d.difference, 100.0 * d.lower, 100.0 * d.upper);
            if d.lower > 0.0 || d.upper < 0.0 {
                format!("**{diff}**")
            } else {
                diff
            }
        }
        Err(e) => format!("n/a ({e})"),
    }
}

/// z-quantiles of a two-sided 5 % test with 80 % power: 1.96 + 0.84.
const Z_POWER: f64 = 2.8;

/// The RE difference that seeds of SD `sd` (points) detect with `n` seeds in each of two arms
/// (normal approximation of the difference of two means: `Z_POWER · sd · √(2 / n)`), and the
/// seeds per arm that detect `delta` points: `⌈2 · (Z_POWER · sd / delta)²⌉`.
pub fn detectable_difference(sd: f64, n: usize) -> f64 {
    Z_POWER * sd * (2.0 / n as f64).sqrt()
}

pub fn seeds_to_detect(sd: f64, delta: f64) -> usize {
    (2.0 * (Z_POWER * sd / delta).powi(2)).ceil() as usize
}

/// The power statement of a knowledge pair from the seed SDs of RE of its two rows (pooled), or
/// `None` with fewer than two seeds on a side.
fn power_line(a_label: &str, b_label: &str, a: &[&RunResult], b: &[&RunResult]) -> Option<String> {
    let sd = |runs: &[&RunResult]| {
        let re: Vec<f64> = runs.iter().map(|r| 100.0 * RatioMetric::Re.value(&r.metrics.per_scene)).collect();
        mean_sd(&re).and_then(|m| m.sd)
    };
    let (sa, sb) = (sd(a)?, sd(b)?);
    let pooled = ((sa * sa + sb * sb) / 2.0).sqrt();
    let n = a.len().min(b.len());
    Some(format!(
        "Power of {a_label} − {b_label}: seed SD of RE {pooled:.1} points (pooled); with {n} seeds per row a \
         difference of {:.1} RE points is \
         detectable (two-sided 5 %, power 80 %, normal approximation); 1 point would need {} seeds per row.",
        detectable_difference(pooled, n),
        seeds_to_detect(pooled, 1.0)
    ))
}

pub(crate) fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1}", 100.0 * x)
    } else {
        "–".into()
    }
}

/// The comparison report (`comparison.md`) of the Table II rows of `results`.
pub fn comparison_markdown(results: &[(StudyRun, RunResult, std::path::PathBuf)]) -> String {
    let metrics = [RatioMetric::Re, RatioMetric::ReSingle, RatioMetric::ObjAt1, RatioMetric::ObjAt5];
    let mut s = String::from("# Differences to SGFN (test split, scene-level paired bootstrap)\n\n");
    let _ = writeln!(
        s,
        "Each cell: the metric in percent as mean ± SD over seeds, then the pooled difference to {BASELINE_LABEL} \
         (ratio of sums over seeds and scenes) with its 95 % percentile interval from {} two-level resamples \
         (seed {}): each resample draws each model's runs from its seeds, then the test scenes, both with \
         replacement, so the interval holds seed noise as well as the choice of test scenes; **bold** when \
         it excludes 0.\n",
        BOOTSTRAP.resamples, BOOTSTRAP.seed
    );
    for setting in [Setting::O160R26, Setting::O27R7] {
        let mut rows: Vec<(String, Vec<&RunResult>)> = Vec::new();
        for (run, res, _) in results.iter().filter(|(r, x, _)| !r.ablation && x.setting == setting) {
            match rows.iter_mut().find(|(label, _)| *label == run.label) {
                Some((_, v)) => v.push(res),
                None => rows.push((run.label.clone(), vec![res])),
            }
        }
        if rows.is_empty() {
            continue;
        }
        let pooled: Vec<Vec<SceneCounts>> = rows.iter().map(|(_, v)| pooled_over_seeds(v)).collect();
        let base = rows.iter().position(|(label, _)| label == BASELINE_LABEL);
        let _ = writeln!(s, "## {setting}\n");
        let _ = writeln!(s, "| model | seeds | test scenes | GT pairs | RE | bootstrap SE of RE | RE_single | Obj@1 | Obj@5 | triplet recall |");
        let _ = writeln!(s, "|---|---:|---:|---:|---|---:|---|---|---|---:|");
        for (i, (label, runs)) in rows.iter().enumerate() {
            let mut cells = Vec::new();
            for m in metrics {
                let per_seed: Vec<f64> = runs.iter().map(|r| m.value(&r.metrics.per_scene)).collect();
                let mut cell = match mean_sd(&per_seed) {
                    Some(ms) => match ms.sd {
                        Some(sd) => format!("{} ± {}", pct(ms.mean), pct(sd)),
                        None => pct(ms.mean),
                    },
                    None => "–".into(),
                };
                if let Some(b) = base.filter(|&b| b != i) {
                    let _ = write!(cell, "; Δ {}", difference(runs, &rows[b].1, m));
                }
                cells.push(cell);
            }
            let recall = RatioMetric::TripletRecall.value(&pooled[i]);
            // SE of one seed's RE (seed 1): the noise of a single run's number on this split.
            let se = ksgn_eval::bootstrap_se(&runs[0].metrics.per_scene, RatioMetric::Re, &BOOTSTRAP);
            let gt_pairs = RatioMetric::Re.total(&runs[0].metrics.per_scene).total;
            let (re, rest) = cells.split_first().expect("four metrics");
            let _ = writeln!(
                s,
                "| {label} | {} | {} | {gt_pairs} | {re} | {} | {} | {} |",
                runs.len(),
                pooled[i].len(),
                pct(se),
                rest.join(" | "),
                pct(recall)
            );
        }
        // The knowledge questions: external against internal and against no knowledge graph.
        let runs_of = |label: &str| -> Vec<&RunResult> {
            results.iter().filter(|(r, x, _)| r.label == label && x.setting == setting).map(|(_, x, _)| x).collect()
        };
        for (a_label, b_label) in KNOWLEDGE_PAIRS {
            let (a, b) = (runs_of(a_label), runs_of(b_label));
            if a.is_empty() || b.is_empty() {
                continue;
            }
            // RE, Obj@1, then the RE of every predicate group with GT pairs: where a difference comes from.
            let groups = PredicateGroup::present(setting.labels())
                .into_iter()
                .filter(|(g, _)| RatioMetric::GroupRe(*g).total(&pooled_over_seeds(&a)).total > 0)
                .map(|(g, _)| (RatioMetric::GroupRe(g), format!("{} RE", g.name())));
            let cells: Vec<String> = [(RatioMetric::Re, "RE".to_string()), (RatioMetric::ObjAt1, "Obj@1".to_string())]
                .into_iter()
                .chain(groups)
                .map(|(m, name)| format!("{name} Δ {}", difference(&a, &b, m)))
                .collect();
            let _ = writeln!(s, "\n{a_label} − {b_label}: {}.", cells.join("; "));
            if let Some(power) = power_line(a_label, b_label, &a, &b) {
                let _ = writeln!(s, "{power}");
            }
        }
        let groups = PredicateGroup::present(setting.labels());
        if !groups.is_empty() {
            let _ = writeln!(s, "\nRE per predicate group (pooled over seeds; GT pairs of the group in brackets; Δ to SGFN with its two-level interval):\n");
            let header: Vec<&str> = groups.iter().map(|(g, _)| g.name()).collect();
            let _ = writeln!(s, "| model | {} |", header.join(" | "));
            let _ = writeln!(s, "|---|{}", "---:|".repeat(groups.len()));
            for (i, ((label, runs), counts)) in rows.iter().zip(&pooled).enumerate() {
                let cells: Vec<String> = groups
                    .iter()
                    .map(|(g, _)| {
                        let h = RatioMetric::GroupRe(*g).total(counts);
                        let mut cell = format!("{} ({})", pct(h.ratio()), h.total);
                        if let Some(b) = base.filter(|&b| b != i && h.total > 0) {
                            let _ = write!(cell, "; Δ {}", difference(runs, &rows[b].1, RatioMetric::GroupRe(*g)));
                        }
                        cell
                    })
                    .collect();
                let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
            }
            s.push('\n');
            for (g, _) in &groups {
                let _ = writeln!(s, "- {}", g.footnote(setting.labels()));
            }
        }
        s.push('\n');
    }
    let _ = writeln!(s, "Definitions:\n\n- {GROUP_RE_DEFINITION}");
    let _ = writeln!(
        s,
        "- Bootstrap SE of RE: the standard deviation of one run's RE (seed 1) over {} resamples of the test \
         scenes; it says how far a single number moves with the choice of test scenes.",
        BOOTSTRAP.resamples
    );
    let _ = writeln!(
        s,
        "- Triplet recall: the fraction of ground-truth triplets (s, p, o) whose predicate p is predicted on the edge \
         (s, o) with sigmoid ≥ 0.5 and whose two objects both have the right top-1 class."
    );
    s
}

/// The plateau check (`plateau.md`): per Table II row (seed 1), the test metrics at the
/// preset's budget and at twice it, the paired difference on the same test scenes with its 95 %
/// bootstrap interval, and whether doubling moved the row beyond that interval. `pairs`:
/// (label, result at the budget, result at twice it, the doubled run's directory).
pub fn plateau_markdown(pairs: &[(String, RunResult, RunResult, std::path::PathBuf)]) -> String {
    let mut s = String::from("# Plateau check: the quick budget against twice it (seed 1, test split)\n\n");
    let _ = writeln!(
        s,
        "Each Table II run of seed 1 was trained on from its last checkpoint to twice the budget (iterations are \
         seeded by their index, so this equals a run given the double budget from the start) and its best \
         validation checkpoint evaluated again. Δ = (2× budget) − (budget) with the 95 % scene-level paired \
         bootstrap interval ({} resamples, seed {}); **bold** when the interval excludes 0, i.e. the row had not \
         reached its plateau.\n",
        BOOTSTRAP.resamples, BOOTSTRAP.seed
    );
    let _ = writeln!(
        s,
        "| setting | model | RE | RE at 2× | Δ RE | Obj@1 | Obj@1 at 2× | Δ Obj@1 | best checkpoint at 2× |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---|---:|---:|---|---:|");
    let mut moved = 0;
    for (label, x1, x2, dir) in pairs {
        let (a, b) = (&x2.metrics.per_scene, &x1.metrics.per_scene);
        let mut cell = |m: RatioMetric| {
            let d = difference(&[x2], &[x1], m);
            if d.starts_with("**") {
                moved += 1;
            }
            d
        };
        let (d_re, d_obj) = (cell(RatioMetric::Re), cell(RatioMetric::ObjAt1));
        let best = crate::best_iteration(dir).map_or("–".to_string(), |i| i.to_string());
        let _ = writeln!(
            s,
            "| {} | {label} | {} | {} | {d_re} | {} | {} | {d_obj} | {best} |",
            x1.setting,
            pct(RatioMetric::Re.value(b)),
            pct(RatioMetric::Re.value(a)),
            pct(RatioMetric::ObjAt1.value(b)),
            pct(RatioMetric::ObjAt1.value(a)),
        );
    }
    let _ = writeln!(
        s,
        "\n{}",
        if moved == 0 {
            "No row moved beyond its interval: the budget is on the plateau.".to_string()
        } else {
            format!("{moved} cell(s) moved beyond their interval: those rows had not converged at the budget.")
        }
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand: 2.8 · 0.6 · √(2/3) = 1.372 points at 3 seeds; 1 point needs ⌈2 · 1.68²⌉ = 6.
    #[test]
    fn power_of_a_seed_comparison() {
        assert!((detectable_difference(0.6, 3) - 1.3717).abs() < 1e-4);
        assert_eq!(seeds_to_detect(0.6, 1.0), 6);
        // Twice the SD needs four times the seeds (up to the rounding).
        assert_eq!(seeds_to_detect(1.2, 1.0), 23);
        assert!(detectable_difference(0.6, 12) < detectable_difference(0.6, 3) / 1.99);
    }
}
