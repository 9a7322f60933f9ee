//! Throughput figures of `ksgn-pointcloud`: PLY parsing (MB/s, ascii and binary) against a plain
//! `fs::read` of the same file, and whole-dataset preprocessing (scans/s, uncached `prepare`) on
//! 1 and 2 threads.

use ksgn_plumbing::{machine, IoError};
use ksgn_pointcloud::cache::prepare;
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::fixture::{room_scan, write_dataset, write_scan};
use ksgn_pointcloud::ply::{read_labeled_ply, PlyFormat, PlyReadOptions};
use ksgn_vocab::formats::PLY_FILE;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// A dataset root to preprocess; `None` = a generated fixture dataset.
    pub data_root: Option<PathBuf>,
    /// Scans of the generated dataset.
    pub scans: usize,
    /// Vertices per generated scan (≈ 80k = a ~5 MB ascii 3RScan PLY).
    pub vertices: usize,
    /// Repetitions of each parse measurement (the best is reported).
    pub reps: usize,
    pub seed: u64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions { data_root: None, scans: 12, vertices: 80_000, reps: 5, seed: 7 }
    }
}

fn best_of<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.expect("at least one repetition"))
}

/// Runs the measurements and returns a Markdown section.
pub fn run(opts: &BenchOptions) -> anyhow::Result<String> {
    let work = std::env::temp_dir().join(format!("ksgn-pointcloud-bench-{}", std::process::id()));
    let result = run_in(opts, &work);
    let _ = std::fs::remove_dir_all(&work);
    result
}

fn run_in(opts: &BenchOptions, work: &Path) -> anyhow::Result<String> {
    let mut md = String::new();
    let cpu = machine::cpu();
    md.push_str("## Point clouds: PLY parsing and preprocessing (`ksgn-pointcloud`)\n\n");
    md.push_str(&format!(
        "Machine: {} (`nproc` = {}); seed {}; best of {} repetitions for parsing.\n\n",
        cpu.model, cpu.cores, opts.seed, opts.reps
    ));

    // PLY parsing of one generated scan in each format.
    md.push_str(&format!("### PLY parse throughput ({} vertices, 1 thread)\n\n", opts.vertices));
    md.push_str(
        "| format | file MB | fs::read MB/s | parse (read + parse) MB/s | parse / read time |\n|---|---|---|---|---|\n",
    );
    let scan = room_scan("bench-scan", opts.vertices, opts.seed);
    for (format, name) in [(PlyFormat::Ascii, "ascii"), (PlyFormat::BinaryLittleEndian, "binary_little_endian")] {
        let root = work.join(name);
        write_scan(&root, &scan, opts.vertices / 20, format, opts.seed).map_err(IoError::at(&root))?;
        let path = root.join(&scan.scan_id).join(PLY_FILE);
        let mb = std::fs::metadata(&path).map_err(IoError::at(&path))?.len() as f64 / 1e6;
        let (t_read, _) = best_of(opts.reps, || std::fs::read(&path).map(|b| b.len()));
        let (t_parse, cloud) = best_of(opts.reps, || read_labeled_ply(&path, &PlyReadOptions::default()));
        let n = cloud?.cloud.len();
        md.push_str(&format!(
            "| {name} ({n} vertices) | {mb:.2} | {:.0} | {:.0} | {:.1}× |\n",
            mb / t_read,
            mb / t_parse,
            t_parse / t_read
        ));
    }

    // Whole-dataset preprocessing.
    let (root, what) = match &opts.data_root {
        Some(r) => (r.clone(), format!("dataset `{}`", r.display())),
        None => {
            let r = work.join("dataset");
            write_dataset(&r, opts.scans, opts.vertices, PlyFormat::Ascii, opts.seed).map_err(IoError::at(&r))?;
            (r, format!("generated dataset: {} ascii scans of {} vertices", opts.scans, opts.vertices))
        }
    };
    let cfg = PrepConfig { seed: opts.seed, ..PrepConfig::default() };
    md.push_str(&format!(
        "\n### Preprocessing throughput (uncached `prepare`, {what}; setting {}, P = {}, Pu = {}, edge rule {:?})\n\n",
        cfg.setting, cfg.points_per_object, cfg.points_per_union, cfg.edge_rule
    ));
    md.push_str("| threads | scans | seconds | scans/s | speed-up vs 1 thread |\n|---|---|---|---|---|\n");
    let mut base = None;
    let mut summary_line = String::new();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let cache = work.join(format!("cache-{threads}"));
        let t = Instant::now();
        let ds = pool.install(|| prepare(&root, &cfg, &cache, false))?;
        let secs = t.elapsed().as_secs_f64();
        let used: usize = ds.summary.splits.values().map(|s| s.scans_used).sum();
        let rate = used as f64 / secs;
        let speedup = base.map(|b: f64| rate / b).unwrap_or(1.0);
        base.get_or_insert(rate);
        md.push_str(&format!("| {threads} | {used} | {secs:.2} | {rate:.2} | {speedup:.2}× |\n"));
        if threads == 1 {
            let t = Instant::now();
            let again = prepare(&root, &cfg, &cache, false)?;
            summary_line = format!(
                "\nCached re-run (`prepare` on the unchanged dataset): {:.3} s (from cache: {}).\n",
                t.elapsed().as_secs_f64(),
                again.summary.from_cache
            );
        }
    }
    md.push_str(&summary_line);
    Ok(md)
}
