//! Building the knowledge graph of a setting: the external graph (the paper's Table I), the
//! internal all-zero graph ([`KnowledgeGraph::internal`], in `io`) and the dataset-statistics
//! graph. This module only assembles; each part lives in its own module:
//!
//! * where the sources come from and their records: [`crate::sources`];
//! * one block per knowledge source: [`crate::blocks`] (Visual Genome, ConceptNet with its
//!   WordNet fallback, WordNet Wu-Palmer, the hand-made predicate categories);
//! * the GloVe node features: [`crate::embedding`];
//! * what each source covers: [`crate::coverage`]; the 3DSSG counts of the stats variant:
//!   [`crate::stats`].

use crate::blocks::conceptnet::related_to;
use crate::blocks::predicate_category::category_matrix;
use crate::blocks::visual_genome::{vg_blocks, VgBlocks};
use crate::blocks::wordnet::wu_palmer_matrix;
use crate::coverage::CoverageReport;
use crate::embedding::{embed_nodes, load_glove, wanted_tokens, NodeFeatures};
use crate::error::Result;
use crate::graph::{EdgeSource, EdgeType, KgVariant, KnowledgeGraph, Matrix3};
use crate::mapping;
use crate::sources::KgSources;
use crate::sources::{file_record, load_wordnet, KgManifest};
use crate::stats::TripletCounts;
use ksgn_vocab::Setting;
use std::path::Path;

/// Names of the setting's nodes: the classes and the KG predicate nodes (`none` first).
pub(crate) fn node_names(setting: Setting) -> (Vec<String>, Vec<&'static str>) {
    let l = setting.labels();
    (l.classes.clone(), l.kg_predicate_names())
}

/// Edge types of the external (and internal) graph, in stacking order.
pub fn external_edge_types() -> [Vec<EdgeType>; 4] {
    use EdgeSource::*;
    let et = EdgeType::new;
    [
        vec![
            et("vg_subject_object", VisualGenome),
            et("vg_object_subject", VisualGenome),
            et("conceptnet_related_to", ConceptNet),
        ],
        vec![et("vg_subject_of", VisualGenome), et("vg_object_of", VisualGenome)],
        vec![et("vg_predicate_has_subject", VisualGenome), et("vg_predicate_has_object", VisualGenome)],
        vec![et("category", Manual), et("wordnet_wup", WordNet)],
    ]
}

/// The paper's external knowledge graph of `setting` (Table I): VG statistics, ConceptNet
/// RelatedTo (+ WordNet fallback), the category matrix and WordNet Wu-Palmer; GloVe features.
pub fn build_external(setting: Setting, sources: &KgSources) -> Result<(KnowledgeGraph, KgManifest, CoverageReport)> {
    let classes = mapping::classes_of(setting)?;
    let (class_names, preds) = node_names(setting);
    let (glove, glove_rec) = load_glove(sources, &wanted_tokens(&class_names, &preds))?;
    let (wn, wn_rec) = load_wordnet(sources)?;
    let features = embed_nodes(&glove, &class_names, &preds);
    let mut cov =
        CoverageReport::of_names(&classes, &preds, &features.missing_class_tokens, &features.missing_pred_tokens);
    let (vg, mut records) = vg_blocks(sources, &classes, &preds, &wn, &mut cov)?;
    let (related, cn_rec) = related_to(sources, &classes, &wn, &mut cov)?;
    records.push(cn_rec);
    records.push(wn_rec);
    records.push(glove_rec);
    let kg = assemble_external(setting, vg, &related, &wu_palmer_matrix(&wn, &preds)?, features, glove.dim)?;
    let manifest = kg.manifest(records);
    Ok((kg, manifest, cov))
}

/// An external-variant graph from its blocks, stacked in [`external_edge_types`] order: VG's two
/// class–class layers and its class–predicate blocks, `related` (ConceptNet RelatedTo), the
/// category matrix and `wup` (WordNet Wu-Palmer); validated. The one place that layout is
/// written, for the paper's graph and the knowledge probe's.
pub(crate) fn assemble_external(
    setting: Setting,
    vg: VgBlocks,
    related: &Matrix3,
    wup: &Matrix3,
    features: NodeFeatures,
    embedding_dim: usize,
) -> Result<KnowledgeGraph> {
    let (_, preds) = node_names(setting);
    let [oot, opt, pot, ppt] = external_edge_types();
    let blocks = [
        (Matrix3::stacked(&[&vg.obj_obj.layer(0), &vg.obj_obj.layer(1), related]), oot),
        (vg.obj_pred, opt),
        (vg.pred_obj, pot),
        (Matrix3::stacked(&[&category_matrix(&preds), wup]), ppt),
    ];
    let kg = KnowledgeGraph::new(setting, KgVariant::External, blocks, [features.obj, features.pred], embedding_dim);
    kg.validate()?;
    Ok(kg)
}

/// The dataset-statistics variant from 3DSSG training annotations (`relationships*.json` with
/// per-scan `objects`): the same normalisations as VG; `obj_obj[2]` = symmetric same-pair
/// co-occurrence, `pred_pred[1]` = predicate co-annotation on one pair (both scaled to max 1).
/// Repeated triplets of overlapping sub-graphs of one scan are counted once.
pub fn build_stats(setting: Setting, relationships_json: &Path) -> Result<KnowledgeGraph> {
    build_stats_with(setting, relationships_json, None, &KgSources::default()).map(|(kg, _)| kg)
}

/// [`build_stats`] from the scans in `scans` only (`None`: all; a study passes its training
/// split), with explicit GloVe sources; also returns the manifest.
pub fn build_stats_with(
    setting: Setting,
    relationships_json: &Path,
    scans: Option<&std::collections::HashSet<String>>,
    sources: &KgSources,
) -> Result<(KnowledgeGraph, KgManifest)> {
    let (class_names, preds) = node_names(setting);
    let (counts, n_scans) = TripletCounts::of_3dssg(setting, relationships_json, scans)?;
    let (glove, glove_rec) = load_glove(sources, &wanted_tokens(&class_names, &preds))?;
    let features = embed_nodes(&glove, &class_names, &preds);
    use EdgeSource::DatasetStatistics as D;
    let et = EdgeType::new;
    let oo = counts.obj_obj();
    let blocks = [
        (
            Matrix3::stacked(&[&oo.layer(0), &oo.layer(1), &counts.cooccurrence()]),
            vec![et("stats_subject_object", D), et("stats_object_subject", D), et("stats_cooccurrence", D)],
        ),
        (counts.obj_pred(), vec![et("stats_subject_of", D), et("stats_object_of", D)]),
        (counts.pred_obj(), vec![et("stats_predicate_has_subject", D), et("stats_predicate_has_object", D)]),
        (
            Matrix3::stacked(&[&category_matrix(&preds), &counts.predicate_cooccurrence()]),
            vec![et("category", EdgeSource::Manual), et("stats_predicate_cooccurrence", D)],
        ),
    ];
    let kg = KnowledgeGraph::new(setting, KgVariant::Stats, blocks, [features.obj, features.pred], glove.dim);
    kg.validate()?;
    // What was counted, as it was: the training scans of a split list, or the whole file.
    let what = match scans {
        Some(train) => format!("3DSSG relationships, training split only ({} scans listed)", train.len()),
        None => "3DSSG relationships, every scan of the file".to_string(),
    };
    let rec = file_record(
        "3dssg",
        "file",
        relationships_json,
        &what,
        &format!("{n_scans} sub-graphs, {} distinct triplets", counts.triplets),
    )?;
    let manifest = kg.manifest(vec![rec, glove_rec]);
    Ok((kg, manifest))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::KgError;
    use crate::report::{self, is_symmetric, write_report};
    use crate::wordnet;

    fn wordnet_present() -> bool {
        let ok = wordnet::default_dir().join("data.noun").exists();
        if !ok {
            ksgn_plumbing::setup_missing("build test", &format!("WordNet at {}", wordnet::default_dir().display()));
        }
        ok
    }

    /// Shapes, value range, the symmetric types and the category matrix of a built graph.
    fn check_graph(kg: &KnowledgeGraph, c: usize, p: usize) {
        kg.validate().unwrap();
        assert_eq!(kg.obj_obj.shape(), [3, c, c]);
        assert_eq!(kg.obj_pred.shape(), [2, c, p]);
        assert_eq!(kg.pred_obj.shape(), [2, p, c]);
        assert_eq!(kg.pred_pred.shape(), [2, p, p]);
        assert_eq!(kg.obj_embedding.len(), c * kg.embedding_dim);
        assert_eq!(kg.pred_embedding.len(), p * kg.embedding_dim);
        assert!(kg.pred_embedding[..kg.embedding_dim].iter().all(|x| *x == 0.0), "none has a zero feature row");
        for (_, m, _) in kg.blocks() {
            assert!(m.data.iter().all(|x| (0.0..=1.0).contains(x)));
        }
        // `none` never takes part in any edge.
        for t in 0..2 {
            assert!((0..c).all(|e| kg.obj_pred.get(t, e, 0) == 0.0 && kg.pred_obj.get(t, 0, e) == 0.0));
            assert!((0..p).all(|q| kg.pred_pred.get(t, 0, q) == 0.0 && kg.pred_pred.get(t, q, 0) == 0.0));
        }
        let preds = kg.setting.labels().kg_predicate_names();
        assert_eq!(kg.pred_pred_types[0].name, "category");
        assert_eq!(kg.pred_pred.layer(0), category_matrix(&preds));
        assert!(is_symmetric(&kg.pred_pred, 0));
    }

    #[test]
    fn default_external_graphs_of_both_settings() {
        if !wordnet_present() {
            return;
        }
        for (setting, c, p) in [(Setting::O160R26, 160, 27), (Setting::O27R7, 27, 8)] {
            let (kg, manifest, cov) = build_external(setting, &KgSources::default()).unwrap();
            check_graph(&kg, c, p);
            assert_eq!(kg.variant, KgVariant::External);
            assert!(is_symmetric(&kg.obj_obj, 2), "ConceptNet RelatedTo is symmetric");
            // Wu-Palmer is stored as NLTK computes it, wup(sender, receiver). NLTK's value is
            // symmetric except where the virtual root ties with a real verb root and the
            // "prefer self" rule applies: attach.v.01 (whose hypernym is the root connect.v.01).
            let (wn, _) = load_wordnet(&KgSources::default()).unwrap();
            let preds = setting.labels().kg_predicate_names();
            let mut asym = Vec::new();
            let dense = crate::blocks::wordnet::wu_palmer_dense(&wn, &preds).unwrap();
            let k = crate::blocks::wordnet::WUP_TOP_K;
            for a in 1..p {
                let kept = (1..p).filter(|&b| kg.pred_pred.get(1, a, b) > 0.0).count();
                assert!(kept >= k.min(p - 2), "{}: {kept} Wu-Palmer neighbours", preds[a]);
                for b in 1..p {
                    let (sa, sb) = (
                        wn.synset(&mapping::predicate_mapping(preds[a]).unwrap().wordnet).unwrap(),
                        wn.synset(&mapping::predicate_mapping(preds[b]).unwrap().wordnet).unwrap(),
                    );
                    let want = if a == b { 0.0 } else { wn.wup_similarity(sa, sb).unwrap() as f32 };
                    assert_eq!(dense.get(0, a, b), want);
                    let stored = kg.pred_pred.get(1, a, b);
                    assert!(stored == want || stored == 0.0, "{} {}: {stored} vs {want}", preds[a], preds[b]);
                    if dense.get(0, a, b) != dense.get(0, b, a) {
                        asym.push((preds[a], preds[b]));
                    }
                }
            }
            let allowed = ["attached to", "connected to"];
            assert!(asym.iter().all(|(a, b)| allowed.contains(a) && allowed.contains(b)), "{asym:?}");
            assert!((0..c).all(|i| kg.obj_obj.get(2, i, i) == 0.0), "RelatedTo has a zero diagonal");
            // Every type carries data in the default build.
            for (name, m, _) in kg.blocks() {
                for t in 0..m.k {
                    assert!(report::density(m, t) > 0.0, "{setting} {name}[{t}] is empty");
                }
            }
            let src: Vec<(&str, &str)> =
                manifest.sources.iter().map(|s| (s.source.as_str(), s.kind.as_str())).collect();
            assert!(
                src.contains(&("visual_genome", "embedded")) && src.contains(&("conceptnet", "embedded")),
                "{src:?}"
            );
            assert_eq!(cov.classes.len(), c);
            assert!(cov.wordnet_fallback_edges > 0);
            if setting == Setting::O160R26 {
                let l = setting.labels();
                let id = |n: &str| l.classes.iter().position(|x| x == n).unwrap();
                // GB-Net's real statistics survive the mapping: pillow is an object of bed-like subjects.
                assert!(
                    kg.obj_obj.get(0, id("bed"), id("pillow")) > 0.0
                        || kg.obj_obj.get(1, id("pillow"), id("bed")) > 0.0
                );
                let p = l.kg_predicate_names();
                let wup = dense.get(
                    0,
                    p.iter().position(|x| *x == "standing on").unwrap(),
                    p.iter().position(|x| *x == "lying on").unwrap(),
                );
                assert!((wup - 0.333333).abs() < 1e-5, "stand.v.01–lie.v.02 = {wup}");
            }
        }
    }

    #[test]
    fn wordnet_fallback_can_be_left_out() {
        if !wordnet_present() {
            return;
        }
        let edges = |kg: &KnowledgeGraph| {
            (0..kg.obj_obj.rows * kg.obj_obj.cols)
                .filter(|&i| kg.obj_obj.data[2 * kg.obj_obj.rows * kg.obj_obj.cols + i] > 0.0)
                .count()
        };
        let (with, _, cov) = build_external(Setting::O160R26, &KgSources::default()).unwrap();
        let sources = KgSources { no_wordnet_fallback: true, ..Default::default() };
        let (without, _, cov_without) = build_external(Setting::O160R26, &sources).unwrap();
        assert_eq!(cov_without.wordnet_fallback_edges, 0);
        assert_eq!(cov_without.conceptnet_related_to_edges, cov.conceptnet_related_to_edges);
        assert_eq!(edges(&with) - edges(&without), 2 * cov.wordnet_fallback_edges, "both directions of each pair");
        assert_eq!(with.obj_obj.layer(0), without.obj_obj.layer(0), "VG is untouched");
    }

    #[test]
    fn save_load_npy_internal_and_report() {
        if !wordnet_present() {
            return;
        }
        let (kg, manifest, cov) = build_external(Setting::O27R7, &KgSources::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("kg.safetensors");
        kg.save(&p).unwrap();
        let first = std::fs::read(&p).unwrap();
        kg.save(&p).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), first, "the same graph gives the same bytes");
        assert_eq!(KnowledgeGraph::load(&p).unwrap(), kg);
        let internal = KnowledgeGraph::internal(Setting::O27R7, &kg).unwrap();
        check_graph_shapes_only(&internal, &kg);
        internal.save(&p).unwrap();
        assert_eq!(KnowledgeGraph::load(&p).unwrap().variant, KgVariant::Internal);
        assert!(KnowledgeGraph::internal(Setting::O160R26, &kg).is_err());
        let files = kg.export_npy(dir.path()).unwrap();
        assert_eq!(files.len(), 7);
        let npy = std::fs::read(dir.path().join("obj_obj.npy")).unwrap();
        assert_eq!(&npy[..6], b"\x93NUMPY");
        assert_eq!(npy.len() % 64, (128 + 4 * 3 * 27 * 27) % 64);
        let written = write_report(&kg, &manifest, &cov, dir.path()).unwrap();
        let md = std::fs::read_to_string(written.iter().find(|p| p.extension().unwrap() == "md").unwrap()).unwrap();
        assert!(md.contains("| obj_obj | 2 | conceptnet_related_to |"), "{md}");
        assert_eq!(written.iter().filter(|p| p.extension().unwrap() == "png").count(), 9);
        // The internal graph's zeros are not drawn: nine blank pictures said nothing.
        let internal_dir = dir.path().join("internal");
        let written = write_report(&internal, &manifest, &cov, &internal_dir).unwrap();
        assert_eq!(written.iter().filter(|p| p.extension().unwrap() == "png").count(), 0, "{written:?}");
        let md = std::fs::read_to_string(written.iter().find(|p| p.extension().unwrap() == "md").unwrap()).unwrap();
        assert!(md.contains("learned in training; drawn by the evaluation of a KSGN internal run"), "{md}");
        // A learned graph's signed weights are drawn, one picture per type.
        let mut learned = internal.clone();
        learned.obj_obj.data.iter_mut().enumerate().for_each(|(i, w)| *w = if i % 2 == 0 { 0.2 } else { -0.1 });
        let pictures = crate::report::write_heatmaps(&learned, &internal_dir, "learned", "learned weight").unwrap();
        assert_eq!(pictures.len(), 9);
        assert!(pictures.iter().all(|p| p.is_file()));
        // A corrupt file is a clear error, not a panic.
        std::fs::write(&p, b"not a safetensors file").unwrap();
        assert!(KnowledgeGraph::load(&p).unwrap_err().to_string().contains("kg.safetensors"));
    }

    fn check_graph_shapes_only(internal: &KnowledgeGraph, kg: &KnowledgeGraph) {
        for ((_, a, ta), (_, b, tb)) in internal.blocks().into_iter().zip(kg.blocks()) {
            assert_eq!(a.shape(), b.shape());
            assert_eq!(ta, tb);
            assert!(a.data.iter().all(|x| *x == 0.0));
        }
        assert_eq!(internal.obj_embedding, kg.obj_embedding);
    }

    #[test]
    fn raw_dumps_vg_and_conceptnet() {
        if !wordnet_present() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        // VG v1.2/v1.4 records in the real format with indoor names.
        let rec = |id: u64, s: &str, p: &str, o: &str| {
            format!(
                r#"{{"predicate": "{p}", "object": {{"h": 290, "object_id": {}, "merged_object_ids": [5046], "synsets": [], "w": 722, "y": 308, "x": 78, "names": ["{o}"]}}, "relationship_id": {id}, "synsets": ["along.r.01"], "subject": {{"name": "{s}", "h": 192, "synsets": [], "object_id": {}, "w": 274, "y": 338, "x": 119}}}}"#,
                id * 10,
                id * 10 + 1
            )
        };
        let text = format!(
            "[{{\"relationships\": [{}, {}, {}, {}, {}], \"image_id\": 1}}]",
            rec(1, "pillow", "ON", "bed"),
            rec(1, "pillow", "ON", "bed"), // duplicate annotation: counted once
            rec(2, "lamps", "on", "table"),
            rec(3, "giraffe", "ON", "tree"),
            rec(4, "chair", "near", "table") // "close by" is not an O27R7 predicate
        );
        let vgp = dir.path().join("relationships.json");
        std::fs::write(&vgp, text).unwrap();
        let cn = "/a/[/r/RelatedTo/,/c/en/pillow/n/,/c/en/bed/]\t/r/RelatedTo\t/c/en/pillow/n\t/c/en/bed\t{\"weight\": 1.0}\nbroken\n";
        let cnp = dir.path().join("cn.csv.gz");
        std::fs::write(&cnp, crate::conceptnet::tests::gz(cn)).unwrap();
        let sources = KgSources { vg_relationships: Some(vgp), conceptnet: Some(cnp), ..Default::default() };
        let (kg, manifest, cov) = build_external(Setting::O27R7, &sources).unwrap();
        check_graph(&kg, 27, 8);
        let l = Setting::O27R7.labels();
        let id = |n: &str| l.classes.iter().position(|x| x == n).unwrap();
        let sup = l.kg_predicate_names().iter().position(|x| *x == "supported by").unwrap();
        assert_eq!(kg.obj_obj.get(0, id("pillow"), id("bed")), 1.0);
        assert_eq!(kg.obj_obj.get(0, id("lamp"), id("table")), 1.0, "plural resolved by morphy");
        assert_eq!(kg.obj_pred.get(0, id("pillow"), sup), 0.5);
        assert_eq!(kg.obj_obj.get(2, id("pillow"), id("bed")), 1.0);
        assert_eq!(kg.obj_obj.get(2, id("bed"), id("pillow")), 1.0);
        assert_eq!(cov.vg_relationships, 5);
        assert!(cov.unmapped_vg_predicates.iter().any(|(n, _)| n == "near"));
        assert_eq!(cov.vg_relationships_mapped, 2);
        assert!(cov.unmapped_vg_names.iter().any(|(n, _)| n == "giraffe"));
        assert_eq!(cov.conceptnet.as_ref().unwrap().dirty, 1);
        assert!(manifest
            .sources
            .iter()
            .any(|s| s.source == "visual_genome" && s.kind == "file" && s.sha256.len() == 64));
    }

    #[test]
    fn stats_variant_from_3dssg_annotations() {
        let text = r#"{"scans": [
            {"scan": "s1", "split": 0, "objects": {"1": "floor", "2": "chair", "3": "table"},
             "relationships": [[2, 1, 15, "standing on"], [3, 1, 15, "standing on"], [2, 3, 6, "close by"], [2, 3, 2, "left"]]},
            {"scan": "s1", "split": 1, "objects": {"1": "floor", "2": "chair"},
             "relationships": [[2, 1, 15, "standing on"]]}]}"#;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("relationships_train.json");
        std::fs::write(&p, text).unwrap();
        let kg = build_stats(Setting::O160R26, &p).unwrap();
        check_graph(&kg, 160, 27);
        assert_eq!(kg.variant, KgVariant::Stats);
        assert!(is_symmetric(&kg.obj_obj, 2) && is_symmetric(&kg.pred_pred, 1));
        let l = Setting::O160R26.labels();
        let id = |n: &str| l.classes.iter().position(|x| x == n).unwrap();
        // floor receives "standing on" from chair and table once each (the repeat in split 1 is dropped)
        assert_eq!(kg.obj_obj.get(0, id("chair"), id("floor")), 0.5);
        assert_eq!(kg.obj_pred.get(0, id("chair"), 15), 0.5);
        assert_eq!(kg.pred_obj.get(0, 15, id("chair")), 1.0);
        assert_eq!(kg.pred_pred.get(1, 6, 2), 1.0, "close by and left annotated on one pair");
        assert!(build_stats(Setting::O160R26, &dir.path().join("absent.json")).is_err());
        std::fs::write(&p, "{\"scans\": [").unwrap();
        assert!(matches!(build_stats(Setting::O160R26, &p).unwrap_err(), KgError::Json { .. }));
    }

    #[test]
    #[ignore = "needs ../shared/data (3DSSG relationships_train.json)"]
    fn shared_data_stats_variant_on_real_3dssg_training_graphs() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/3dssg/relationships_train.json");
        let kg = build_stats(Setting::O27R7, &p).unwrap();
        check_graph(&kg, 27, 8);
        let l = Setting::O27R7.labels();
        let floor = l.classes.iter().position(|x| x == "floor").unwrap();
        let standing = l.kg_predicate_names().iter().position(|x| *x == "standing on").unwrap();
        assert!(kg.pred_obj.get(1, standing, floor) > 0.0, "things stand on the floor in 3DSSG");
    }
}
