//! `ksgn kg` end to end: the files it writes, and that the graph it saves is exactly the one
//! `ksgn_kg_build` builds (the command adds nothing to the numbers).

mod common;

use common::{ksgn, ksgn_ok};
use ksgn_kg_build::{build_external, build_stats, KgSources, KgVariant, KnowledgeGraph};
use ksgn_vocab::Setting;
use std::path::Path;

fn heatmaps(dir: &Path, stem: &str) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name().to_string_lossy().into_owned();
            n.starts_with(&format!("heatmap_{stem}_")) && n.ends_with(".png")
        })
        .count()
}

#[test]
fn external_and_internal_graphs_are_the_library_graphs() {
    if !ksgn_kg_build::wordnet::default_dir().join("data.noun").exists() {
        ksgn_plumbing::setup_missing("external_and_internal_graphs_are_the_library_graphs", "the WordNet database");
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("kg");
    ksgn_ok(&[&"kg", &"--setting", &"o27r7", &"--out", &out, &"--npy", &"--quiet"]);
    let (built, _, _) = build_external(Setting::O27R7, &KgSources::default()).unwrap();
    let saved = KnowledgeGraph::load(&out.join("o27r7-external.safetensors")).unwrap();
    assert_eq!(saved, built);
    for f in ["report_o27r7_external.md", "manifest_o27r7_external.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_eq!(heatmaps(&out, "o27r7_external"), 9, "one heatmap per adjacency type");
    let npy = out.join("o27r7-external-npy");
    assert_eq!(std::fs::read_dir(&npy).unwrap().count(), 7, "6 tensors and kg_meta.json");
    assert_eq!(&std::fs::read(npy.join("obj_obj.npy")).unwrap()[..6], b"\x93NUMPY");

    ksgn_ok(&[&"kg", &"--setting", &"o27r7", &"--variant", &"internal", &"--out", &out, &"--quiet"]);
    let internal = KnowledgeGraph::load(&out.join("o27r7-internal.safetensors")).unwrap();
    assert_eq!(internal, KnowledgeGraph::internal(Setting::O27R7, &built).unwrap());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest_o27r7_internal.json")).unwrap()).unwrap();
    let sources = manifest["sources"].as_array().unwrap();
    assert!(!sources.is_empty() && sources.iter().all(|s| s["source"] == "glove"), "{sources:?}");
}

#[test]
fn stats_graph_is_the_library_graph_and_needs_its_annotations() {
    let t = tempfile::tempdir().unwrap();
    let rel = t.path().join("relationships_train.json");
    std::fs::write(
        &rel,
        r#"{"scans": [{"scan": "s1", "split": 0, "objects": {"1": "floor", "2": "chair", "3": "table"},
            "relationships": [[2, 1, 15, "standing on"], [3, 1, 15, "standing on"], [2, 3, 6, "close by"]]}]}"#,
    )
    .unwrap();
    // Its split list: the one scan is a training scan.
    std::fs::write(t.path().join("train_scans.txt"), "s1\n").unwrap();
    std::fs::create_dir_all(t.path().join("s1")).unwrap();
    let out = t.path().join("kg");
    ksgn_ok(&[&"kg", &"--variant", &"stats", &"--stats-relationships", &rel, &"--out", &out, &"--quiet"]);
    let saved = KnowledgeGraph::load(&out.join("o160r26-stats.safetensors")).unwrap();
    assert_eq!(saved.variant, KgVariant::Stats);
    assert_eq!(saved, build_stats(Setting::O160R26, &rel).unwrap());
    assert_eq!(heatmaps(&out, "o160r26_stats"), 9);

    let bare = t.path().join("bare");
    let r = ksgn(&[&"kg", &"--variant", &"stats", &"--out", &bare, &"--quiet"]);
    assert_ne!(r.code, Some(0), "{}", r.describe());
    assert!(r.stderr.contains("--stats-relationships"), "{}", r.describe());
    assert!(!bare.exists(), "nothing written without annotations");
}
