//! Statistics over runs: mean ± SD over seeds and a paired scene-level bootstrap of the
//! difference between two models.
//!
//! * [`mean_sd`]: mean and sample standard deviation (n − 1) of the finite values, as Table II
//!   prints over seeds.
//! * [`paired_bootstrap`]: two models evaluated on the same test scenes ([`SceneCounts`], e.g.
//!   [`crate::Metrics::per_scene`]). A resample draws as many scenes as there are, uniformly with
//!   replacement, and evaluates both models on **the same** drawn scenes; the metric
//!   ([`RatioMetric`]) is recomputed as a ratio of the summed per-scene hits and totals, exactly
//!   as on the full test set. The interval is the percentile interval of the resampled
//!   differences A − B ([`percentile`]: the inverse of their empirical distribution function).
//!   The generator is ChaCha8 seeded from a `u64`, and indices are drawn by rejection from its
//!   64-bit outputs, so a seed gives the same interval on every machine.
//! * [`seeded_paired_bootstrap`]: the same for two models trained with several seeds each, with
//!   the training seed as a second source of noise (a two-level bootstrap, Davison & Hinkley,
//!   *Bootstrap Methods and their Application*, 1997, §3.8). A resample first draws, **within
//!   each model**, as many runs as it has seeds, uniformly with replacement, then draws the test
//!   scenes as above, the same scenes for both models; each model's metric is the ratio of the
//!   hits summed over its drawn runs and drawn scenes to the totals summed the same way. With
//!   Where the seed-to-seed spread is as large as
//!   the scene noise, this interval is the wider one, and it is the one to read a claimed
//!   difference between models against. With one seed per model it draws exactly what
//!   [`paired_bootstrap`] draws.

use crate::metrics::{HitCount, RatioMetric, SceneCounts};
use crate::{EvalError, Result};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Mean and sample standard deviation of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    /// Sample standard deviation (n − 1); `None` for a single value.
    pub sd: Option<f64>,
    /// How many finite values went in.
    pub n: usize,
}

/// Mean ± sample SD of the finite entries of `values` (NaN, an undefined metric, is left out);
/// `None` when there is none.
pub fn mean_sd(values: &[f64]) -> Option<MeanSd> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let n = finite.len() as f64;
    let mean = finite.iter().sum::<f64>() / n;
    let sd = (finite.len() > 1).then(|| (finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    Some(MeanSd { mean, sd, n: finite.len() })
}

/// Settings of [`paired_bootstrap`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapConfig {
    /// Number of resamples (at least 1,000 for a 95 % interval). Default 10,000.
    pub resamples: usize,
    /// Seed of the ChaCha8 generator. Default 0.
    pub seed: u64,
    /// Coverage of the interval. Default 0.95.
    pub confidence: f64,
}

impl Default for BootstrapConfig {
    fn default() -> Self {
        BootstrapConfig { resamples: 10_000, seed: 0, confidence: 0.95 }
    }
}

/// The difference A − B of one metric between two models, with its bootstrap interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedDifference {
    pub metric: RatioMetric,
    /// A's value on all scenes (NaN when undefined).
    #[serde(with = "crate::serde_nan")]
    pub a: f64,
    #[serde(with = "crate::serde_nan")]
    pub b: f64,
    /// `a − b`.
    #[serde(with = "crate::serde_nan")]
    pub difference: f64,
    /// Percentile interval of the resampled differences (NaN when no resample had both values
    /// defined).
    #[serde(with = "crate::serde_nan")]
    pub lower: f64,
    #[serde(with = "crate::serde_nan")]
    pub upper: f64,
    pub confidence: f64,
    pub scenes: usize,
    pub resamples: usize,
    /// Resamples left out because the metric was undefined on them (no item of its kind in
    /// the drawn scenes, e.g. a predicate group that only a few scenes have).
    pub undefined_resamples: usize,
    pub seed: u64,
    /// Training seeds (runs) of A and of B that the resamples drew from: (1, 1) for
    /// [`paired_bootstrap`] of one run each (or of counts pooled over seeds).
    #[serde(default = "one_run_each")]
    pub runs: (usize, usize),
}

fn one_run_each() -> (usize, usize) {
    (1, 1)
}

impl PairedDifference {
    /// The difference of `values` (A, B on all scenes) with the percentile interval of the
    /// finite resampled `differences` (any order).
    fn of(
        metric: RatioMetric,
        (a, b): (f64, f64),
        mut differences: Vec<f64>,
        cfg: &BootstrapConfig,
        scenes: usize,
        runs: (usize, usize),
    ) -> PairedDifference {
        differences.sort_by(f64::total_cmp);
        let alpha = 1.0 - cfg.confidence;
        let (lower, upper) = if differences.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            (percentile(&differences, alpha / 2.0), percentile(&differences, 1.0 - alpha / 2.0))
        };
        PairedDifference {
            metric,
            a,
            b,
            difference: a - b,
            lower,
            upper,
            confidence: cfg.confidence,
            scenes,
            resamples: cfg.resamples,
            undefined_resamples: cfg.resamples - differences.len(),
            seed: cfg.seed,
            runs,
        }
    }
}

/// The `q`-quantile (`0 < q ≤ 1`) of `sorted` (ascending, non-empty) as the inverse of the
/// empirical distribution function: the smallest value `x` with `#{v ≤ x} ≥ q · n`, i.e. the
/// `⌈q · n⌉`-th smallest.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    assert!(n > 0 && q > 0.0 && q <= 1.0, "percentile of {n} values at {q}");
    // The tolerance keeps q·n that should be an integer (0.025 · 1000) from rounding up.
    let k = ((q * n as f64) - 1e-9).ceil().max(1.0) as usize;
    sorted[k.min(n) - 1]
}

/// A uniform index below `n` (> 0), by rejection, so that no value is favoured.
fn uniform_index(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    // 0..=limit holds 2⁶⁴ − (2⁶⁴ mod n) values, a multiple of n; draws above it are rejected.
    let limit = u64::MAX - (u64::MAX % n + 1) % n;
    loop {
        let x = rng.next_u64();
        if x <= limit {
            return (x % n) as usize;
        }
    }
}

/// Pairs the scenes of `b` to those of `a` by `scan_id`: `b[pairing[i]]` is `a[i]`'s scene.
fn pair_scenes(a: &[SceneCounts], b: &[SceneCounts]) -> Result<Vec<usize>> {
    let err = |msg: String| EvalError::Bootstrap { msg };
    if a.is_empty() {
        return Err(err("no per-scene statistics (metrics written before they were recorded?)".into()));
    }
    if a.len() != b.len() {
        return Err(err(format!("{} scenes against {}: not the same test scenes", a.len(), b.len())));
    }
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(b.len());
    for (i, s) in b.iter().enumerate() {
        if index.insert(&s.scan_id, i).is_some() {
            return Err(err(format!("scan {} is listed twice", s.scan_id)));
        }
    }
    a.iter()
        .map(|s| {
            index
                .get(s.scan_id.as_str())
                .copied()
                .ok_or_else(|| err(format!("scan {} only in one model's results", s.scan_id)))
        })
        .collect()
}

/// Paired scene-level bootstrap of `metric(A) − metric(B)` (module doc). `a` and `b` are the
/// per-scene statistics of the two models on the same test scenes, in any order (paired by
/// `scan_id`).
///
/// Errors when the scene lists are empty or are not the same scenes, or when `cfg` has no
/// resamples or a confidence outside `(0, 1)`.
pub fn paired_bootstrap(
    a: &[SceneCounts],
    b: &[SceneCounts],
    metric: RatioMetric,
    cfg: &BootstrapConfig,
) -> Result<PairedDifference> {
    check_config(cfg)?;
    let pairing = pair_scenes(a, b)?;
    let n = a.len();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut drawn = vec![0usize; n];
    let mut differences = Vec::with_capacity(cfg.resamples);
    for _ in 0..cfg.resamples {
        drawn.iter_mut().for_each(|i| *i = uniform_index(&mut rng, n));
        let d = metric.value(drawn.iter().map(|&i| &a[i])) - metric.value(drawn.iter().map(|&i| &b[pairing[i]]));
        if d.is_finite() {
            differences.push(d);
        }
    }
    Ok(PairedDifference::of(metric, (metric.value(a), metric.value(b)), differences, cfg, n, (1, 1)))
}

fn check_config(cfg: &BootstrapConfig) -> Result<()> {
    if cfg.resamples == 0 || !(cfg.confidence > 0.0 && cfg.confidence < 1.0) {
        return Err(EvalError::Bootstrap {
            msg: format!("{} resamples at confidence {}: need ≥ 1 and (0, 1)", cfg.resamples, cfg.confidence),
        });
    }
    Ok(())
}

/// One model's runs as a `[run][scene]` table of one metric's counts, the scenes in the order
/// of `order` (the scan ids of the first run of A).
fn count_table(runs: &[&[SceneCounts]], metric: RatioMetric, order: &[SceneCounts]) -> Result<Vec<Vec<HitCount>>> {
    runs.iter()
        .map(|scenes| {
            let pairing = pair_scenes(order, scenes)?;
            Ok(pairing.iter().map(|&j| metric.count(&scenes[j])).collect())
        })
        .collect()
}

/// Σ over the drawn runs and the drawn scenes of a `[run][scene]` count table, as a ratio.
fn drawn_ratio(table: &[Vec<HitCount>], runs: &[usize], scenes: &[usize]) -> f64 {
    let (mut hits, mut total) = (0u64, 0u64);
    for &r in runs {
        for &i in scenes {
            hits += table[r][i].hits;
            total += table[r][i].total;
        }
    }
    HitCount { hits, total }.ratio()
}

/// Two-level paired bootstrap of `metric(A) − metric(B)` over training seeds and test scenes
/// (module doc). `a[k]` is the per-scene statistics of A's run with its k-th seed (likewise `b`);
/// every run must cover the same test scenes (paired by `scan_id`). The point estimate is the
/// ratio of sums over all runs and scenes of each model.
///
/// Errors when a model has no run, the runs do not cover the same scenes, or `cfg` is bad.
pub fn seeded_paired_bootstrap(
    a: &[&[SceneCounts]],
    b: &[&[SceneCounts]],
    metric: RatioMetric,
    cfg: &BootstrapConfig,
) -> Result<PairedDifference> {
    check_config(cfg)?;
    let (Some(order), false) = (a.first(), b.is_empty()) else {
        return Err(EvalError::Bootstrap { msg: format!("{} runs against {}: need ≥ 1 each", a.len(), b.len()) });
    };
    let (ta, tb) = (count_table(a, metric, order)?, count_table(b, metric, order)?);
    let n = order.len();
    let all_scenes: Vec<usize> = (0..n).collect();
    let (all_a, all_b): (Vec<usize>, Vec<usize>) = ((0..a.len()).collect(), (0..b.len()).collect());
    let (va, vb) = (drawn_ratio(&ta, &all_a, &all_scenes), drawn_ratio(&tb, &all_b, &all_scenes));
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let (mut runs_a, mut runs_b, mut scenes) = (vec![0usize; a.len()], vec![0usize; b.len()], vec![0usize; n]);
    let mut differences = Vec::with_capacity(cfg.resamples);
    for _ in 0..cfg.resamples {
        // A model with one run draws nothing, so one run each gives paired_bootstrap's draws.
        for runs in [&mut runs_a, &mut runs_b] {
            let k = runs.len();
            if k > 1 {
                runs.iter_mut().for_each(|r| *r = uniform_index(&mut rng, k));
            }
        }
        scenes.iter_mut().for_each(|i| *i = uniform_index(&mut rng, n));
        let d = drawn_ratio(&ta, &runs_a, &scenes) - drawn_ratio(&tb, &runs_b, &scenes);
        if d.is_finite() {
            differences.push(d);
        }
    }
    Ok(PairedDifference::of(metric, (va, vb), differences, cfg, n, (a.len(), b.len())))
}

/// The scene-level bootstrap standard error of `metric` on `scenes` (the SD of the metric over
/// `cfg.resamples` resamples of the scenes; NaN when fewer than two resamples are defined). It
/// says whether a test split is big enough: the study aims at ≤ 1 point of RE.
pub fn bootstrap_se(scenes: &[SceneCounts], metric: RatioMetric, cfg: &BootstrapConfig) -> f64 {
    let n = scenes.len();
    if n == 0 {
        return f64::NAN;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut drawn = vec![0usize; n];
    let values: Vec<f64> = (0..cfg.resamples)
        .filter_map(|_| {
            drawn.iter_mut().for_each(|i| *i = uniform_index(&mut rng, n));
            Some(metric.value(drawn.iter().map(|&i| &scenes[i]))).filter(|v| v.is_finite())
        })
        .collect();
    mean_sd(&values).and_then(|m| m.sd).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests;
