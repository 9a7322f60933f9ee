//! The `resources` section: peak memory of `ksgn prep` and `ksgn predict` on the stress scene of
//! the resource bounds (1,000,000 vertices, 300 objects, 5,310 directed candidate edges;
//! `ksgn_pointcloud::fixture::line_of_cubes`), and a refusal by a cap. Each command runs as a
//! child process of the running `ksgn` executable (so only `ksgn bench` can run this section) and
//! reports its own peak resident set size (VmHWM) through [`PEAK_RSS_ENV`]. (`wait4`'s
//! `ru_maxrss` will not do: Linux carries the forking parent's high-water mark into the child
//! across exec, so every child would read as large as the bench process itself.)

use anyhow::{bail, Context};
use ksgn_model::{KgMode, ModelKind};
use ksgn_plumbing::numerics::ALLOCATOR_ENV;
use ksgn_pointcloud::fixture::{line_of_cubes, write_one_scan_dataset};
use ksgn_run::{Preset, TrainConfig};
use ksgn_vocab::Setting;
use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

pub const VERTICES: usize = 1_000_000;
pub const OBJECTS: usize = 300;

pub use ksgn_plumbing::machine::{report_peak_rss, PEAK_RSS_ENV};

/// Exit code, peak RSS (MiB), wall seconds and stderr of `ksgn <args>`.
struct Measured {
    code: i32,
    /// Peak RSS; with repetitions the largest, and `rss_min_mib` the smallest.
    rss_mib: f64,
    rss_min_mib: f64,
    secs: f64,
    stderr: String,
}

fn measure(args: &[&dyn AsRef<std::ffi::OsStr>]) -> anyhow::Result<Measured> {
    measure_with(args, &[])
}

/// [`measure`] with extra environment variables for the child.
fn measure_with(args: &[&dyn AsRef<std::ffi::OsStr>], envs: &[(&str, &str)]) -> anyhow::Result<Measured> {
    let exe = std::env::current_exe().context("locating the ksgn executable")?;
    let dir = tempfile::tempdir().context("creating a temporary folder")?;
    let (err_path, rss_path) = (dir.path().join("stderr"), dir.path().join("peak-rss"));
    let err_file = std::fs::File::create(&err_path).with_context(|| format!("creating {}", err_path.display()))?;
    let start = Instant::now();
    let status = Command::new(&exe)
        .args(args.iter().map(|a| a.as_ref()))
        .env(PEAK_RSS_ENV, &rss_path)
        .envs(envs.iter().copied())
        .stdout(Stdio::null())
        .stderr(err_file)
        .status()
        .with_context(|| format!("running {}", exe.display()))?;
    let secs = start.elapsed().as_secs_f64();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let kb: f64 = std::fs::read_to_string(&rss_path)
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .with_context(|| format!("the child wrote no peak RSS (needs /proc): {stderr}"))?;
    Ok(Measured { code: status.code().unwrap_or(-1), rss_mib: kb / 1024.0, rss_min_mib: kb / 1024.0, secs, stderr })
}

/// Runs a command that must succeed `PREDICT_REPEATS` times: the peak varies from run to run by up
/// to 2× (where libtorch's and the allocator's memory lands), so the range is reported.
fn measure_repeated(
    what: &str,
    args: &[&dyn AsRef<std::ffi::OsStr>],
    envs: &[(&str, &str)],
) -> anyhow::Result<Measured> {
    let mut all = Vec::new();
    for _ in 0..PREDICT_REPEATS {
        all.push(ok(what, measure_with(args, envs)?)?);
    }
    let mut m = all.pop().expect("at least one run");
    for o in all {
        m.rss_mib = m.rss_mib.max(o.rss_mib);
        m.rss_min_mib = m.rss_min_mib.min(o.rss_min_mib);
        m.secs = m.secs.min(o.secs);
    }
    Ok(m)
}

const PREDICT_REPEATS: usize = 3;

fn ok(what: &str, m: Measured) -> anyhow::Result<Measured> {
    if m.code != 0 {
        bail!("{what} failed (exit {}):\n{}", m.code, m.stderr);
    }
    Ok(m)
}

/// A one-iteration run of `kind` (quick preset, so the model has its real size) to predict with.
fn tiny_run(dir: &Path, data: &Path, kind: ModelKind, seed: u64) -> anyhow::Result<std::path::PathBuf> {
    let kg = (kind == ModelKind::Ksgn).then_some(KgMode::External);
    let mut cfg = TrainConfig::preset(Preset::Quick, kind, kg, Setting::O160R26);
    cfg.data = data.to_path_buf();
    cfg.out = dir.join(format!("run-{}", kind.name()));
    cfg.seed = seed;
    cfg.threads = 1;
    cfg.optim.iterations = 1;
    cfg.validation.interval = 1;
    if kg.is_some() {
        let path = dir.join("kg.safetensors");
        if !path.exists() {
            let (graph, _, _) = ksgn_kg_build::build_external(Setting::O160R26, &Default::default())?;
            graph.save(&path)?;
        }
        cfg.knowledge_graph = Some(path);
    }
    let config = dir.join(format!("{}.toml", kind.name()));
    cfg.save(&config)?;
    ok("training the tiny run", measure(&[&"train", &"--config", &config, &"--quiet"])?)?;
    Ok(cfg.out)
}

/// Runs the section; returns its Markdown.
pub fn run(seed: u64) -> anyhow::Result<String> {
    let tmp = tempfile::tempdir().context("creating a temporary folder")?;
    let big = tmp.path().join("big");
    let scan = line_of_cubes("stress0", VERTICES, OBJECTS);
    write_one_scan_dataset(&big, &scan, seed).context("writing the stress scene")?;
    let ply = big.join("stress0").join(ksgn_vocab::formats::PLY_FILE);
    let ply_mib = std::fs::metadata(&ply)?.len() as f64 / (1024.0 * 1024.0);
    let small = tmp.path().join("small");
    // 6 scans: the fewest with a validation scan at 3DSSG's fractions (training needs one)
    let synth = ksgn_synth::SynthConfig { scans: 6, seed, ..ksgn_synth::SynthConfig::preset("small")? };
    ksgn_synth::generate(&small, &ksgn_synth::stats::SceneStatistics::embedded(), &synth, false)?;

    let mut md = String::new();
    let caps = ksgn_pointcloud::config::ResourceLimits::default();
    let _ = writeln!(md, "## Resource bounds: peak memory of prep and predict (`ksgn bench --only resources`)\n");
    let _ = writeln!(
        md,
        "Stress scene `ksgn_pointcloud::fixture::line_of_cubes`: {VERTICES} vertices, {OBJECTS} objects, \
         binary PLY of {ply_mib:.1} MiB; P = 128, Pu = 256, the 0.5 m rule. Each command is a child process; \
         peak RSS is its own VmHWM; each predict runs {PREDICT_REPEATS} times and the largest peak is shown (the smallest in parentheses), seconds are the fastest run. Models: quick preset, one training iteration (memory does not depend on the weights); \
         libtorch 1 thread. The default caps: `--max-vertices {}`, `--max-objects {}`, `--max-edges {}`.\n",
        caps.max_vertices,
        caps.max_objects,
        caps.max_edges
    );
    let _ = writeln!(
        md,
        "| command | result | peak RSS (MiB) | above the idle binary (MiB) | that / PLY size | seconds |\n|---|---|---:|---:|---:|---:|"
    );
    // Baseline: the binary with libtorch loaded, doing nothing.
    let idle = ok("ksgn vocab", measure(&[&"vocab"])?)?;
    let mut row = |cmd: &str, result: &str, m: &Measured| {
        let above = m.rss_mib - idle.rss_mib;
        let range = if m.rss_min_mib < m.rss_mib { format!(" (min {:.0})", m.rss_min_mib) } else { String::new() };
        let _ = writeln!(
            md,
            "| {cmd} | {result} | {:.0}{range} | {above:.0} | {:.1}× | {:.1} |",
            m.rss_mib,
            above / ply_mib,
            m.secs
        );
    };
    row("`ksgn vocab` (baseline)", "the binary and its libraries, no work", &idle);
    let cache = tmp.path().join("cache");
    let prep = ok(
        "prep of the stress scene",
        measure(&[&"prep", &"--data", &big, &"--cache", &cache, &"--quiet", &"--threads", &"1"])?,
    )?;
    let summary = std::fs::read_dir(&cache)?.flatten().filter(|e| e.path().is_dir()).count();
    row("`ksgn prep` (1 thread)", &format!("prepared ({summary} cache folder)"), &prep);
    let refused = measure(&[
        &"prep",
        &"--data",
        &big,
        &"--cache",
        &tmp.path().join("cache-capped"),
        &"--quiet",
        &"--threads",
        &"1",
        &"--max-edges",
        &"5000",
    ])?;
    if refused.code == 0 || !refused.stderr.contains("--max-edges") {
        bail!("prep --max-edges 5000 was not refused:\n{}", refused.stderr);
    }
    row("`ksgn prep --max-edges 5000`", "refused: 5310 directed candidate edges exceed the cap", &refused);
    let mut predictions = Vec::new();
    for kind in ModelKind::ALL {
        let run = tiny_run(tmp.path(), &small, kind, seed)?;
        let out = tmp.path().join(format!("pred-{}", kind.name()));
        let predict = |envs: &[(&str, &str)]| {
            let args: [&dyn AsRef<std::ffi::OsStr>; 12] = [
                &"predict",
                &"--checkpoint",
                &run,
                &"--scan",
                &ply,
                &"--out",
                &out,
                &"--quiet",
                &"--dot-binary",
                &"never",
                &"--threads",
                &"1",
            ];
            measure_repeated("predict on the stress scene", &args, envs)
        };
        let m = predict(&[])?;
        let graph: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(ksgn_predict::output::JSON_FILE))?)?;
        let n = graph["objects"].as_array().map_or(0, |a| a.len());
        row(&format!("`ksgn predict` {}", kind.name()), &format!("scene graph of {n} objects"), &m);
        predictions.push((kind, m, predict(&[(ALLOCATOR_ENV, "glibc")])?));
    }
    allocator_section(&mut md, tmp.path(), &small, seed, predictions)?;
    Ok(md)
}

/// Training iterations of the allocator comparison's `ksgn train` rows.
const ALLOCATOR_TRAIN_ITERATIONS: u64 = 40;

/// What the allocator setting buys: the same commands with the
/// setting (`tuned`, every ksgn process's default) and without it (`KSGN_ALLOCATOR=glibc`), on
/// time and peak RSS: the predictions on the stress scene measured above, and a short quick
/// training run of each model on the small dataset's whole scans.
fn allocator_section(
    md: &mut String,
    tmp: &Path,
    small: &Path,
    seed: u64,
    predictions: Vec<(ModelKind, Measured, Measured)>,
) -> anyhow::Result<()> {
    let _ = writeln!(
        md,
        "\n### The allocator setting on and off\n\n`tuned` is every ksgn process's start-up setting \
         (`M_MMAP_MAX = 0`, `M_TRIM_THRESHOLD = 1 GiB`, `ksgn_plumbing::numerics`); `glibc` is glibc's own \
         parameters (`{ALLOCATOR_ENV}=glibc`). Same children as above, run in this window: predict as above \
         ({PREDICT_REPEATS} runs each, fastest time, largest peak); train is `ksgn train` of the quick preset for \
         {ALLOCATOR_TRAIN_ITERATIONS} iterations on the whole scans of the 6-scan dataset (no sub-graph sampling), \
         1 thread, one run each (its seconds include start-up and one validation pass).\n"
    );
    let _ = writeln!(
        md,
        "| command | peak RSS tuned (MiB) | peak RSS glibc (MiB) | seconds tuned | seconds glibc | glibc / tuned time |\n|---|---:|---:|---:|---:|---:|"
    );
    let mut row = |cmd: String, tuned: &Measured, glibc: &Measured| {
        let _ = writeln!(
            md,
            "| {cmd} | {:.0} | {:.0} | {:.2} | {:.2} | {:.2}× |",
            tuned.rss_mib,
            glibc.rss_mib,
            tuned.secs,
            glibc.secs,
            glibc.secs / tuned.secs
        );
    };
    for (kind, tuned, glibc) in &predictions {
        row(format!("`ksgn predict` {} (stress scene)", kind.name()), tuned, glibc);
    }
    for kind in ModelKind::ALL {
        let kg = (kind == ModelKind::Ksgn).then_some(KgMode::External);
        let mut cfg = TrainConfig::preset(Preset::Quick, kind, kg, Setting::O160R26);
        cfg.data = small.to_path_buf();
        cfg.seed = seed;
        cfg.threads = 1;
        // Whole scans: steps large enough for buffers over glibc's mmap threshold.
        cfg.subgraph.enabled = false;
        cfg.optim.iterations = ALLOCATOR_TRAIN_ITERATIONS;
        cfg.validation.interval = ALLOCATOR_TRAIN_ITERATIONS;
        cfg.knowledge_graph = kg.map(|_| tmp.join("kg.safetensors")); // written by `tiny_run`
        let mut train = |allocator: &str| -> anyhow::Result<Measured> {
            cfg.out = tmp.join(format!("alloc-{}-{allocator}", kind.name()));
            let config = tmp.join(format!("alloc-{}-{allocator}.toml", kind.name()));
            cfg.save(&config)?;
            ok(
                "the allocator comparison's training run",
                measure_with(&[&"train", &"--config", &config, &"--quiet"], &[(ALLOCATOR_ENV, allocator)])?,
            )
        };
        let tuned = train("tuned")?;
        let glibc = train("glibc")?;
        row(format!("`ksgn train` {}, {ALLOCATOR_TRAIN_ITERATIONS} iterations", kind.name()), &tuned, &glibc);
    }
    Ok(())
}
