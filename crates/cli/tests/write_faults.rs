//! Writes that fail midway: under a file-size limit (`ulimit -f`, RLIMIT_FSIZE) a results,
//! checkpoint or cache write of `ksgn` must fail with a message naming the file, exit non-zero
//! (not die of SIGXFSZ) and leave the previous file intact and usable.
//!
//!
//! A full small filesystem (ENOSPC instead of EFBIG) is tested on a 16 MiB tmpfs filled to the
//! last byte; mounting one needs root (as on this project's machines and CI), so that test says
//! so and skips where `mount` is refused.

mod common;
use common::*;
use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `c` with every file it writes limited to `bytes` (RLIMIT_FSIZE).
fn limited(c: &mut Command, bytes: u64) -> Run {
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        c.pre_exec(move || {
            let limit = libc::rlimit { rlim_cur: bytes as libc::rlim_t, rlim_max: bytes as libc::rlim_t };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    output_of(c)
}

/// What a failed write must not change: the names in `dir` (temporaries included) and every
/// file under it with its bytes.
fn snapshot(dir: &Path) -> (Vec<String>, Vec<(PathBuf, Vec<u8>)>) {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    (names, files_under(dir).into_iter().map(|f| (f.clone(), std::fs::read(dir.join(&f)).unwrap())).collect())
}

/// The failure of a write past the limit: a non-zero exit that is neither a signal nor a panic,
/// and a message with the OS error and `names` (part of the file's path).
fn assert_write_refused(r: &Run, names: &str) {
    assert!(r.code.is_some_and(|c| c != 0 && c != 101), "expected an error exit:\n{}", r.describe());
    assert!(r.stderr.contains("File too large") && r.stderr.contains(names), "expected {names}:\n{}", r.describe());
}

/// A trained run (SGPN, O160R26, 4 iterations, finished) on 8 synthetic scans: `(config, run)`.
fn trained_run(root: &Path) -> (PathBuf, PathBuf) {
    let data = root.join("data");
    synth_dataset(&data, 8, 21);
    let (cfg, run) = (root.join("tiny.toml"), root.join("run"));
    tiny_config(&cfg, &data, &run, 4, 4);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    (cfg, run)
}

#[test]
fn results_write_past_the_file_size_limit_fails_and_keeps_the_previous_results() {
    let t = tempfile::tempdir().unwrap();
    let (_, run) = trained_run(t.path());
    let out = t.path().join("eval");
    let args: [&dyn AsRef<OsStr>; 5] = [&"eval", &"--checkpoint", &run, &"--out", &out];
    ksgn_ok(&args);
    let before = snapshot(&out);
    // The limit lets every file but the largest be rewritten (with the same bytes): the write
    // that fails is the largest one's (the confusion matrix), before metrics.json, the mark of
    // a finished evaluation, is written.
    let (largest, size) = before.1.iter().map(|(f, b)| (f.clone(), b.len())).max_by_key(|(_, n)| *n).unwrap();
    assert!(largest.to_string_lossy().starts_with("confusion."), "{:?}", before.0);
    let r = limited(&mut ksgn_command(&args), size as u64 - 1);
    assert_write_refused(&r, &out.join(&largest).display().to_string());
    let stem = largest.file_stem().unwrap().to_string_lossy().into_owned();
    assert!(!r.stderr.contains(&format!(".{stem}.tmp")), "the message names the temporary:\n{}", r.describe());
    assert_eq!(snapshot(&out), before, "the previous results changed (or a temporary was left)");
}

#[test]
fn checkpoint_write_past_the_file_size_limit_fails_and_keeps_the_previous_checkpoint() {
    let t = tempfile::tempdir().unwrap();
    let (cfg, run) = trained_run(t.path());
    let eval = t.path().join("eval");
    ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--out", &eval]);
    let evaluated = std::fs::read(eval.join("metrics.json")).unwrap();
    let checkpoints = snapshot(&run.join("checkpoints"));
    let weights = checkpoints.1.iter().find(|(f, _)| f.ends_with("weights.safetensors")).unwrap().1.len() as u64;
    // Room for config.toml and metrics.csv, not for the weights.
    let resume: [&dyn AsRef<OsStr>; 8] =
        [&"train", &"--config", &cfg, &"--quiet", &"--resume", &"--extend", &"--iterations", &"8"];
    let r = limited(&mut ksgn_command(&resume), weights / 2);
    assert_write_refused(&r, "weights.safetensors");
    assert_eq!(
        snapshot(&run.join("checkpoints")),
        checkpoints,
        "the previous checkpoint changed (or half a new one was left)"
    );

    // Without the limit: the previous checkpoint loads (same metrics) and the run goes on.
    std::fs::remove_dir_all(&eval).unwrap();
    ksgn_ok(&[&"eval", &"--checkpoint", &run, &"--out", &eval]);
    assert_eq!(std::fs::read(eval.join("metrics.json")).unwrap(), evaluated);
    ksgn_ok(&resume);
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let iterations: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(iterations, ["4", "8"], "{csv}");
}

#[test]
fn cache_write_past_the_file_size_limit_fails_and_keeps_the_previous_cache() {
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("data");
    synth_dataset(&data, 6, 23);
    let cache = t.path().join("cache");
    let prep = |points: &str| {
        ksgn_command(&[
            &"prep",
            &"--data",
            &data,
            &"--cache",
            &cache,
            &"--points",
            &points,
            &"--threads",
            &"1",
            &"--quiet",
        ])
    };
    let r = output_of(&mut prep("32"));
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let before = snapshot(&cache);
    // Another configuration is another cache folder; its sample files do not fit in 1 KiB.
    let r = limited(&mut prep("16"), 1024);
    assert_write_refused(&r, &cache.display().to_string());
    assert_eq!(snapshot(&cache), before, "the previous cache changed (or half a new one was left)");
}

/// A small tmpfs mounted for one test, unmounted when dropped.
struct SmallFs(PathBuf);

impl SmallFs {
    /// `None` (the caller skips) where mounting is not allowed.
    fn mount(dir: &Path, bytes: u64) -> Option<SmallFs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| SmallFs(dir.to_path_buf()))
    }

    /// Writes a filler file until the filesystem has no byte left.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.0.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
        for _ in 0..4096 {
            if f.write_all(&block[..1]).is_err() {
                break;
            }
        }
    }
}

impl Drop for SmallFs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// On a full filesystem (ENOSPC), evaluating again fails naming the file it could not write and
/// leaves the previous results as they were; a resumed run that cannot write its checkpoint
/// fails the same way and its previous checkpoint still loads.
#[test]
fn writes_on_a_full_filesystem_fail_and_keep_the_previous_files() {
    let t = tempfile::tempdir().unwrap();
    let (cfg, run) = trained_run(t.path());
    let Some(fs) = SmallFs::mount(&t.path().join("small"), 16 << 20) else {
        eprintln!("SKIPPED: mounting a tmpfs is not allowed here (needs root); the file-size-limit tests cover the same write path");
        return;
    };
    let out = fs.0.join("eval");
    let eval: [&dyn AsRef<OsStr>; 5] = [&"eval", &"--checkpoint", &run, &"--out", &out];
    ksgn_ok(&eval);
    let before = snapshot(&out);
    // The run, moved onto the small filesystem, to resume there.
    let moved = fs.0.join("run");
    copy_dir(&run, &moved);
    let moved_cfg = fs.0.join("tiny.toml");
    let mut c = ksgn_run::TrainConfig::load(&cfg).unwrap();
    c.out = moved.clone();
    c.save(&moved_cfg).unwrap();
    let checkpoints = snapshot(&moved.join("checkpoints"));
    fs.fill();

    let r = ksgn(&eval);
    assert!(r.code.is_some_and(|c| c != 0 && c != 101), "expected an error exit:\n{}", r.describe());
    assert!(
        r.stderr.contains("No space left on device") && r.stderr.contains(&out.display().to_string()),
        "{}",
        r.describe()
    );
    assert_eq!(snapshot(&out), before, "the previous results changed (or a temporary was left)");

    let r = ksgn(&[&"train", &"--config", &moved_cfg, &"--quiet", &"--resume", &"--extend", &"--iterations", &"8"]);
    assert!(r.code.is_some_and(|c| c != 0 && c != 101), "expected an error exit:\n{}", r.describe());
    assert!(r.stderr.contains("No space left on device"), "{}", r.describe());
    assert_eq!(snapshot(&moved.join("checkpoints")), checkpoints, "the previous checkpoint changed");
    std::fs::remove_file(fs.0.join("filler")).unwrap();
    let again = fs.0.join("again");
    ksgn_ok(&[&"eval", &"--checkpoint", &moved, &"--out", &again]);
    assert_eq!(std::fs::read(again.join("metrics.json")).unwrap(), std::fs::read(out.join("metrics.json")).unwrap());
}
