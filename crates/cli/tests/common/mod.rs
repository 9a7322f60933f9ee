//! Helpers shared by the integration tests of the `ksgn` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const KSGN: &str = env!("CARGO_BIN_EXE_ksgn");

/// `tests/bad-inputs/<rel>` at the repository root.
pub fn corpus(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad-inputs").join(rel)
}

pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    pub fn describe(&self) -> String {
        format!("exit {:?}\n--- stdout\n{}\n--- stderr\n{}", self.code, self.stdout, self.stderr)
    }
}

pub fn ksgn(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Run {
    output_of(&mut ksgn_command(args))
}

/// The command `ksgn <args>` (without a backtrace on panic), for a test to add to.
pub fn ksgn_command(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Command {
    let mut c = Command::new(KSGN);
    for a in args {
        c.arg(a.as_ref());
    }
    c.env("RUST_BACKTRACE", "0");
    c
}

/// Runs `c` to the end, capturing its output.
pub fn output_of(c: &mut Command) -> Run {
    let Output { status, stdout, stderr } = c.output().expect("spawn ksgn");
    Run {
        code: status.code(),
        stdout: String::from_utf8_lossy(&stdout).into_owned(),
        stderr: String::from_utf8_lossy(&stderr).into_owned(),
    }
}

/// `ksgn predict --checkpoint <run> --scan <scan> --out <out> --quiet --dot-binary never <extra…>`.
pub fn predict(run: &Path, scan: &Path, out: &Path, extra: &[&str]) -> Run {
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![
        &"predict",
        &"--checkpoint",
        &run,
        &"--scan",
        &scan,
        &"--out",
        &out,
        &"--quiet",
        &"--dot-binary",
        &"never",
    ];
    args.extend(extra.iter().map(|a| a as &dyn AsRef<std::ffi::OsStr>));
    ksgn(&args)
}

/// Runs `ksgn` and panics with its output unless it exits 0.
pub fn ksgn_ok(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Run {
    let r = ksgn(args);
    assert_eq!(
        r.code,
        Some(0),
        "ksgn {:?} failed:\n{}",
        args.iter().map(|a| a.as_ref().to_owned()).collect::<Vec<_>>(),
        r.describe()
    );
    r
}

/// True if `s` carries a position: `line N`, `byte offset N`, `file:N` / `file:N:M`, `record N`,
/// a json array index `name[N]` or an object / scan id.
pub fn has_position(s: &str) -> bool {
    let b = s.as_bytes();
    let digit_after = |i: usize| b.get(i).is_some_and(|c| c.is_ascii_digit());
    for pat in ["line ", "byte offset ", "byte ", "offset ", "record ", "object ", "objectId ", "id ", "lines "] {
        let mut from = 0;
        while let Some(i) = s[from..].find(pat) {
            if digit_after(from + i + pat.len()) {
                return true;
            }
            from += i + pat.len();
        }
    }
    // `name.ext:12` (json line:column, text line), `scans[3]` (json array index)
    (0..b.len()).any(|i| b[i] == b':' && i > 0 && b[i - 1].is_ascii_alphanumeric() && digit_after(i + 1))
        || (0..b.len()).any(|i| b[i] == b'[' && i > 0 && b[i - 1].is_ascii_alphabetic() && digit_after(i + 1))
}

/// Every file under `dir` (recursively), relative; empty if `dir` does not exist.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap_or(&p).to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// Copies the folder `from` (recursively) to `to`.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// The two-object scan the corpus cases break one thing of: 12 vertices of `floor` (id 1) at
/// z = 0 and 12 of `chair` (id 2) at z = 0.3 (a candidate pair under the 0.5 m rule).
pub fn good_ply() -> String {
    let mut s = String::from(
        "ply\nformat ascii 1.0\nelement vertex 24\nproperty float x\nproperty float y\nproperty float z\nproperty ushort objectId\nend_header\n",
    );
    for (z, id) in [(0.0, 1), (0.3, 2)] {
        for i in 0..12 {
            s.push_str(&format!("{} {} {z} {id}\n", 0.1 * (i % 4) as f32, 0.1 * (i / 4) as f32));
        }
    }
    s
}

pub const GOOD_SEMSEG: &str = r#"{"scan_id": "scan0", "segGroups": [{"id": 0, "objectId": 1, "label": "floor", "segments": []}, {"id": 1, "objectId": 2, "label": "chair", "segments": []}]}"#;
pub const GOOD_RELATIONSHIPS: &str = r#"{"scans": [{"scan": "scan0", "relationships": [[2, 1, 1, "supported by"]]}]}"#;

/// A one-scan dataset root (`train_scans.txt` lists `scan0`); `ply`, `semseg` and
/// `relationships` replace the good files when given.
pub fn one_scan_dataset(root: &Path, ply: Option<&Path>, semseg: Option<&Path>, relationships: Option<&Path>) {
    let scan = root.join("scan0");
    std::fs::create_dir_all(&scan).unwrap();
    std::fs::write(root.join("train_scans.txt"), "scan0\n").unwrap();
    let put = |dst: PathBuf, src: Option<&Path>, good: &str| match src {
        Some(p) => {
            std::fs::copy(p, &dst).unwrap_or_else(|e| panic!("copy {}: {e}", p.display()));
        }
        None => std::fs::write(&dst, good).unwrap(),
    };
    put(scan.join("labels.instances.annotated.v2.ply"), ply, &good_ply());
    put(scan.join("semseg.v2.json"), semseg, GOOD_SEMSEG);
    put(root.join("relationships.json"), relationships, GOOD_RELATIONSHIPS);
}

/// Asserts the outcome of a rejected bad input: non-zero exit that is not a panic (101), no
/// "panicked at", and a message naming `file_name` and a position.
pub fn assert_rejected(case: &str, r: &Run, file_name: &str) -> Result<(), String> {
    assert_rejected_at(case, r, file_name, true)
}

/// As [`assert_rejected`]; `need_position` is false for whole-file problems (a missing file, a
/// pointer to a missing folder, weights of another model) where no position exists.
pub fn assert_rejected_at(case: &str, r: &Run, file_name: &str, need_position: bool) -> Result<(), String> {
    let mut why = Vec::new();
    if r.code == Some(0) {
        why.push("exit code 0 (accepted)".to_string());
    }
    if r.code == Some(101) || r.stderr.contains("panicked at") {
        why.push("panicked".to_string());
    }
    if r.code.is_none() {
        why.push("killed by a signal (abort / stack overflow?)".to_string());
    }
    let msg = format!("{}{}", r.stderr, r.stdout);
    if !msg.contains(file_name) {
        why.push(format!("message does not name the file '{file_name}'"));
    }
    if need_position && !has_position(&msg) {
        why.push("message has no position (line / byte offset / record / id)".to_string());
    }
    if why.is_empty() {
        Ok(())
    } else {
        Err(format!("{case}: {}\n{}", why.join("; "), r.describe()))
    }
}

/// Synthesises a tiny dataset (`ksgn synth --preset small --scans N`).
pub fn synth_dataset(out: &Path, scans: usize, seed: u64) {
    ksgn_ok(&[
        &"synth",
        &"--out",
        &out,
        &"--preset",
        &"small",
        &"--scans",
        &scans.to_string(),
        &"--seed",
        &seed.to_string(),
        &"--quiet",
    ]);
}

/// Writes a small SGPN training config of O160R26 (quick preset, `iterations`, validation every
/// `interval`) to `path`.
pub fn tiny_config(path: &Path, data: &Path, out: &Path, iterations: u64, interval: u64) {
    tiny_config_of(ksgn_model::ModelKind::Sgpn, ksgn_vocab::Setting::O160R26, path, data, out, iterations, interval);
}

/// [`tiny_config`] of another model and setting.
pub fn tiny_config_of(
    model: ksgn_model::ModelKind,
    setting: ksgn_vocab::Setting,
    path: &Path,
    data: &Path,
    out: &Path,
    iterations: u64,
    interval: u64,
) {
    let mut cfg = ksgn_run::TrainConfig::preset(ksgn_run::Preset::Quick, model, None, setting);
    cfg.data = data.to_path_buf();
    cfg.out = out.to_path_buf();
    cfg.threads = 1;
    cfg.optim.iterations = iterations;
    cfg.validation.interval = interval;
    cfg.prep.points_per_object = 32;
    cfg.prep.points_per_union = 32;
    cfg.save(path).expect("write config");
}
