//! Observation statistics and throughput of the default preset: per-object vertex counts
//! (quantiles), objects placed vs annotated, tuples per scan, and scans/s of the scanner against
//! the complete surface sampler on the same layouts (one process, so the two share the load).
//!
//! `cargo run --release -p ksgn-synth --example scan_stats -- [SCANS] [--generate DIR]`
//! (`--generate` also writes the whole default dataset to DIR and reports its time).

use ksgn_synth::{generate, generate_scan, layout_scans, sample, SceneStatistics, SynthConfig};
use rand::SeedableRng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

fn quantiles(mut v: Vec<usize>) -> String {
    v.sort_unstable();
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    format!(
        "n={} min={} p10={} p25={} median={} p75={} p90={} max={}",
        v.len(),
        v[0],
        q(0.1),
        q(0.25),
        q(0.5),
        q(0.75),
        q(0.9),
        v[v.len() - 1]
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(24);
    let stats = SceneStatistics::embedded();
    let cfg = SynthConfig { scans: n, ..SynthConfig::preset("default")? };
    println!(
        "default preset, {n} scans, target {} vertices, rayon threads {}",
        cfg.target_vertices,
        rayon::current_num_threads()
    );
    let layouts = layout_scans(&stats, cfg.seed, &cfg)?;
    let t = Instant::now();
    let complete: usize = layouts
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
            sample::sample_points(&mut rng, &s.objects, cfg.target_vertices).len()
        })
        .sum();
    let complete_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let scans: Vec<_> =
        (0..n).into_par_iter().map(|i| generate_scan(&stats, i, cfg.seed, &cfg)).collect::<Result<_, _>>()?;
    let scan_s = t.elapsed().as_secs_f64();
    println!(
        "complete surface sampler (layouts given): {:.2} scans/s, {:.0} vertices/scan",
        n as f64 / complete_s,
        complete as f64 / n as f64
    );
    println!(
        "scanner (layout + walk + fusion): {:.2} scans/s, {:.0} vertices/scan",
        n as f64 / scan_s,
        scans.iter().map(|s| s.vertices.len()).sum::<usize>() as f64 / n as f64
    );
    let (mut objects, mut structural, mut placed, mut kept, mut tuples) = (Vec::new(), Vec::new(), 0, 0, 0);
    for (s, l) in scans.iter().zip(&layouts) {
        let mut count: BTreeMap<u16, usize> = BTreeMap::new();
        for v in &s.vertices {
            *count.entry(v.object_id).or_default() += 1;
        }
        for o in &s.objects {
            let c = count.get(&(o.id as u16)).copied().unwrap_or(0);
            if o.shape.is_structural() {
                structural.push(c)
            } else {
                objects.push(c)
            }
        }
        placed += l.objects.len();
        kept += s.objects.len();
        tuples += s.relationships.len();
    }
    let voxels: Vec<f64> = layouts
        .iter()
        .take(8)
        .enumerate()
        .map(|(i, l)| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
            ksgn_synth::scanner::observe(&mut rng, &l.objects, l.room, cfg.target_vertices).voxel
        })
        .collect();
    println!("fusion voxel edge (m) of the first 8 layouts: {voxels:.3?}");
    println!("vertices per object (not floor/wall/ceiling): {}", quantiles(objects));
    println!("vertices per floor/wall/ceiling: {}", quantiles(structural));
    println!(
        "objects per scan placed {:.1}, annotated {:.1}; tuples per scan {:.1}",
        placed as f64 / n as f64,
        kept as f64 / n as f64,
        tuples as f64 / n as f64
    );
    if let Some(i) = args.iter().position(|a| a == "--generate") {
        let dir = std::path::PathBuf::from(&args[i + 1]);
        let full = SynthConfig::preset("default")?;
        let rep = generate(&dir, &stats, &full, false)?;
        println!(
            "generate default ({} scans) to {}: {:.1} s, {:.2} scans/s, {} points, objects/scan {:.1} (source {:.1}), tuples/scan {:.1} (source {:.1})",
            rep.scans,
            dir.display(),
            rep.seconds,
            rep.scans as f64 / rep.seconds,
            rep.points,
            rep.stats_match.mean_objects_generated,
            rep.stats_match.mean_objects_source,
            rep.stats_match.tuples_per_scan_generated,
            rep.stats_match.tuples_per_scan_source
        );
    }
    Ok(())
}
