//! Crash safety of long runs: `ksgn train` SIGKILLed mid-epoch and while a checkpoint is being
//! written, then `--resume`d, must end with exactly the metrics of an uninterrupted run (every
//! `metrics.csv` row once, same values apart from wall time); `ksgn reproduce` SIGKILLed between
//! runs and in the middle of one must leave no orphaned `ksgn train` and, rerun, end with the
//! tables and metrics of an uninterrupted study; `ksgn prep` SIGKILLed while writing its cache must
//! leave no half cache that a rerun would reuse; a crash between a checkpoint directory and its
//! pointer file must resume from the previous checkpoint; Ctrl-C saves where the run stopped.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// metrics.csv without the wall-time column: `(header, rows)`.
fn metrics(run: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap_or_default();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
    let wall = header.iter().position(|h| h == "wall_s");
    let strip = |v: Vec<String>| {
        v.into_iter().enumerate().filter(|(i, _)| Some(*i) != wall).map(|(_, x)| x).collect::<Vec<_>>()
    };
    let rows = lines.map(|l| strip(l.split(',').map(str::to_string).collect())).collect();
    (strip(header), rows)
}

/// `last_metrics` of the final checkpoint (what `ksgn train` reports at the end).
fn final_state(run: &Path) -> serde_json::Value {
    let ptr: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoints/last.json")).unwrap()).unwrap();
    let dir = run.join("checkpoints").join(ptr["dir"].as_str().unwrap());
    let mut s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap()).unwrap();
    s.as_object_mut().unwrap().remove("wall_s");
    s
}

fn spawn(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Child {
    let mut c = Command::new(KSGN);
    for a in args {
        c.arg(a.as_ref());
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("spawn ksgn")
}

/// Polls `cond` every millisecond until it holds (then SIGKILLs the child: `Child::kill` is
/// SIGKILL on Unix) or the child exits. Returns true if the kill happened.
fn kill_when(child: &mut Child, timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "ksgn exited with {status} before the kill point");
            return false;
        }
        if cond() {
            child.kill().unwrap();
            child.wait().unwrap();
            return true;
        }
        assert!(start.elapsed() < timeout, "kill point not reached within {timeout:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn data_rows(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.csv")).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

/// A checkpoint directory under construction (`checkpoints/.<name>.tmp`).
fn checkpoint_in_progress(run: &Path) -> bool {
    std::fs::read_dir(run.join("checkpoints"))
        .map(|rd| {
            rd.flatten().any(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with('.') && n.ends_with(".tmp")
            })
        })
        .unwrap_or(false)
}

const ITERATIONS: u64 = 24;
const INTERVAL: u64 = 4;

#[test]
fn train_killed_and_resumed_matches_uninterrupted_run() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 11);
    let reference = t.path().join("reference");
    let cfg_ref = t.path().join("reference.toml");
    tiny_config(&cfg_ref, &data, &reference, ITERATIONS, INTERVAL);
    ksgn_ok(&[&"train", &"--config", &cfg_ref, &"--quiet"]);
    let (ref_header, ref_rows) = metrics(&reference);
    assert_eq!(ref_rows.len() as u64, ITERATIONS / INTERVAL, "one metrics row per validation");
    let ref_state = final_state(&reference);

    // Kill points: after 1 and 3 validations (between checkpoints, i.e. mid-epoch), and at the
    // moment a checkpoint directory is being written, twice.
    let run = t.path().join("interrupted");
    let cfg = t.path().join("interrupted.toml");
    tiny_config(&cfg, &data, &run, ITERATIONS, INTERVAL);
    let mut kills = Vec::new();
    let points: [(&str, usize); 4] = [("mid-epoch", 1), ("checkpoint", 0), ("mid-epoch", 3), ("checkpoint", 0)];
    for (k, (what, rows)) in points.iter().enumerate() {
        let resume = k > 0;
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"train", &"--config", &cfg, &"--quiet"];
        if resume {
            args.push(&"--resume");
        }
        let mut child = spawn(&args);
        let before = data_rows(&run);
        let killed = match *what {
            "mid-epoch" => {
                kill_when(&mut child, Duration::from_secs(120), || data_rows(&run) >= *rows && data_rows(&run) > before)
            }
            _ => kill_when(&mut child, Duration::from_secs(120), || checkpoint_in_progress(&run)),
        };
        kills.push((what.to_string(), killed, data_rows(&run)));
    }
    // resume to the end (possibly several times if the run was not killed at all)
    let r = ksgn(&[&"train", &"--config", &cfg, &"--quiet", &"--resume"]);
    assert_eq!(r.code, Some(0), "resume failed after kills {kills:?}:\n{}", r.describe());
    eprintln!("kills (point, happened, metrics rows at kill): {kills:?}");
    assert!(kills.iter().filter(|k| k.1).count() >= 2, "fewer than two kills happened: {kills:?}");

    let (header, rows) = metrics(&run);
    assert_eq!(header, ref_header);
    let iters: Vec<&String> = rows.iter().map(|r| &r[0]).collect();
    let ref_iters: Vec<&String> = ref_rows.iter().map(|r| &r[0]).collect();
    assert_eq!(iters, ref_iters, "metrics.csv rows lost or duplicated (iterations)");
    assert_eq!(rows, ref_rows, "resumed metrics differ from the uninterrupted run");
    assert_eq!(final_state(&run), ref_state, "final checkpoint state differs");
}

/// The entries of `run/checkpoints`, sorted.
fn checkpoint_entries(run: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The process dies (the test-only fault `KSGN_FAULT`, an abort) after the iteration-8 `last`
/// checkpoint directory is in place and before `last.json` points at it: `last.json` still names
/// the iteration-4 checkpoint, the resume continues from there, the unreferenced directory goes,
/// and the run ends with the metrics of an uninterrupted one.
#[test]
fn crash_between_checkpoint_and_pointer_resumes_from_the_previous_checkpoint() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 17);
    let reference = t.path().join("reference");
    let cfg_ref = t.path().join("reference.toml");
    tiny_config(&cfg_ref, &data, &reference, 12, 4);
    ksgn_ok(&[&"train", &"--config", &cfg_ref, &"--quiet"]);

    let run = t.path().join("crashed");
    let cfg = t.path().join("crashed.toml");
    tiny_config(&cfg, &data, &run, 12, 4);
    let r = output_of(
        ksgn_command(&[&"train", &"--config", &cfg, &"--quiet"])
            .env("KSGN_FAULT", "after-checkpoint-dir:last:8")
            .current_dir(t.path()), // where a core dump of the abort would go
    );
    assert_eq!(r.code, None, "expected the injected abort:\n{}", r.describe());
    let stray: Vec<String> =
        checkpoint_entries(&run).into_iter().filter(|n| n.starts_with("last-000000008-")).collect();
    assert_eq!(stray.len(), 1, "the iteration-8 directory is in place: {:?}", checkpoint_entries(&run));
    assert_eq!(final_state(&run)["iteration"], 4, "last.json moved on without its pointer write");

    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet", &"--resume"]);
    assert_eq!(metrics(&run), metrics(&reference), "resumed metrics differ from the uninterrupted run");
    assert_eq!(final_state(&run), final_state(&reference), "final checkpoint state differs");
    let left = checkpoint_entries(&run);
    assert!(!left.contains(&stray[0]), "the unreferenced directory is still there: {left:?}");
    assert_eq!(left.len(), 4, "only best.json, last.json and their two directories remain: {left:?}");
}

fn cache_dirs(cache: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(cache)
        .map(|rd| rd.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect())
        .unwrap_or_default()
}

/// Every published (non-temporary) cache folder must be complete: a manifest and its split files.
fn assert_no_half_cache(cache: &Path) {
    for d in cache_dirs(cache) {
        let name = d.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue; // a temporary build folder, never read
        }
        let files = files_under(&d);
        assert!(d.join("manifest.json").exists(), "published cache folder {name} without a manifest: {files:?}");
    }
}

/// The bytes of every file of the (single) published cache folder, by relative path.
fn cache_contents(cache: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let dirs: Vec<PathBuf> =
        cache_dirs(cache).into_iter().filter(|d| !d.file_name().unwrap().to_string_lossy().starts_with('.')).collect();
    assert_eq!(dirs.len(), 1, "expected one published cache folder in {}: {dirs:?}", cache.display());
    files_under(&dirs[0])
        .into_iter()
        .filter(|f| f.file_name().unwrap() != "manifest.json") // holds the build time
        .map(|f| {
            let b = std::fs::read(dirs[0].join(&f)).unwrap();
            (f, b)
        })
        .collect()
}

#[test]
fn prep_killed_mid_cache_is_rebuilt_not_half_used() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 8, 5);
    let clean = t.path().join("clean-cache");
    ksgn_ok(&[&"prep", &"--data", &data, &"--cache", &clean, &"--quiet", &"--threads", &"1"]);
    let expected = cache_contents(&clean);

    // Kill points with a fixed seed: a delay after the temporary cache folder appears.
    let cache = t.path().join("cache");
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut killed = 0;
    for _ in 0..3 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let delay = Duration::from_micros((state >> 33) % 20_000);
        let mut child = spawn(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"]);
        let mut seen: Option<Instant> = None;
        let hit = kill_when(&mut child, Duration::from_secs(120), || {
            let tmp = cache_dirs(&cache).iter().any(|d| d.file_name().unwrap().to_string_lossy().starts_with(".tmp"));
            if tmp && seen.is_none() {
                seen = Some(Instant::now());
            }
            seen.is_some_and(|s| s.elapsed() >= delay)
        });
        killed += hit as usize;
        assert_no_half_cache(&cache);
        if !hit {
            // finished before the kill point: start over so the next try kills a build
            std::fs::remove_dir_all(&cache).unwrap();
        }
    }
    eprintln!("prep killed {killed} of 3 times while writing its cache");
    ksgn_ok(&[&"prep", &"--data", &data, &"--cache", &cache, &"--quiet", &"--threads", &"1"]);
    assert_no_half_cache(&cache);
    assert_eq!(cache_contents(&cache), expected, "rebuilt cache differs from a clean build");
}

/// Run directories of a study (`<out>/runs/<setting>/<run>`), sorted.
fn study_runs(out: &Path) -> Vec<PathBuf> {
    let mut runs: Vec<PathBuf> = std::fs::read_dir(out.join("runs"))
        .into_iter()
        .flatten()
        .flatten()
        .flat_map(|s| std::fs::read_dir(s.path()).into_iter().flatten().flatten().map(|r| r.path()))
        .collect();
    runs.sort();
    runs
}

fn evaluated_runs(out: &Path) -> usize {
    study_runs(out).iter().filter(|r| r.join("eval-test/metrics.json").exists()).count()
}

/// The run directories that a live `ksgn train` child of the study in `out` trains into (from
/// the `--config <run>/requested.toml` of its command line).
fn live_trainers(out: &Path) -> Vec<PathBuf> {
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
            let config = Path::new(args.iter().skip_while(|a| *a != "--config").nth(1)?);
            (args.get(1).is_some_and(|a| a == "train") && config.starts_with(out))
                .then(|| config.parent().unwrap().to_path_buf())
        })
        .collect()
}

/// A live trainer that has validated once (of three times): two thirds of its run are left.
fn trainer_at_first_validation(out: &Path) -> bool {
    live_trainers(out).iter().any(|r| data_rows(r) == 1)
}

/// A killed study must take its `ksgn train` children with it at once: an orphan would go on
/// writing into the run directory that the rerun resumes. The kills happen when a trainer has
/// 100 iterations (a second or more) to go, so an orphan would outlive the 200 ms allowed for the
/// SIGKILL to land.
fn assert_no_orphan_trainer(out: &Path) {
    let start = Instant::now();
    while !live_trainers(out).is_empty() {
        assert!(start.elapsed() < Duration::from_millis(200), "orphaned trainers: {:?}", live_trainers(out));
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[allow(clippy::ptr_arg)] // the paths become `&dyn AsRef<OsStr>` trait objects, which need sized `PathBuf`s
fn reproduce_args<'a>(data: &'a PathBuf, out: &'a PathBuf) -> Vec<&'a dyn AsRef<std::ffi::OsStr>> {
    vec![
        &"reproduce",
        &"--data",
        data,
        &"--out",
        out,
        &"--iterations",
        &"150",
        &"--validation-interval",
        &"50",
        &"--jobs",
        &"2",
        &"--seeds",
        &"1",
        &"--quiet",
    ]
}

#[test]
fn reproduce_killed_between_and_during_runs_matches_uninterrupted_study() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    // 8 scans: the fewest with a test scan at 3DSSG's fractions (6 train, 1 validation, 1 test)
    synth_dataset(&data, 8, 13);
    let reference = t.path().join("reference");
    ksgn_ok(&reproduce_args(&data, &reference));
    let ref_runs = study_runs(&reference);
    assert_eq!(ref_runs.len(), 8, "{ref_runs:?}");

    let out = t.path().join("interrupted");
    let mut kills = Vec::new();
    for what in ["between runs", "during a run"] {
        let mut child = spawn(&reproduce_args(&data, &out));
        let done_before = evaluated_runs(&out);
        // "between runs": one run has just been evaluated while the other job is training.
        let killed = kill_when(&mut child, Duration::from_secs(300), || {
            trainer_at_first_validation(&out) && (what == "during a run" || evaluated_runs(&out) > done_before)
        });
        assert_no_orphan_trainer(&out);
        kills.push((what, killed, evaluated_runs(&out)));
    }
    eprintln!("kills (point, happened, runs evaluated at kill): {kills:?}");
    assert!(kills.iter().all(|k| k.1), "a kill point was not reached: {kills:?}");
    assert!(kills[1].2 < 8, "the second kill came after every run was evaluated: {kills:?}");
    ksgn_ok(&reproduce_args(&data, &out));

    let runs = study_runs(&out);
    assert_eq!(runs.len(), ref_runs.len());
    for (run, ref_run) in runs.iter().zip(&ref_runs) {
        assert_eq!(run.file_name(), ref_run.file_name());
        assert_eq!(metrics(run), metrics(ref_run), "{}: metrics.csv rows lost, duplicated or different", run.display());
        let eval = |r: &Path| std::fs::read_to_string(r.join("eval-test/metrics.json")).unwrap();
        assert_eq!(eval(run), eval(ref_run), "{}: test metrics differ", run.display());
    }
    for f in ["table2.csv", "table2.md", "error_analysis.md"] {
        let read = |d: &Path| std::fs::read_to_string(d.join(f)).unwrap();
        assert_eq!(read(&out), read(&reference), "{f} differs from the uninterrupted study");
    }
    // The main command's check: a finished study compared with a record says "identical", and
    // names the cell of a record that differs.
    let mut args = reproduce_args(&data, &out);
    let committed = reference.join("table2.csv");
    args.extend([&"--compare" as &dyn AsRef<std::ffi::OsStr>, &committed]);
    let r = ksgn_ok(&args);
    assert!(r.stdout.contains("table2.csv: identical"), "{}", r.describe());
    // The record with its first numeric cell (a mean, column 5 on) changed.
    let table = std::fs::read_to_string(&committed).unwrap();
    let mut lines: Vec<Vec<String>> = table.lines().map(|l| l.split(',').map(String::from).collect()).collect();
    let cell = lines.iter_mut().skip(1).find_map(|row| row.get_mut(4).filter(|c| !c.is_empty())).unwrap();
    *cell = "99.000000".into();
    let changed = t.path().join("changed.csv");
    let text: Vec<String> = lines.iter().map(|row| row.join(",")).collect();
    std::fs::write(&changed, text.join("\n") + "\n").unwrap();
    let mut args = reproduce_args(&data, &out);
    args.extend([&"--compare" as &dyn AsRef<std::ffi::OsStr>, &changed]);
    let r = ksgn_ok(&args);
    assert!(r.stdout.contains("1 cells differ") && r.stdout.contains("re_mean"), "{}", r.describe());
}

#[test]
fn second_trainer_on_a_run_directory_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let run = t.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    let held = std::fs::File::create(run.join(".lock")).unwrap();
    held.lock().unwrap();
    let cfg = t.path().join("tiny.toml");
    tiny_config(&cfg, &t.path().join("no-data"), &run, 4, 4);
    let r = ksgn(&[&"train", &"--config", &cfg, &"--quiet"]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("in use by another ksgn process") && r.stderr.contains("run"), "{}", r.describe());
}

/// Ctrl-C (SIGINT) mid-run: `ksgn train` finishes its iteration, saves a checkpoint there (not
/// only at the last validation), says so and exits 130; `--resume` then ends with exactly the
/// uninterrupted run's metrics. Off a terminal, progress comes as plain lines.
#[test]
fn ctrl_c_saves_where_it_stopped_and_resume_matches_uninterrupted_run() {
    const ITERATIONS: u64 = 160;
    const INTERVAL: u64 = 40;
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 12);
    let reference = t.path().join("reference");
    let cfg_ref = t.path().join("reference.toml");
    tiny_config(&cfg_ref, &data, &reference, ITERATIONS, INTERVAL);
    ksgn_ok(&[&"train", &"--config", &cfg_ref, &"--quiet"]);

    let run = t.path().join("interrupted");
    let cfg = t.path().join("interrupted.toml");
    tiny_config(&cfg, &data, &run, ITERATIONS, INTERVAL);
    let mut child = spawn(&[&"train", &"--config", &cfg]);
    let lines = |run: &Path| std::fs::read_to_string(run.join("train.jsonl")).map_or(0, |t| t.lines().count());
    let start = Instant::now();
    // A few iterations in (the log's lines reach the disk at checkpoints or when it is dropped,
    // so wait for the first validation's checkpoint and some iterations more).
    while data_rows(&run) < 1 {
        assert!(child.try_wait().unwrap().is_none(), "finished before the interrupt");
        assert!(start.elapsed() < Duration::from_secs(120));
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: sends a signal to our own child process.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted at iteration") && stderr.contains("--resume"), "{stderr}");
    assert!(stderr.contains("[train] interrupted 40/160 (25.0 %)") && stderr.contains("it/s | ETA"), "{stderr}");
    let saved = final_state(&run);
    let at = saved["iteration"].as_u64().unwrap();
    assert!(at > 0 && at < ITERATIONS, "{saved}");
    assert_eq!(lines(&run) as u64, at + at / INTERVAL, "one train.jsonl line per iteration and validation");

    let r = ksgn(&[&"train", &"--config", &cfg, &"--quiet", &"--resume"]);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    assert_eq!(metrics(&run), metrics(&reference), "resumed metrics differ from the uninterrupted run");
    assert_eq!(final_state(&run), final_state(&reference), "final checkpoint state differs");
}

/// Output into a pipe whose reader is gone (`ksgn vocab | head -c 0`) ends ksgn by SIGPIPE, as
/// any Unix tool, without a panic message (Rust ignores SIGPIPE by default, and `println!` then
/// panics on EPIPE).
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    let mut fds = [0; 2];
    // SAFETY: pipe(2) fills both descriptors, each owned exactly once below.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read); // the reader is gone before ksgn writes
    let out = Command::new(KSGN).args(["vocab", "--setting", "o160r26"]).stdout(Stdio::from(write)).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}: {stderr}", out.status);
}
