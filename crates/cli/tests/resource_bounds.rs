//! Resource bounds: the stress scene (300 objects on a line, 5,310 directed candidate edges;
//! `ksgn_pointcloud::fixture::line_of_cubes`) goes through `ksgn prep` and `ksgn predict`, and a
//! cap one below its edge count refuses it. The peak memory of the full 1,000,000-vertex scene is
//! measured by `ksgn bench --only resources` (BENCHMARKS.md); this test uses 200,000 vertices to
//! stay fast in a debug build.

mod common;
use common::*;
use ksgn_pointcloud::fixture::{line_of_cubes, write_one_scan_dataset};

const EDGES: &str = "5310";

#[test]
fn stress_scene_goes_through_prep_and_predict_and_caps_refuse_it() {
    let t = tempfile::tempdir().unwrap();
    let big = t.path().join("big");
    write_one_scan_dataset(&big, &line_of_cubes("stress0", 200_000, 300), 1).unwrap();
    let prep = |cache: &str, cap: &str| {
        ksgn(&[
            &"prep",
            &"--data",
            &big,
            &"--cache",
            &t.path().join(cache),
            &"--quiet",
            &"--threads",
            &"1",
            &"--max-edges",
            &cap,
        ])
    };
    let r = prep("cache", EDGES);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let r = prep("cache-capped", "5309");
    assert!(
        r.code == Some(2) && r.stderr.contains("5310 directed candidate edges exceed the cap of 5309"),
        "{}",
        r.describe()
    );

    let small = t.path().join("small");
    synth_dataset(&small, 6, 3);
    let run = t.path().join("run");
    let cfg = t.path().join("tiny.toml");
    tiny_config(&cfg, &small, &run, 4, 4);
    ksgn_ok(&[&"train", &"--config", &cfg, &"--quiet"]);
    let scan = big.join("stress0");
    let capped = |out: &str, cap: &str| predict(&run, &scan, &t.path().join(out), &["--max-edges", cap]);
    let r = capped("pred", EDGES);
    assert_eq!(r.code, Some(0), "{}", r.describe());
    let graph: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t.path().join("pred/scene_graph.json")).unwrap()).unwrap();
    assert_eq!(graph["objects"].as_array().unwrap().len(), 300);
    let r = capped("pred-capped", "5309");
    assert!(r.code == Some(2) && r.stderr.contains("5310 directed candidate edges"), "{}", r.describe());
    assert!(files_under(&t.path().join("pred-capped")).is_empty(), "a refused prediction wrote files");
}
