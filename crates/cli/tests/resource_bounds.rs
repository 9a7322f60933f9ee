//! Resource bounds (ignored: minutes, and it prints figures rather than asserting them): a scan
//! of 1,000,000 points and 300 objects laid out so the 0.5 m rule gives > 5,000 directed
//! candidate edges goes through `ksgn prep` and `ksgn predict`; the peak RSS of each (from
//! `/usr/bin/time -v`) is printed for BENCHMARKS.md. Run with
//! `cargo test -p ksgn --release --test resource_bounds -- --ignored --nocapture`.

mod common;
use common::*;
use std::io::Write;
use std::path::Path;
use std::process::Command;

const POINTS: usize = 1_000_000;
const OBJECTS: usize = 300;
/// Cubes of 2 cm on a line with 5.7 cm pitch: each has 9 neighbours per side within 0.5 m
/// (closest-point distance), so 300·18 − 90 = 5,310 directed candidate edges.
const PITCH: f32 = 0.057;
const SIDE: f32 = 0.02;

/// Writes the scan (binary little-endian PLY, objectId 1..=300 with labels cycling through a few
/// 3RScan classes) into `<root>/big0/` plus split and relationships files.
fn write_big_scan(root: &Path) {
    let scan = root.join("big0");
    std::fs::create_dir_all(&scan).unwrap();
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(scan.join("labels.instances.annotated.v2.ply")).unwrap(),
    );
    write!(f, "ply\nformat binary_little_endian 1.0\nelement vertex {POINTS}\nproperty float x\nproperty float y\nproperty float z\nproperty ushort objectId\nend_header\n").unwrap();
    let per = POINTS / OBJECTS;
    let mut state: u64 = 42;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    for i in 0..POINTS {
        let obj = (i / per).min(OBJECTS - 1);
        let x = obj as f32 * PITCH + rnd() * SIDE;
        for v in [x, rnd() * SIDE, rnd() * SIDE] {
            f.write_all(&v.to_le_bytes()).unwrap();
        }
        f.write_all(&((obj + 1) as u16).to_le_bytes()).unwrap();
    }
    drop(f);
    let labels = ["chair", "table", "box", "lamp", "shelf", "pillow"];
    let groups: Vec<String> = (0..OBJECTS)
        .map(|k| {
            format!(
                r#"{{"id": {k}, "objectId": {}, "label": "{}", "segments": []}}"#,
                k + 1,
                labels[k % labels.len()]
            )
        })
        .collect();
    std::fs::write(
        scan.join("semseg.v2.json"),
        format!(
            r#"{{"scan_id": "big0", "segGroups": [{}]}}"#,
            groups.join(",")
        ),
    )
    .unwrap();
    let rels: Vec<String> = (1..OBJECTS)
        .map(|k| format!("[{}, {}, 1, \"supported by\"]", k + 1, k))
        .collect();
    std::fs::write(
        root.join("relationships.json"),
        format!(
            r#"{{"scans": [{{"scan": "big0", "relationships": [{}]}}]}}"#,
            rels.join(",")
        ),
    )
    .unwrap();
    std::fs::write(root.join("train_scans.txt"), "big0\n").unwrap();
}

/// Runs ksgn under `/usr/bin/time -v`; returns (exit code, peak RSS in MiB, wall seconds, output).
fn measured(args: &[&dyn AsRef<std::ffi::OsStr>]) -> (Option<i32>, f64, f64, String) {
    let mut c = Command::new("/usr/bin/time");
    c.arg("-v").arg(KSGN);
    for a in args {
        c.arg(a.as_ref());
    }
    let start = std::time::Instant::now();
    let out = c.output().expect("/usr/bin/time");
    let secs = start.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let kb: f64 = err
        .lines()
        .find_map(|l| l.trim().strip_prefix("Maximum resident set size (kbytes):"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(f64::NAN);
    (
        out.status.code(),
        kb / 1024.0,
        secs,
        format!("{}{err}", String::from_utf8_lossy(&out.stdout)),
    )
}

#[test]
#[ignore = "minutes; prints peak RSS for BENCHMARKS.md"]
fn big_scan_prep_and_predict_peak_rss() {
    if !Path::new("/usr/bin/time").exists() {
        eprintln!("SKIPPED resource bounds: /usr/bin/time absent");
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let data = t.path().join("big");
    write_big_scan(&data);
    let (code, rss, secs, out) = measured(&[
        &"prep",
        &"--data",
        &data,
        &"--cache",
        &t.path().join("cache"),
        &"--quiet",
    ]);
    println!("prep: {POINTS} points, {OBJECTS} objects: exit {code:?}, peak RSS {rss:.0} MiB, {secs:.1} s\n{out}");
    assert_eq!(code, Some(0), "{out}");

    // a tiny trained run to predict with
    let small = t.path().join("small");
    synth_dataset(&small, 5, 3);
    let run = t.path().join("run");
    let cfg = t.path().join("tiny.toml");
    tiny_config(&cfg, &small, &run, 4, 4);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let (code, rss, secs, out) = measured(&[
        &"predict",
        &"--checkpoint",
        &run,
        &"--scan",
        &data.join("big0"),
        &"--out",
        &t.path().join("pred"),
        &"--quiet",
        &"--dot-binary",
        &"never",
    ]);
    println!("predict: {POINTS} points, {OBJECTS} objects: exit {code:?}, peak RSS {rss:.0} MiB, {secs:.1} s\n{out}");
    assert_eq!(code, Some(0), "{out}");
}
