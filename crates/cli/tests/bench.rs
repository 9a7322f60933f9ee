//! `ksgn bench`: the structure of its output (every timed cell, the settings it records, one
//! fresh process per thread count), with the quick model section so it runs in seconds. No
//! timing is asserted: the machine running the tests may be loaded.

#![cfg(feature = "bench")]

mod common;

use common::ksgn;

/// The `min / median / max (N)` cells of a Markdown line.
fn timed_cells(line: &str) -> Vec<(f64, f64, f64, usize)> {
    line.split('|')
        .filter_map(|cell| {
            let (stats, n) = cell.trim().split_once(" (")?;
            let n: usize = n.strip_suffix(')')?.parse().ok()?;
            let v: Vec<f64> = stats.split(" / ").map(|x| x.parse().ok()).collect::<Option<_>>()?;
            (v.len() == 3).then(|| (v[0], v[1], v[2], n))
        })
        .collect()
}

#[test]
fn quick_model_bench_reports_min_median_max_and_settings_per_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("BENCHMARKS.md");
    let run = ksgn(&[&"bench", &"--only", &"model", &"--quick", &"--threads", &"1,2", &"--out", &out]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let doc = std::fs::read_to_string(&out).unwrap();
    for child in ["model, 1 thread(s), fresh process", "model, 2 thread(s), fresh process"] {
        assert!(run.stderr.contains(child), "no child for '{child}':\n{}", run.describe());
    }
    let settings =
        doc.lines().find(|l| l.starts_with("Settings: ")).unwrap_or_else(|| panic!("no settings line:\n{doc}"));
    for part in
        ["flush-to-zero ", "heap-only allocations ", "precision fp32", "threads 1, 2", "Load average at the start "]
    {
        assert!(settings.contains(part), "settings line lacks '{part}': {settings}");
    }
    if cfg!(all(target_arch = "x86_64", target_env = "gnu")) {
        assert!(settings.contains("flush-to-zero on, heap-only allocations on"), "{settings}");
        // Each child records its own settings: threads | flush-to-zero | heap-only | load.
        for t in [1, 2] {
            let row = format!("| {t} | on | on | ");
            assert!(doc.lines().any(|l| l.starts_with(&row)), "no settings row '{row}' of the child:\n{doc}");
        }
    }
    let cells: Vec<_> = doc.lines().flat_map(timed_cells).collect();
    // 2 encoders × 2 cells, 3 models × 2 cells, 3 optimizer rows × 2 cells; per thread count.
    assert_eq!(cells.len(), 2 * (2 * 2 + 3 * 2 + 3 * 2), "timed cells:\n{doc}");
    for (min, median, max, _) in &cells {
        assert!(min <= median && median <= max && *min > 0.0, "{min} / {median} / {max}\n{doc}");
    }
    // --quick times 3 runs; the optimizer-step cells (milliseconds each) always 30.
    let runs: Vec<usize> = cells.iter().map(|c| c.3).collect();
    assert_eq!(runs.iter().filter(|&&n| n == 3).count(), 2 * (2 * 2 + 3 * 2), "{runs:?}");
    assert_eq!(runs.iter().filter(|&&n| n == 30).count(), 2 * 3 * 2, "{runs:?}");
    for model in ["SGPN", "SGFN", "KSGN"] {
        for t in [1, 2] {
            let prefix = format!("| {model} | ");
            let row =
                doc.lines().filter(|l| l.starts_with(&prefix)).filter(|l| l.contains(&format!(" | {t} | "))).count();
            assert_eq!(row, 2, "{model} at {t} thread(s): a whole-model and an optimizer row\n{doc}");
        }
    }
}

#[test]
fn bad_thread_counts_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("BENCHMARKS.md");
    let run = ksgn(&[&"bench", &"--only", &"model", &"--threads", &"1,0", &"--out", &out]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("--threads 0: a thread count is at least 1"), "{}", run.describe());
    let child = ksgn(&[&"bench", &"--threads", &"1,2", &"--child-out", &dir.path().join("c.json")]);
    assert_eq!(child.code, Some(2), "{}", child.describe());
    assert!(child.stderr.contains("measures one thread count"), "{}", child.describe());
    assert!(!out.exists());
}
