//! Generation throughput and the statistics-match report (`ksgn-synth`).

use ksgn_plumbing::machine;
use ksgn_pointcloud::ply::{write_labeled_ply, PlyFormat};
use ksgn_synth::{generate_scan, layout_scans, stats_match, SceneStatistics, SynthConfig};
use std::time::Instant;

/// Times `timed_scans` scans of the default preset (in memory, plus formatting the ascii and
/// binary PLY into memory), and computes the statistics match over all scans of the default
/// preset (layouts only: the match does not depend on the points).
pub fn run(timed_scans: usize, seed: u64) -> anyhow::Result<String> {
    use rayon::prelude::*;
    let stats = SceneStatistics::embedded();
    let mut cfg = SynthConfig::preset("default")?;
    cfg.seed = seed;
    let threads = rayon::current_num_threads();
    let cpu = machine::cpu();
    let nproc = cpu.cores;
    // Baseline: layout only (objects, placement, tuples), single thread.
    let t = Instant::now();
    let layouts = layout_scans(&stats, seed, &cfg)?;
    let layout_s = t.elapsed().as_secs_f64();
    let m = stats_match(&stats, &layouts);
    // Full scans (points) in parallel, then PLY encoding.
    let t = Instant::now();
    let scans: Vec<_> =
        (0..timed_scans).into_par_iter().map(|i| generate_scan(&stats, i, seed, &cfg)).collect::<Result<_, _>>()?;
    let gen_s = t.elapsed().as_secs_f64();
    let points: usize = scans.iter().map(|s| s.vertices.len()).sum();
    let encoded_bytes = |format: PlyFormat| -> usize {
        scans
            .par_iter()
            .map(|s| {
                let mut b = Vec::new();
                write_labeled_ply(&mut b, &s.vertices, format).unwrap();
                b.len()
            })
            .sum()
    };
    let t = Instant::now();
    let ascii_bytes = encoded_bytes(PlyFormat::Ascii);
    let ascii_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let bin_bytes = encoded_bytes(PlyFormat::BinaryLittleEndian);
    let bin_s = t.elapsed().as_secs_f64();
    let per_scan = (gen_s + ascii_s) / timed_scans as f64;
    let mut s = String::from("## Synthetic dataset generation (`ksgn-synth`)\n\n");
    s.push_str(&format!("Machine: {} (nproc {nproc}), rayon threads {threads}, seed {seed}, preset `default` ({} scans, {} target vertices/scan).\n\n", cpu.model, cfg.scans, cfg.target_vertices));
    s.push_str("| stage | scans | seconds | scans/s | points/s |\n|---|---|---|---|---|\n");
    s.push_str(&format!(
        "| layout only (baseline, 1 thread, all scans) | {} | {layout_s:.3} | {:.1} | – |\n",
        cfg.scans,
        cfg.scans as f64 / layout_s
    ));
    s.push_str(&format!(
        "| layout + points ({threads} threads) | {timed_scans} | {gen_s:.3} | {:.2} | {:.0} |\n",
        timed_scans as f64 / gen_s,
        points as f64 / gen_s
    ));
    s.push_str(&format!(
        "| ascii PLY encoding ({:.1} MB) | {timed_scans} | {ascii_s:.3} | {:.2} | {:.0} |\n",
        ascii_bytes as f64 / 1e6,
        timed_scans as f64 / ascii_s,
        points as f64 / ascii_s
    ));
    s.push_str(&format!(
        "| binary PLY encoding ({:.1} MB) | {timed_scans} | {bin_s:.3} | {:.2} | {:.0} |\n",
        bin_bytes as f64 / 1e6,
        timed_scans as f64 / bin_s,
        points as f64 / bin_s
    ));
    s.push_str(&format!(
        "\nPoints per scan: {:.0}. Generation with ascii output ≈ {:.2} s/scan → the default dataset ≈ {:.0} s plus disk writes; ratio full-scan/layout-only time per scan: {:.0}×.\n\n",
        points as f64 / timed_scans as f64,
        per_scan,
        per_scan * cfg.scans as f64,
        (gen_s / timed_scans as f64) / (layout_s / cfg.scans as f64) * threads as f64
    ));
    s.push_str("Statistics match of the default dataset against the real 3DSSG statistics (committed file):\n\n");
    s.push_str("| measure | generated | source |\n|---|---|---|\n");
    s.push_str(&format!("| class-frequency Pearson r (160 classes) | {:.3} | 1 |\n", m.class_frequency_r));
    s.push_str(&format!("| predicate-frequency Pearson r (26 predicates) | {:.3} | 1 |\n", m.predicate_frequency_r));
    s.push_str(&format!(
        "| mean objects per scan | {:.1} | {:.1} |\n",
        m.mean_objects_generated, m.mean_objects_source
    ));
    s.push_str(&format!(
        "| tuples per scan | {:.1} | {:.1} |\n",
        m.tuples_per_scan_generated, m.tuples_per_scan_source
    ));
    s.push_str(&format!("| close-by pairs per class pair, Pearson r | {:.3} | 1 |\n", m.proximity_r));
    for ((name, g), (_, src)) in m.predicate_mix_generated.entries().iter().zip(m.predicate_mix_source.entries()) {
        s.push_str(&format!("| {name}, share of tuples (pairs) | {:.1} % | {:.1} % |\n", 100.0 * g, 100.0 * src));
    }
    s.push_str("\nLayouts hold every placed object; `ksgn synth` reports the same figures on the written scans (objects the scanner saw).\n");
    Ok(s)
}
