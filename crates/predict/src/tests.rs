//! End-to-end tests on small synthetic scans with randomly initialised tiny models (no
//! training): schema, vocabulary, well-formed outputs, online = one-shot, bad input.

use crate::error::PredictError;
use crate::infer::{predict_prepared, run_model, PredictConfig};
use crate::input::{read_scan, scan_id_of};
use crate::online::{list_frames, run_online};
use crate::output::write_outputs;
use crate::pipeline::one_shot_builder;
use crate::ply_io::{class_color, colored_ply_points};
use crate::render::{check_xml, parse_dot, DotBinary, DotStatement, SvgRenderer};
use crate::schema::validate_scene_graph;
use ksgn_model::{build_model, KgMode, ModelConfig, ModelKind, SceneGraphModel};
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::ply::PlyFormat;
use ksgn_pointcloud::prep::{GroundTruth, PreparedScan, SampleBuilder, TooFewPoints};
use ksgn_pointcloud::{PointCloud, PrepError};
use ksgn_run::{load_model as load_run, Expect, RunError};
use ksgn_synth::{generate_scan, SceneStatistics, SynthConfig, SyntheticScan};
use ksgn_vocab::Setting;
use std::path::Path;

pub(crate) fn small_synth_scan(index: usize, vertices: usize, objects: usize) -> SyntheticScan {
    let cfg = SynthConfig {
        target_vertices: vertices,
        min_objects: objects,
        max_objects: objects,
        ..SynthConfig::preset("small").unwrap()
    };
    generate_scan(&SceneStatistics::embedded(), index, 7, &cfg).unwrap()
}

/// Small P and Pu, setting O27R7 (the tests' models).
pub(crate) fn tiny_prep() -> PrepConfig {
    PrepConfig { setting: Setting::O27R7, points_per_object: 32, points_per_union: 64, ..PrepConfig::default() }
}

/// A randomly initialised quick-config model (seeded).
pub(crate) fn tiny_model(kind: ModelKind, setting: Setting) -> (tch::nn::VarStore, Box<dyn SceneGraphModel>) {
    tch::manual_seed(3);
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let mut cfg = ModelConfig::quick(kind);
    if let ModelConfig::Ksgn(c) = &mut cfg {
        c.kg_mode = KgMode::None;
    }
    let l = setting.labels();
    let m = build_model(&vs.root(), &cfg, l.n_classes() as i64, l.n_predicates() as i64, 3, None).unwrap();
    (vs, m)
}

/// The sample of a one-shot prediction.
pub(crate) fn one_shot(scan_id: &str, points: &PointCloud, prep: &PrepConfig) -> crate::Result<PreparedScan> {
    Ok(one_shot_builder(prep)?.build(scan_id, points, &GroundTruth::NONE)?)
}

fn write_scan_folder(root: &Path, scan: &SyntheticScan) -> std::path::PathBuf {
    let dir = root.join(&scan.scan_id);
    ksgn_synth::write::write_scan(&dir, scan, PlyFormat::BinaryLittleEndian).unwrap();
    dir
}

#[test]
fn prediction_json_validates_against_schema_and_uses_only_the_settings_vocabulary() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = small_synth_scan(0, 3000, 6);
    let dir = write_scan_folder(tmp.path(), &scan);
    let points = read_scan(&dir, &tiny_prep()).unwrap();
    assert_eq!(scan_id_of(&dir), scan.scan_id);
    for setting in [Setting::O27R7, Setting::O160R26] {
        let labels = setting.labels();
        let (_vs, model) = tiny_model(ModelKind::Sgfn, setting);
        let prepared = one_shot(&scan.scan_id, &points, &PrepConfig { setting, ..tiny_prep() }).unwrap();
        assert!(prepared.sample.n_edges() > 0, "the synthetic room has neighbouring objects");
        // Threshold at the median score, so that some triplets pass and some do not.
        let probs = run_model(model.as_ref(), &prepared.sample, labels).unwrap();
        let mut sorted = probs.predicates.clone();
        sorted.sort_by(f32::total_cmp);
        let threshold = sorted[sorted.len() / 2];
        let cfg = PredictConfig { model_name: "sgfn".into(), predicate_threshold: threshold, ..Default::default() };
        let graph = predict_prepared(model.as_ref(), &prepared, labels, &cfg).unwrap();
        // Schema.
        let json: serde_json::Value = serde_json::from_str(&graph.to_json_pretty()).unwrap();
        validate_scene_graph(&json).unwrap_or_else(|e| panic!("{setting}: {e:#?}"));
        let mut broken = json.clone();
        broken["objects"][0].as_object_mut().unwrap().remove("centroid");
        assert!(validate_scene_graph(&broken).is_err());
        // Vocabulary and threshold.
        let n_above = probs.predicates.iter().filter(|&&p| p >= threshold).count();
        assert_eq!(graph.relationships.len(), n_above);
        assert!(n_above > 0 && n_above < probs.predicates.len(), "{setting}: {n_above} of {}", probs.predicates.len());
        for o in &graph.objects {
            assert_eq!(labels.classes[o.class_index], o.class);
            assert!(o.top5.iter().all(|c| labels.classes.contains(&c.class)));
            assert_eq!(o.top5.len(), 5);
            assert!(o.top5.windows(2).all(|w| w[0].probability >= w[1].probability));
        }
        for r in &graph.relationships {
            let k = labels.predicate_index(r.predicate_id).expect("predicate of the setting");
            assert_eq!(labels.predicate_name(k), r.predicate);
            assert!(r.score >= threshold);
            assert!(graph.object(r.subject).is_some() && graph.object(r.object).is_some() && r.subject != r.object);
        }
        // Geometry is that of the raw points.
        let o = &graph.objects[0];
        let pts: Vec<[f32; 3]> =
            (0..points.positions.len()).filter(|&i| points.instances[i] == o.id).map(|i| points.positions[i]).collect();
        assert_eq!(o.n_points, pts.len());
        assert!((0..3).all(|k| pts.iter().all(|p| p[k] >= o.aabb.min[k] && p[k] <= o.aabb.max[k])));
        assert_eq!(graph.triplet_lines().lines().count(), graph.relationships.len());
    }
}

#[test]
fn dot_svg_and_ply_outputs_parse_back() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = small_synth_scan(1, 3000, 5);
    let dir = write_scan_folder(tmp.path(), &scan);
    let points = read_scan(&dir, &tiny_prep()).unwrap();
    // A label that needs escaping in every format.
    let scan_id = "scan <\"a\" & 'b'>";
    let labels = Setting::O27R7.labels();
    let (_vs, model) = tiny_model(ModelKind::Sgpn, Setting::O27R7);
    let prepared = one_shot(scan_id, &points, &tiny_prep()).unwrap();
    let cfg = PredictConfig { predicate_threshold: 0.4, ..Default::default() };
    let graph = predict_prepared(model.as_ref(), &prepared, labels, &cfg).unwrap();
    let out = tmp.path().join("out");
    let files = write_outputs(&graph, &points, &out, DotBinary::Never).unwrap();
    assert_eq!(files.svg_renderer, SvgRenderer::BuiltIn);
    // The summary names every file written (the PNG included), and every one exists.
    let listed: Vec<String> =
        files.describe().lines().skip(1).map(|l| l.trim().split(" (").next().unwrap().to_string()).collect();
    let mut on_disk: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().path().display().to_string()).collect();
    on_disk.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    assert_eq!(sorted, on_disk, "{}", files.describe());
    assert!(listed.iter().any(|f| f.ends_with("scene_graph.png")));
    // DOT: one node per object, one edge per relationship with its predicate in the label.
    let dot = parse_dot(&std::fs::read_to_string(&files.dot).unwrap()).unwrap();
    let nodes: Vec<_> = dot.iter().filter(|s| matches!(s, DotStatement::Node { .. })).collect();
    assert_eq!(nodes.len(), graph.objects.len());
    let edges: Vec<(String, String, String)> = dot
        .iter()
        .filter_map(|s| match s {
            DotStatement::Edge { from, to, label } => Some((from.clone(), to.clone(), label.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(edges.len(), graph.relationships.len());
    for (e, r) in edges.iter().zip(&graph.relationships) {
        assert_eq!(
            (e.0.as_str(), e.1.as_str()),
            (format!("o{}", r.subject).as_str(), format!("o{}", r.object).as_str())
        );
        assert!(e.2.starts_with(&r.predicate));
    }
    assert!(parse_dot("digraph g {\n  a -> b [label=\"x];\n}\n").is_err());
    // SVG: well-formed XML with one box per object (and the background, the layer bands and the
    // legend swatches), one
    // arrow per support relationship, every object's label.
    let svg = std::fs::read_to_string(&files.svg).unwrap();
    let elements = check_xml(&svg).unwrap();
    let layout = crate::layout::GraphLayout::of(&graph);
    assert_eq!(
        elements.iter().filter(|e| *e == "rect").count(),
        graph.objects.len() + layout.swatches.len() + layout.bands.len() + 1
    );
    let support = graph
        .relationships
        .iter()
        .filter(|r| ksgn_eval::PredicateGroup::of(&r.predicate) == Some(ksgn_eval::PredicateGroup::Support))
        .count();
    assert_eq!(elements.iter().filter(|e| *e == "line").count(), support);
    for o in &graph.objects {
        assert!(
            svg.contains(&format!(">{} {} (", o.id, crate::render::xml_escape(&o.class))),
            "object {} unlabelled",
            o.id
        );
    }
    assert!(svg.contains("scan &lt;&quot;a&quot; &amp; &apos;b&apos;&gt;"));
    assert!(check_xml("<svg><g></svg>").is_err() && check_xml("<svg a=\"<\"/>").is_err());
    // PLY: every point, coloured by its object's predicted class.
    let back = colored_ply_points(&std::fs::read_to_string(&files.colored_ply).unwrap());
    assert_eq!(back.iter().map(|(p, _)| *p).collect::<Vec<_>>(), points.positions);
    let colors: Vec<[u8; 3]> = back.iter().map(|(_, c)| *c).collect();
    for o in &graph.objects {
        let i = points.instances.iter().position(|&id| id == o.id).unwrap();
        assert_eq!(colors[i], class_color(o.class_index, &o.class));
    }
    // The legend names every predicted class with the colour its points carry.
    let legend = std::fs::read_to_string(&files.colored_ply_legend).unwrap();
    assert_eq!(legend.lines().next(), Some("class,colour,r,g,b,objects"));
    for o in &graph.objects {
        let [r, g, b] = class_color(o.class_index, &o.class);
        assert!(
            legend.lines().any(|l| l.starts_with(&format!("{},", o.class)) && l.contains(&format!(",{r},{g},{b},"))),
            "{legend}"
        );
    }
    let counted: usize = legend.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse::<usize>().unwrap()).sum();
    assert_eq!(counted, graph.objects.len());
    // JSON round trip.
    let json: crate::SceneGraph = serde_json::from_str(&std::fs::read_to_string(&files.json).unwrap()).unwrap();
    assert_eq!(json, graph);
    // Graphviz, when installed, must produce well-formed SVG too.
    if crate::render::dot_on_path() {
        let f = write_outputs(&graph, &points, &out, DotBinary::Auto).unwrap();
        assert_eq!(f.svg_renderer, SvgRenderer::Graphviz);
        check_xml(&std::fs::read_to_string(&f.svg).unwrap()).unwrap();
    } else {
        eprintln!("SKIPPED graphviz part of dot_svg_and_ply_outputs_parse_back: `dot` is not on PATH");
    }
}

#[test]
fn online_sweep_ends_with_the_one_shot_graph_and_reuses_unchanged_objects() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = small_synth_scan(2, 4000, 6);
    let dir = write_scan_folder(tmp.path(), &scan);
    ksgn_synth::write_sweep(tmp.path(), &scan, 6, PlyFormat::Ascii).unwrap();
    let frames = list_frames(&dir.join("sweep")).unwrap();
    assert_eq!(frames.len(), 6);
    let labels = Setting::O27R7.labels();
    let (_vs, model) = tiny_model(ModelKind::Ksgn, Setting::O27R7);
    let prep = tiny_prep();
    let cfg = PredictConfig { predicate_threshold: 0.3, ..Default::default() };
    let run = run_online(model.as_ref(), &frames, &scan.scan_id, labels, &prep, &cfg, |_, _| {}).unwrap();
    let full = read_scan(&dir, &tiny_prep()).unwrap();
    let whole =
        predict_prepared(model.as_ref(), &one_shot(&scan.scan_id, &full, &prep).unwrap(), labels, &cfg).unwrap();
    assert!(!whole.objects.is_empty() && !whole.relationships.is_empty());
    assert_eq!(run.last_graph, whole);
    // The sweep grows, so some frame must have reused objects whose points did not change.
    let reused: usize = run.timings.iter().map(|t| t.stats.objects_reused).sum();
    assert!(reused > 0, "{}", run.report());
    assert!(run.timings.windows(2).all(|w| w[0].n_objects <= w[1].n_objects));
    assert!(run.frames_per_second() > 0.0);
}

#[test]
fn cached_parts_equal_fresh_parts_and_point_order_does_not_matter() {
    let scan = small_synth_scan(3, 3000, 6);
    let points = scan_points(&scan);
    let id = scan.scan_id.as_str();
    let prep = tiny_prep();
    let mut cached = SampleBuilder::new(&prep).unwrap().too_few_points(TooFewPoints::Error).with_part_cache();
    let first = cached.build(id, &points, &GroundTruth::NONE).unwrap();
    assert_eq!(first.reuse.objects_reused, 0);
    assert_eq!(first.sample, one_shot(id, &points, &prep).unwrap().sample);
    let again = cached.build(id, &points, &GroundTruth::NONE).unwrap();
    assert_eq!(again.reuse.objects_reused, again.reuse.objects_total);
    assert_eq!(again.reuse.edges_reused, again.reuse.edges_total);
    assert_eq!(again.sample, first.sample);
    // Reversed point order: same sample.
    let mut rev = points.clone();
    rev.positions.reverse();
    rev.instances.reverse();
    assert_eq!(one_shot(id, &rev, &prep).unwrap().sample, first.sample);
    // Moving one object changes only that object's part and the edges around it.
    let moved_id = first.sample.object_ids[0];
    let mut moved = points.clone();
    for (p, &id) in moved.positions.iter_mut().zip(&moved.instances) {
        if id == moved_id {
            p[2] += 0.01;
        }
    }
    let after = cached.build(id, &moved, &GroundTruth::NONE).unwrap();
    assert_eq!(after.reuse.objects_reused, after.reuse.objects_total - 1);
    let fresh = one_shot(id, &moved, &prep).unwrap();
    assert_eq!(after.sample, fresh.sample);
    assert_eq!(after.geometry, fresh.geometry);
}

fn scan_points(scan: &SyntheticScan) -> PointCloud {
    PointCloud::new(
        scan.vertices.iter().map(|v| v.position).collect(),
        None,
        scan.vertices.iter().map(|v| v.object_id as u32).collect(),
    )
}

/// Prediction and training build samples with the same builder: a one-shot prediction on a
/// dataset scan sees exactly the sample `ksgn prep` makes of it without labels.
#[test]
fn one_shot_prediction_sees_the_sample_of_the_training_preprocessing() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = small_synth_scan(4, 3000, 8);
    let dir = write_scan_folder(tmp.path(), &scan);
    std::fs::remove_file(dir.join(ksgn_vocab::formats::SEMSEG_FILE)).unwrap();
    let prep = tiny_prep();
    let ours = one_shot(&scan.scan_id, &read_scan(&dir, &prep).unwrap(), &prep).unwrap().sample;
    let (training, _) = ksgn_pointcloud::prep::sample_scan(&dir, None, &prep).unwrap();
    assert!(ours.n_edges() > 0);
    assert_eq!(ours, training);
}

#[test]
fn scans_over_the_resource_caps_are_refused_with_the_count() {
    let scan = small_synth_scan(5, 3000, 6);
    let (id, points) = (scan.scan_id.as_str(), scan_points(&scan));
    let ok = one_shot(id, &points, &tiny_prep()).unwrap().sample;
    let (n, e) = (ok.n_objects(), ok.n_edges());
    let capped = |max_objects, max_edges| PrepConfig {
        limits: ksgn_pointcloud::config::ResourceLimits { max_objects, max_edges, ..Default::default() },
        ..tiny_prep()
    };
    let at_caps = one_shot(id, &points, &capped(n, e)).unwrap();
    assert_eq!(at_caps.sample, ok);
    for (cfg, flag, count) in [(capped(n - 1, e), "--max-objects", n), (capped(n, e - 1), "--max-edges", e)] {
        let msg = one_shot(id, &points, &cfg).unwrap_err().to_string();
        assert!(msg.contains(id) && msg.contains(flag) && msg.contains(&count.to_string()), "{msg}");
    }
}

#[test]
fn bad_input_gives_errors_that_name_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    // PLY without the instance property.
    let ply = tmp.path().join("bare.ply");
    std::fs::write(&ply, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty int segment\nend_header\n0 0 0 1\n1 1 1 1\n").unwrap();
    let e = read_scan(&ply, &tiny_prep()).unwrap_err().to_string();
    assert!(e.contains("bare.ply") && e.contains("objectId"), "{e}");
    // ... the same file with the property named works.
    let s = read_scan(&ply, &PrepConfig { instance_property: "segment".into(), ..tiny_prep() }).unwrap();
    assert_eq!(s.instances, vec![1, 1]);
    assert_eq!(scan_id_of(&ply), "bare");
    // An instance with too few points.
    let e = one_shot("bare", &s, &tiny_prep()).unwrap_err();
    assert!(matches!(e, PredictError::Prep(PrepError::TooFewPoints { object_id: 1, n_points: 2, .. })), "{e}");
    assert!(e.to_string().contains("object 1 has 2 points"), "{e}");
    // A scan without vertices: the file and its vertex count line.
    let empty = tmp.path().join("empty.ply");
    std::fs::write(&empty, "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nproperty int objectId\nend_header\n").unwrap();
    let e = read_scan(&empty, &tiny_prep()).unwrap_err().to_string();
    assert!(e.contains(&empty.display().to_string()) && e.contains("line 3"), "{e}");
    // Not a scan.
    assert!(matches!(read_scan(tmp.path(), &tiny_prep()).unwrap_err(), PredictError::NotAScan { .. }));
    // No frames.
    assert!(matches!(list_frames(tmp.path()).unwrap_err(), PredictError::NoFrames { .. }));
}

/// Writes a training run directory with a random model's weights.
fn write_run(
    dir: &Path,
    kind: ModelKind,
    setting: Setting,
    kg: Option<&Path>,
) -> (tch::nn::VarStore, Box<dyn SceneGraphModel>) {
    use ksgn_run::{Preset, TrainConfig};
    let mut cfg = TrainConfig::preset(Preset::Quick, kind, Some(KgMode::None), setting);
    cfg.prep.points_per_object = 32;
    cfg.prep.points_per_union = 64;
    cfg.out = dir.to_path_buf();
    if let Some(kg) = kg {
        if let ModelConfig::Ksgn(c) = &mut cfg.model {
            c.kg_mode = KgMode::External;
        }
        cfg.knowledge_graph = Some(kg.to_path_buf());
    }
    std::fs::create_dir_all(dir).unwrap();
    cfg.save(&dir.join("config.toml")).unwrap();
    let (vs, m) = tiny_model(kind, setting);
    let state = ksgn_run::checkpoint::TrainState { iteration: 1, adam_step: 1, finished: true, ..Default::default() };
    // no identity where the run has none (a knowledge graph that does not exist)
    let identity = ksgn_run::run_identity(&cfg, dir).ok();
    ksgn_run::checkpoint::save(dir, ksgn_run::checkpoint::CheckpointKind::Last, &vs, None, &state, identity.as_ref())
        .unwrap();
    (vs, m)
}

#[test]
fn checkpoint_loads_and_rejects_another_setting_model_or_a_missing_knowledge_graph() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run-sgfn");
    let (_vs, saved) = write_run(&run, ModelKind::Sgfn, Setting::O27R7, None);
    let loaded =
        load_run(&run, &Expect { setting: Some(Setting::O27R7), model: Some(ModelKind::Sgfn) }, tch::Device::Cpu)
            .unwrap();
    assert_eq!((loaded.setting, loaded.kind), (Setting::O27R7, ModelKind::Sgfn));
    assert_eq!(loaded.prep.points_per_object, 32);
    // The loaded weights are the saved ones: same predictions as the saving model.
    let scan = small_synth_scan(4, 3000, 5);
    let dir = write_scan_folder(tmp.path(), &scan);
    let points = read_scan(&dir, &tiny_prep()).unwrap();
    let labels = Setting::O27R7.labels();
    let prepared = one_shot(&scan.scan_id, &points, &loaded.prep).unwrap();
    let a = run_model(loaded.model.as_ref(), &prepared.sample, labels).unwrap();
    let b = run_model(saved.as_ref(), &prepared.sample, labels).unwrap();
    assert_eq!(a, b);
    // Another setting or model than asked for.
    let e = load_run(&run, &Expect { setting: Some(Setting::O160R26), model: None }, tch::Device::Cpu).err().unwrap();
    assert!(matches!(e, RunError::Mismatch { .. }) && e.to_string().contains("o160r26"), "{e}");
    let e = load_run(&run, &Expect { setting: None, model: Some(ModelKind::Ksgn) }, tch::Device::Cpu).err().unwrap();
    assert!(e.to_string().contains("model ksgn") && e.to_string().contains("model sgfn"), "{e}");
    // Weights of another model under this config.
    let other = tmp.path().join("run-sgpn");
    write_run(&other, ModelKind::Sgpn, Setting::O27R7, None);
    std::fs::copy(other.join("config.toml"), tmp.path().join("sgpn.toml")).unwrap();
    std::fs::copy(run.join("config.toml"), other.join("config.toml")).unwrap();
    let e = load_run(&other, &Expect::default(), tch::Device::Cpu).err().unwrap();
    assert!(
        matches!(e, RunError::CheckpointMismatch { field: "model", .. })
            && e.to_string().contains("model sgpn, the run expects sgfn"),
        "{e}"
    );
    // The same weights without meta.json (a checkpoint of an older version): the tensor check.
    let last = ksgn_run::checkpoint::current(&other, ksgn_run::checkpoint::CheckpointKind::Last).unwrap().unwrap();
    std::fs::remove_file(last.join(ksgn_run::checkpoint::META_FILE)).unwrap();
    let e = load_run(&other, &Expect::default(), tch::Device::Cpu).err().unwrap().to_string();
    assert!(e.contains("weights.safetensors") && e.matches("tensor ").count() == 1, "{e}");
    // KSGN whose knowledge-graph file is missing.
    let ksgn = tmp.path().join("run-ksgn");
    write_run(&ksgn, ModelKind::Ksgn, Setting::O27R7, Some(&tmp.path().join("no-such-kg.json")));
    let e = load_run(&ksgn, &Expect::default(), tch::Device::Cpu).err().unwrap();
    assert!(matches!(e, RunError::MissingKnowledgeGraph { .. }) && e.to_string().contains("no-such-kg.json"), "{e}");
    // Not a run directory.
    assert!(matches!(
        load_run(tmp.path(), &Expect::default(), tch::Device::Cpu).err().unwrap(),
        RunError::Format { .. }
    ));
}

/// A run loaded at bf16 (`--precision bf16`) predicts what it predicts at fp32, to bf16's
/// rounding (probabilities within 0.02), one-shot and in the online mode; its weights are bf16.
#[test]
fn bf16_loaded_run_predicts_like_fp32_one_shot_and_online() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run-sgfn");
    write_run(&run, ModelKind::Sgfn, Setting::O27R7, None);
    let fp32 = load_run(&run, &Expect::default(), tch::Device::Cpu).unwrap();
    let bf16 = load_run(&run, &Expect::default(), tch::Device::Cpu).unwrap().at_precision(ksgn_model::Precision::Bf16);
    assert_eq!(bf16.precision, ksgn_model::Precision::Bf16);
    assert!(bf16.vs.trainable_variables().iter().all(|t| t.kind() == tch::Kind::BFloat16));
    let scan = small_synth_scan(5, 3000, 5);
    let dir = write_scan_folder(tmp.path(), &scan);
    let labels = Setting::O27R7.labels();
    let prepared = one_shot(&scan.scan_id, &read_scan(&dir, &tiny_prep()).unwrap(), &fp32.prep).unwrap();
    let (a, b) = (
        run_model(fp32.model.as_ref(), &prepared.sample, labels).unwrap(),
        run_model(bf16.model.as_ref(), &prepared.sample, labels).unwrap(),
    );
    let worst = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
    assert!(worst(&a.objects, &b.objects) <= 0.02, "objects differ by {}", worst(&a.objects, &b.objects));
    assert!(
        worst(&a.predicates, &b.predicates) <= 0.02,
        "predicates differ by {}",
        worst(&a.predicates, &b.predicates)
    );
    ksgn_synth::write_sweep(tmp.path(), &scan, 2, PlyFormat::Ascii).unwrap();
    let frames = list_frames(&dir.join("sweep")).unwrap();
    let cfg = PredictConfig::default();
    let online = |m: &dyn SceneGraphModel| run_online(m, &frames, &scan.scan_id, labels, &fp32.prep, &cfg, |_, _| {});
    let (g32, g16) = (online(fp32.model.as_ref()).unwrap().last_graph, online(bf16.model.as_ref()).unwrap().last_graph);
    assert_eq!(g32.objects.len(), g16.objects.len());
    assert!(!g16.objects.is_empty());
}

/// A hand-made 50-object scene graph: floor and walls, furniture standing on the floor, things
/// on the furniture, pictures on the walls, and many viewpoint and comparative relationships.
fn fifty_object_graph() -> crate::graph::SceneGraph {
    use crate::graph::*;
    let labels = Setting::O160R26.labels();
    let class = |name: &str| labels.classes.iter().position(|c| c == name).unwrap();
    let mut objects = Vec::new();
    let mut relationships = Vec::new();
    let mut add = |id: u32, name: &str| {
        objects.push(GraphObject {
            id,
            class: name.to_string(),
            class_index: class(name),
            probability: 0.5 + (id % 50) as f32 / 100.0,
            top5: Vec::new(),
            centroid: [id as f32, 0.0, 0.0],
            aabb: Aabb { min: [0.0; 3], max: [1.0; 3] },
            n_points: 100,
        });
    };
    let rel = |s: u32, p: &str, o: u32, score: f32| GraphRelationship {
        subject: s,
        predicate: p.to_string(),
        predicate_id: 0,
        object: o,
        score,
    };
    add(1, "floor");
    for w in 2..=5 {
        add(w, "wall");
    }
    let furniture = [
        "table",
        "chair",
        "sofa",
        "bed",
        "cabinet",
        "shelf",
        "desk",
        "chair",
        "chair",
        "wardrobe",
        "tv stand",
        "nightstand",
    ];
    for (k, f) in furniture.iter().enumerate() {
        let id = 6 + k as u32;
        add(id, f);
        relationships.push(rel(id, "standing on", 1, 0.9));
    }
    let small =
        ["pillow", "cushion", "lamp", "book", "box", "plant", "cup", "bottle", "monitor", "tv", "basket", "bag"];
    for k in 0..25u32 {
        let id = 18 + k;
        add(id, small[k as usize % small.len()]);
        relationships.push(rel(id, if k % 3 == 0 { "lying on" } else { "standing on" }, 6 + k % 12, 0.7));
    }
    for k in 0..8u32 {
        let id = 43 + k;
        add(id, if k % 2 == 0 { "picture" } else { "curtain" });
        relationships.push(rel(id, if k % 2 == 0 { "hanging on" } else { "attached to" }, 2 + k % 4, 0.8));
    }
    for s in 6..43u32 {
        for o in [s + 1, s + 3] {
            if o <= 50 {
                relationships.push(rel(
                    s,
                    ["left", "right", "front", "behind", "close by", "bigger than"][(s + o) as usize % 6],
                    o,
                    0.6,
                ));
            }
        }
    }
    crate::graph::SceneGraph {
        schema: "test".into(),
        scan_id: "fifty-objects".into(),
        metadata: GraphMetadata {
            model: "test".into(),
            setting: Setting::O160R26,
            checkpoint: None,
            predicate_threshold: 0.5,
            top_k: 5,
            min_points_per_object: 1,
            n_candidate_edges: 0,
        },
        objects,
        relationships,
    }
}

/// The built-in picture stays readable at 50 objects: no two labels overlap, everything lies on
/// the canvas, the support structure is layered (carriers above what they carry, each layer on
/// its own band however many rows it wraps onto), every arrow has its own ports, node text
/// contrasts with its fill, and drawn to
/// PNG with the embedded font every text pixel lies inside its own label's box, so no text in
/// the PNG overlaps other text. `KSGN_KEEP_SCENE_GRAPH_PNG=file` keeps the picture.
#[test]
fn scene_graph_picture_of_fifty_objects_has_no_overlapping_labels() {
    use crate::layout::GraphLayout;
    use crate::render::{draw_layout, Parts};
    use plotters::prelude::*;
    let g = fifty_object_graph();
    assert_eq!(g.objects.len(), 50);
    let l = GraphLayout::of(&g);
    assert_eq!(l.overlapping_labels(), Vec::<(usize, usize)>::new());
    let inside = |r: &crate::layout::Rect| r.x >= 0.0 && r.y >= 0.0 && r.x + r.w <= l.width && r.y + r.h <= l.height;
    assert!(l.labels.iter().all(|t| inside(&t.rect)) && l.nodes.iter().all(|n| inside(&n.rect)));
    let y_of = |id: u32| l.nodes.iter().find(|n| n.id == id).unwrap().rect.y;
    assert!(y_of(1) < y_of(6) && y_of(6) < y_of(18) && y_of(2) < y_of(43), "layers follow the support chain");
    assert_eq!(l.arrows.len(), 12 + 25 + 8);
    // Every arrow ends at its own port: the floor's 12 and every other carrier's arrows apart.
    let mut ends: Vec<(i64, i64)> =
        l.arrows.iter().flat_map(|a| [a.from, a.to]).map(|(x, y)| ((x * 10.0) as i64, (y * 10.0) as i64)).collect();
    let n_ends = ends.len();
    ends.sort_unstable();
    ends.dedup();
    assert_eq!(ends.len(), n_ends, "two arrows share an end point");
    // One band per layer: bands apart, every box inside exactly one, and a wrapped layer (the 25
    // small objects do not fit one row) inside one band, whose rows are closer than the layers.
    assert!(l.bands.len() >= 3, "{:?}", l.bands);
    for (i, a) in l.bands.iter().enumerate() {
        for b in &l.bands[i + 1..] {
            assert!(a.y + a.h < b.y, "bands overlap: {a:?} {b:?}");
        }
    }
    let band_of = |id: u32| {
        let r = l.nodes.iter().find(|n| n.id == id).unwrap().rect;
        let inside: Vec<usize> = (0..l.bands.len())
            .filter(|&k| {
                let b = l.bands[k];
                r.x >= b.x && r.y >= b.y && r.x + r.w <= b.x + b.w && r.y + r.h <= b.y + b.h
            })
            .collect();
        assert_eq!(inside.len(), 1, "object {id} in bands {inside:?}");
        inside[0]
    };
    let small_rows: std::collections::BTreeSet<i64> =
        (18..43).map(|id| l.nodes.iter().find(|n| n.id == id).unwrap().rect.y as i64).collect();
    assert!(small_rows.len() > 1, "the test's widest layer should wrap");
    assert!((18..43).all(|id| band_of(id) == band_of(18)) && band_of(1) < band_of(6) && band_of(6) < band_of(18));
    // Node text in black or white, whichever contrasts more with the fill, and legibly (WCAG AA).
    for (node, label) in l.nodes.iter().zip(&l.labels[1..]) {
        let c = crate::layout::contrast_ratio(node.fill, label.color);
        assert!(
            label.color == crate::layout::text_color_on(node.fill) && c >= 4.5,
            "object {}: contrast {c:.2}",
            node.id
        );
    }

    ksgn_eval::plot::register_font().unwrap();
    let (w, h) = (l.width as u32, l.height as u32);
    let mut text_only = vec![0u8; 3 * (w * h) as usize];
    {
        // Every text in black on white, so that each label's pixels can be found.
        let mut black = l.clone();
        black.labels.iter_mut().for_each(|t| t.color = [0, 0, 0]);
        let area = BitMapBackend::with_buffer(&mut text_only, (w, h)).into_drawing_area();
        draw_layout(&area, &black, Parts { shapes: false, text: true }).unwrap();
        area.present().unwrap();
    }
    let slack = 2.0;
    let mut outside = Vec::new();
    let mut inked = vec![false; l.labels.len()];
    for y in 0..h {
        for x in 0..w {
            let p = 3 * (y * w + x) as usize;
            if text_only[p..p + 3].iter().all(|&c| c > 200) {
                continue;
            }
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            match l.labels.iter().position(|t| {
                fx >= t.rect.x - slack
                    && fx <= t.rect.x + t.rect.w + slack
                    && fy >= t.rect.y - slack
                    && fy <= t.rect.y + t.rect.h + slack
            }) {
                Some(i) => inked[i] = true,
                None => outside.push((x, y)),
            }
        }
    }
    assert!(
        outside.is_empty(),
        "{} text pixels outside every label box, first {:?}",
        outside.len(),
        &outside[..outside.len().min(5)]
    );
    let blank: Vec<&str> = l.labels.iter().zip(&inked).filter(|(_, &k)| !k).map(|(t, _)| t.text.as_str()).collect();
    assert!(blank.is_empty(), "labels drawn nowhere: {blank:?}");

    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("scene_graph.png");
    crate::render::write_png(&g, &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), w);
    if let Some(keep) = std::env::var_os("KSGN_KEEP_SCENE_GRAPH_PNG") {
        std::fs::copy(&png, keep).unwrap();
    }
}
