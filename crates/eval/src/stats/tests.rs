//! Bootstrap against an exhaustive enumeration of a 3-scene case, and mean ± SD.

use super::*;
use crate::metrics::HitCount;

/// A scene with only RE counts: `hits` of `total` pairs.
fn scene(id: &str, hits: u64, total: u64) -> SceneCounts {
    SceneCounts { scan_id: id.into(), re: HitCount { hits, total }, ..SceneCounts::default() }
}

/// Model A: 1/2, 3/4, 0/2 (RE 4/8 = 0.5 as a ratio of sums; the mean of ratios would be 5/12).
/// Model B: 1/2, 1/4, 1/2 (RE 3/8).
fn models() -> (Vec<SceneCounts>, Vec<SceneCounts>) {
    (
        vec![scene("s1", 1, 2), scene("s2", 3, 4), scene("s3", 0, 2)],
        vec![scene("s1", 1, 2), scene("s2", 1, 4), scene("s3", 1, 2)],
    )
}

const A: [(u64, u64); 3] = [(1, 2), (3, 4), (0, 2)];
const B: [(u64, u64); 3] = [(1, 2), (1, 4), (1, 2)];

/// All 27 equally likely resamples of 3 scenes, each difference computed from the raw counts.
fn enumerated_differences() -> Vec<f64> {
    let mut d = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                let sum = |t: &[(u64, u64); 3]| {
                    let (h, n) = [t[i], t[j], t[k]].iter().fold((0, 0), |(h, n), &(a, b)| (h + a, n + b));
                    h as f64 / n as f64
                };
                d.push(sum(&A) - sum(&B));
            }
        }
    }
    d
}

/// The q-quantile of the exact bootstrap distribution (27 outcomes of mass 1/27 each): the
/// smallest outcome whose cumulative mass reaches q, found by counting.
fn exact_quantile(outcomes: &[f64], q: f64) -> f64 {
    let mut candidates = outcomes.to_vec();
    candidates.sort_by(f64::total_cmp);
    *candidates
        .iter()
        .find(|&&x| outcomes.iter().filter(|&&v| v <= x).count() as f64 / outcomes.len() as f64 >= q)
        .unwrap()
}

#[test]
fn bootstrap_matches_the_enumerated_distribution() {
    let (a, b) = models();
    let outcomes = enumerated_differences();
    // Hand values: the full-sample difference, and the extremes (all s2: 3/4 − 1/4; all s3: 0 − 1/2).
    let cfg = BootstrapConfig { resamples: 100_000, seed: 7, confidence: 0.95 };
    let r = paired_bootstrap(&a, &b, RatioMetric::Re, &cfg).unwrap();
    assert_eq!((r.a, r.b, r.difference), (0.5, 0.375, 0.125));
    // 1/27 of the mass sits on each extreme, more than 2.5 %: the 95 % interval is [min, max].
    assert_eq!((r.lower, r.upper), (-0.5, 0.5));
    assert_eq!((exact_quantile(&outcomes, 0.025), exact_quantile(&outcomes, 0.975)), (-0.5, 0.5));
    assert_eq!((r.scenes, r.resamples, r.undefined_resamples), (3, 100_000, 0));
    // A 50 % interval falls inside the distribution (quartiles 6.75/27 and 20.25/27 are no jump
    // points, so 100,000 resamples land on the exact values).
    let r50 = paired_bootstrap(&a, &b, RatioMetric::Re, &BootstrapConfig { confidence: 0.5, ..cfg }).unwrap();
    assert_eq!((r50.lower, r50.upper), (exact_quantile(&outcomes, 0.25), exact_quantile(&outcomes, 0.75)));
    assert!(r50.lower > -0.5 && r50.upper < 0.5 && r50.lower < r50.upper, "{r50:?}");
}

#[test]
fn bootstrap_is_deterministic_paired_by_scan_and_checked() {
    let (a, mut b) = models();
    let cfg = BootstrapConfig { resamples: 1_000, seed: 42, confidence: 0.95 };
    let r1 = paired_bootstrap(&a, &b, RatioMetric::Re, &cfg).unwrap();
    let r2 = paired_bootstrap(&a, &b, RatioMetric::Re, &cfg).unwrap();
    assert_eq!(r1, r2);
    // B listed in another order: the same pairs, the same draws, the same interval.
    b.reverse();
    assert_eq!(paired_bootstrap(&a, &b, RatioMetric::Re, &cfg).unwrap(), r1);
    // A model against itself differs by exactly 0 on every resample.
    let same = paired_bootstrap(&a, &a, RatioMetric::Re, &cfg).unwrap();
    assert_eq!((same.difference, same.lower, same.upper), (0.0, 0.0, 0.0));
    // A metric without items is undefined on every resample.
    let none = paired_bootstrap(&a, &b, RatioMetric::TripletRecall, &cfg).unwrap();
    assert!(none.difference.is_nan() && none.lower.is_nan() && none.undefined_resamples == 1_000);
    let mut other = b.clone();
    other[0].scan_id = "elsewhere".into();
    for (x, y, want) in
        [(&a[..], &other[..], "only in one"), (&a[..], &b[..2], "not the same"), (&[][..], &[][..], "no per-scene")]
    {
        let e = paired_bootstrap(x, y, RatioMetric::Re, &cfg).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
    let bad = BootstrapConfig { confidence: 1.0, ..cfg };
    assert!(paired_bootstrap(&a, &b, RatioMetric::Re, &bad).is_err());
}

#[test]
fn uniform_index_covers_every_index_evenly() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut seen = [0u32; 3];
    for _ in 0..30_000 {
        seen[uniform_index(&mut rng, 3)] += 1;
    }
    assert!(seen.iter().all(|&c| (9_500..10_500).contains(&c)), "{seen:?}");
    assert_eq!(uniform_index(&mut rng, 1), 0);
}

#[test]
fn percentile_is_the_inverse_distribution_function() {
    let v: Vec<f64> = (1..=1000).map(f64::from).collect();
    assert_eq!((percentile(&v, 0.025), percentile(&v, 0.975)), (25.0, 975.0));
    assert_eq!((percentile(&v, 0.0001), percentile(&v, 1.0)), (1.0, 1000.0));
    assert_eq!(percentile(&[3.0, 5.0], 0.5), 3.0);
}

#[test]
fn mean_and_sample_sd_of_the_finite_values() {
    let m = mean_sd(&[0.10, 0.20, f64::NAN]).unwrap();
    assert_eq!(m.n, 2);
    assert!((m.mean - 0.15).abs() < 1e-15);
    assert!((m.sd.unwrap() - 0.005f64.sqrt()).abs() < 1e-15);
    assert_eq!(mean_sd(&[0.3]), Some(MeanSd { mean: 0.3, sd: None, n: 1 }));
    assert_eq!(mean_sd(&[f64::NAN]), None);
    assert_eq!(mean_sd(&[]), None);
}

#[test]
fn bootstrap_se_approaches_the_enumerated_sd() {
    // The exact bootstrap SD of model A's RE: over the 27 equally likely resamples.
    let (a, _) = models();
    let mut values = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                let (h, n) = [A[i], A[j], A[k]].iter().fold((0, 0), |(h, n), &(x, y)| (h + x, n + y));
                values.push(h as f64 / n as f64);
            }
        }
    }
    let mean = values.iter().sum::<f64>() / 27.0;
    let exact = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 27.0).sqrt();
    let cfg = BootstrapConfig { resamples: 20_000, seed: 3, confidence: 0.95 };
    let se = bootstrap_se(&a, RatioMetric::Re, &cfg);
    assert!((se - exact).abs() < 0.01 * exact.max(0.1) + 0.005, "{se} vs exact {exact}");
    assert!(bootstrap_se(&[], RatioMetric::Re, &cfg).is_nan());
    // One scene: every resample is the same, SE 0.
    assert_eq!(bootstrap_se(&a[..1], RatioMetric::Re, &cfg), 0.0);
}

/// Two models with two seeds each on two scenes: seed 1 and seed 2 of A, seed 1 and seed 2 of B.
const SEEDED: [[[(u64, u64); 2]; 2]; 2] = [[[(3, 4), (1, 4)], [(1, 4), (2, 4)]], [[(1, 4), (0, 4)], [(2, 4), (2, 4)]]];

fn seeded_runs(model: usize) -> Vec<Vec<SceneCounts>> {
    SEEDED[model]
        .iter()
        .map(|run| run.iter().enumerate().map(|(i, &(h, n))| scene(&format!("s{i}"), h, n)).collect())
        .collect()
}

/// All 64 equally likely two-level resamples (2 runs of A, 2 runs of B, 2 scenes, each drawn
/// with replacement), each difference computed from the raw counts.
fn enumerated_seeded_differences() -> Vec<f64> {
    let pairs = [[0usize, 0], [0, 1], [1, 0], [1, 1]];
    let ratio = |model: usize, runs: &[usize; 2], scenes: &[usize; 2]| {
        let (mut h, mut n) = (0, 0);
        for &r in runs {
            for &s in scenes {
                h += SEEDED[model][r][s].0;
                n += SEEDED[model][r][s].1;
            }
        }
        h as f64 / n as f64
    };
    let mut d = Vec::new();
    for ra in &pairs {
        for rb in &pairs {
            for sc in &pairs {
                d.push(ratio(0, ra, sc) - ratio(1, rb, sc));
            }
        }
    }
    d
}

#[test]
fn seeded_bootstrap_matches_the_enumerated_distribution() {
    let (a, b) = (seeded_runs(0), seeded_runs(1));
    let (ra, rb): (Vec<&[SceneCounts]>, Vec<&[SceneCounts]>) =
        (a.iter().map(Vec::as_slice).collect(), b.iter().map(Vec::as_slice).collect());
    let outcomes = enumerated_seeded_differences();
    let cfg = BootstrapConfig { resamples: 200_000, seed: 3, confidence: 0.95 };
    let r = seeded_paired_bootstrap(&ra, &rb, RatioMetric::Re, &cfg).unwrap();
    // Point estimate: ratio of sums over both runs and both scenes (A 7/16, B 5/16).
    assert_eq!((r.a, r.b, r.difference), (7.0 / 16.0, 5.0 / 16.0, 0.125));
    assert_eq!((r.scenes, r.runs, r.undefined_resamples), (2, (2, 2), 0));
    // 0.6: its quantiles (0.2, 0.8) are no jump points of the 64 outcomes of mass 1/64.
    for confidence in [0.95, 0.6] {
        let r = seeded_paired_bootstrap(&ra, &rb, RatioMetric::Re, &BootstrapConfig { confidence, ..cfg }).unwrap();
        let alpha = 1.0 - confidence;
        let exact = (exact_quantile(&outcomes, alpha / 2.0), exact_quantile(&outcomes, 1.0 - alpha / 2.0));
        assert_eq!((r.lower, r.upper), exact, "confidence {confidence}");
    }
    // The scene-only bootstrap of the pooled counts ignores the seed spread: narrower here.
    let pooled = |runs: &[Vec<SceneCounts>]| -> Vec<SceneCounts> {
        (0..2)
            .map(|i| {
                let (h, n) = runs.iter().fold((0, 0), |(h, n), run| (h + run[i].re.hits, n + run[i].re.total));
                scene(&format!("s{i}"), h, n)
            })
            .collect()
    };
    let flat = paired_bootstrap(&pooled(&a), &pooled(&b), RatioMetric::Re, &cfg).unwrap();
    assert_eq!(flat.difference, r.difference);
    assert!(flat.upper - flat.lower < r.upper - r.lower, "{flat:?} against {r:?}");
}

#[test]
fn seeded_bootstrap_is_deterministic_and_checked() {
    let (a, b) = (seeded_runs(0), seeded_runs(1));
    let (ra, rb): (Vec<&[SceneCounts]>, Vec<&[SceneCounts]>) =
        (a.iter().map(Vec::as_slice).collect(), b.iter().map(Vec::as_slice).collect());
    let cfg = BootstrapConfig { resamples: 1_000, seed: 9, confidence: 0.95 };
    let r = seeded_paired_bootstrap(&ra, &rb, RatioMetric::Re, &cfg).unwrap();
    assert_eq!(seeded_paired_bootstrap(&ra, &rb, RatioMetric::Re, &cfg).unwrap(), r);
    // A model against itself: every resample draws the same scenes but other runs, so the
    // interval straddles 0 and the point estimate is exactly 0.
    let same = seeded_paired_bootstrap(&ra, &ra, RatioMetric::Re, &cfg).unwrap();
    assert_eq!(same.difference, 0.0);
    assert!(same.lower < 0.0 && same.upper > 0.0, "{same:?}");
    assert!(seeded_paired_bootstrap(&[], &rb, RatioMetric::Re, &cfg).is_err());
    let other = vec![scene("s0", 1, 4), scene("elsewhere", 1, 4)];
    assert!(seeded_paired_bootstrap(&ra, &[other.as_slice()], RatioMetric::Re, &cfg).is_err());
    assert!(seeded_paired_bootstrap(&ra, &rb, RatioMetric::Re, &BootstrapConfig { resamples: 0, ..cfg }).is_err());
}

#[test]
fn seeded_bootstrap_of_one_run_each_is_the_scene_bootstrap() {
    let (a, b) = models();
    let cfg = BootstrapConfig { resamples: 5_000, seed: 11, confidence: 0.9 };
    let one = seeded_paired_bootstrap(&[a.as_slice()], &[b.as_slice()], RatioMetric::Re, &cfg).unwrap();
    assert_eq!(one, paired_bootstrap(&a, &b, RatioMetric::Re, &cfg).unwrap());
}
