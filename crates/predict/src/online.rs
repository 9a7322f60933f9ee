//! Online mode: a sequence of growing partial scans of one scene (`frame-NNNNNN.ply`, each the
//! points seen so far) and one updated scene graph per frame.
//!
//! **What is reused between frames** (the part cache of the sample builder,
//! [`ksgn_pointcloud::part_cache`]): the sampled, normalised points and
//! the 11-d context of every object whose point set did not change (keyed by an
//! order-independent hash of its points), and the union points and union context of every
//! candidate edge whose subject, object and nearby scene points did not change; and, for a model
//! with per-row encoders ([`ksgn_model::EncodedForward`]: SGPN, SGFN, KSGN), the model's
//! encodings of those objects and edges ([`crate::reuse`]: exact, keyed by the input bits). What
//! is redone every frame: reading the frame, grouping and hashing points, the neighbour search,
//! the edge descriptors, and message passing, the knowledge graph and the readout (they mix
//! every node).
//! Objects with fewer than `min_points_per_object` points are left out until they have enough.

use crate::error::{io_err, PredictError, Result};
use crate::graph::{GraphMetadata, SceneGraph, SCHEMA_VERSION};
use crate::infer::{check_sample, graph_from_probabilities, predict_prepared, PredictConfig};
use crate::input::read_ply;
use crate::reuse::{EncodingCache, EncodingReuse};
use ksgn_model::SceneGraphModel;
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::part_cache::ReuseStats;
use ksgn_pointcloud::prep::{GroundTruth, SampleBuilder, TooFewPoints};
use ksgn_pointcloud::PointCloud;
use ksgn_vocab::LabelSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The frame PLYs of a directory (`frame-*.ply`), in name order (zero-padded numbers sort).
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("frame-") && n.ends_with(".ply"))
        })
        .collect();
    frames.sort();
    if frames.is_empty() {
        return Err(PredictError::NoFrames { dir: dir.to_path_buf() });
    }
    Ok(frames)
}

/// The graph after one frame and what it cost.
#[derive(Debug, Clone)]
pub struct FrameUpdate {
    pub graph: SceneGraph,
    pub stats: ReuseStats,
    /// Model encodings reused from the previous frame (none for a model without the split).
    pub encodings: EncodingReuse,
    /// Seconds spent in preprocessing (grouping, hashing, sampling what changed), the
    /// candidate-edge search included.
    pub prep_s: f64,
    /// Of `prep_s`, the candidate-edge search.
    pub candidate_edges_s: f64,
    /// Seconds spent in the model's encoders (the rows not reused; zero without the split).
    pub encode_s: f64,
    /// Seconds spent in the rest of the model and graph building.
    pub model_s: f64,
}

/// Keeps the sample builder, and with it the part cache, between frames of one scene.
pub struct OnlinePredictor<'m> {
    model: &'m dyn SceneGraphModel,
    labels: &'static LabelSet,
    cfg: PredictConfig,
    builder: SampleBuilder,
    /// `None`: every frame encodes every object and edge ([`OnlinePredictor::without_encoding_reuse`]).
    encodings: Option<EncodingCache>,
}

impl<'m> OnlinePredictor<'m> {
    /// Samples as a one-shot prediction does ([`PrepConfig::for_prediction`]), but objects with
    /// too few points are skipped ([`TooFewPoints::Skip`]: a partial object is not an error) and
    /// parts are reused between frames.
    pub fn new(
        model: &'m dyn SceneGraphModel,
        labels: &'static LabelSet,
        prep: &PrepConfig,
        cfg: &PredictConfig,
    ) -> Result<Self> {
        let builder = SampleBuilder::new(&prep.for_prediction())?.too_few_points(TooFewPoints::Skip).with_part_cache();
        Ok(OnlinePredictor { model, labels, cfg: cfg.clone(), builder, encodings: Some(EncodingCache::default()) })
    }

    /// Encodes every object and edge in every frame (the sample parts are still reused): the
    /// comparison of the benchmark.
    pub fn without_encoding_reuse(self) -> Self {
        OnlinePredictor { encodings: None, ..self }
    }

    /// Updates the graph of scene `scan_id` with the points seen so far.
    pub fn update(&mut self, scan_id: &str, points: &PointCloud) -> Result<FrameUpdate> {
        let t0 = Instant::now();
        let prepared = self.builder.build(scan_id, points, &GroundTruth::NONE)?;
        let prep_s = t0.elapsed().as_secs_f64();
        let candidate_edges_s = prepared.candidate_edges_s;
        let frame = |graph: SceneGraph, encodings: EncodingReuse, encode_s: f64, model_s: f64| FrameUpdate {
            graph,
            stats: prepared.reuse,
            encodings,
            prep_s,
            candidate_edges_s,
            encode_s,
            model_s,
        };
        if prepared.sample.n_objects() == 0 {
            // Nothing seen yet that is large enough: an empty graph, not an error.
            let graph = empty_graph(scan_id, self.labels, &self.cfg);
            return Ok(FrameUpdate {
                stats: ReuseStats::default(),
                ..frame(graph, EncodingReuse::default(), 0.0, 0.0)
            });
        }
        let t1 = Instant::now();
        let (Some(encoded), Some(cache)) = (self.model.encoded(), self.encodings.as_mut()) else {
            let graph = predict_prepared(self.model, &prepared, self.labels, &self.cfg)?;
            return Ok(frame(graph, EncodingReuse::default(), 0.0, t1.elapsed().as_secs_f64()));
        };
        check_sample(&prepared.sample, self.labels)?;
        let (out, reuse, secs) = cache.forward(encoded, &prepared.sample, self.model.device());
        let t2 = Instant::now();
        let probs = ksgn_model::probabilities(&out, &prepared.sample, self.labels.n_classes())?;
        let graph = graph_from_probabilities(&prepared.sample, &prepared.geometry, &probs, self.labels, &self.cfg);
        Ok(frame(graph, reuse, secs.encode_s, secs.rest_s + t2.elapsed().as_secs_f64()))
    }
}

fn empty_graph(scan_id: &str, labels: &LabelSet, cfg: &PredictConfig) -> SceneGraph {
    SceneGraph {
        schema: SCHEMA_VERSION.into(),
        scan_id: scan_id.into(),
        metadata: GraphMetadata {
            model: cfg.model_name.clone(),
            setting: labels.setting,
            checkpoint: cfg.checkpoint.clone(),
            predicate_threshold: cfg.predicate_threshold,
            top_k: cfg.top_k.clamp(1, 5).min(labels.n_classes()),
            min_points_per_object: cfg.min_points_per_object,
            n_candidate_edges: 0,
        },
        objects: vec![],
        relationships: vec![],
    }
}

/// Per-frame figures of an online run.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTiming {
    pub frame: PathBuf,
    /// Wall time of the frame including reading the PLY.
    pub latency_s: f64,
    pub read_s: f64,
    pub prep_s: f64,
    pub candidate_edges_s: f64,
    pub encode_s: f64,
    pub model_s: f64,
    pub n_objects: usize,
    pub n_edges: usize,
    pub n_relationships: usize,
    pub stats: ReuseStats,
    pub encodings: EncodingReuse,
}

/// A whole online run.
#[derive(Debug, Clone)]
pub struct OnlineRun {
    pub timings: Vec<FrameTiming>,
    /// The graph after the last frame.
    pub last_graph: SceneGraph,
    /// One JSON object per frame and line (`{"frame": file name, "index": i, "graph": …}`,
    /// the graph as in `scene_graph.json`), each line ending in a newline.
    pub graph_lines: String,
    /// The points of the last frame (for the coloured PLY).
    pub last_scan: PointCloud,
}

impl OnlineRun {
    /// Frames per second over the whole run (frames / total latency).
    pub fn frames_per_second(&self) -> f64 {
        let total: f64 = self.timings.iter().map(|t| t.latency_s).sum();
        self.timings.len() as f64 / total.max(1e-12)
    }

    /// One line per frame plus a summary, for the terminal.
    pub fn report(&self) -> String {
        let mut s = String::from(
            "frame\tobjects\tedges\ttriplets\treused_objects\treused_edges\treused_encodings\tlatency_ms\t\
             read_ms\tprep_ms\tcandidate_edges_ms\tencode_ms\tmodel_ms\n",
        );
        for t in &self.timings {
            s.push_str(&format!(
                "{}\t{}\t{}\t{}\t{}/{}\t{}/{}\t{}/{}\t{:.1}\t{:.2}\t{:.2}\t{:.2}\t{:.2}\t{:.2}\n",
                t.frame.file_name().map(|n| n.to_string_lossy()).unwrap_or_default(),
                t.n_objects,
                t.n_edges,
                t.n_relationships,
                t.stats.objects_reused,
                t.stats.objects_total,
                t.stats.edges_reused,
                t.stats.edges_total,
                t.encodings.objects_reused + t.encodings.edges_reused,
                t.encodings.objects_total + t.encodings.edges_total,
                t.latency_s * 1e3,
                t.read_s * 1e3,
                t.prep_s * 1e3,
                t.candidate_edges_s * 1e3,
                t.encode_s * 1e3,
                t.model_s * 1e3
            ));
        }
        s.push_str(&format!("{} frames, {:.1} frames per second\n", self.timings.len(), self.frames_per_second()));
        s
    }
}

/// Runs the online mode over frame files; `on_frame` sees each update (e.g. to print triplets).
#[allow(clippy::too_many_arguments)]
pub fn run_online(
    model: &dyn SceneGraphModel,
    frames: &[PathBuf],
    scan_id: &str,
    labels: &'static LabelSet,
    prep: &PrepConfig,
    cfg: &PredictConfig,
    mut on_frame: impl FnMut(usize, &FrameUpdate),
) -> Result<OnlineRun> {
    let mut predictor = OnlinePredictor::new(model, labels, prep, cfg)?;
    let mut timings = Vec::with_capacity(frames.len());
    let mut last = None;
    let mut graph_lines = String::new();
    for (i, frame) in frames.iter().enumerate() {
        let t0 = Instant::now();
        let scan = read_ply(frame, prep)?;
        let read_s = t0.elapsed().as_secs_f64();
        let update = predictor.update(scan_id, &scan)?;
        let latency_s = t0.elapsed().as_secs_f64();
        on_frame(i, &update);
        timings.push(FrameTiming {
            frame: frame.clone(),
            latency_s,
            read_s,
            prep_s: update.prep_s,
            candidate_edges_s: update.candidate_edges_s,
            encode_s: update.encode_s,
            model_s: update.model_s,
            n_objects: update.graph.objects.len(),
            n_edges: update.graph.metadata.n_candidate_edges,
            n_relationships: update.graph.relationships.len(),
            stats: update.stats,
            encodings: update.encodings,
        });
        graph_lines.push_str(&frame_line(frame, i, &update.graph)?);
        last = Some((update.graph, scan));
    }
    let (last_graph, last_scan) = last.ok_or_else(|| PredictError::NoFrames { dir: PathBuf::new() })?;
    Ok(OnlineRun { timings, last_graph, graph_lines, last_scan })
}

/// One line of [`OnlineRun::graph_lines`].
fn frame_line(frame: &Path, index: usize, graph: &SceneGraph) -> Result<String> {
    #[derive(serde::Serialize)]
    struct Line<'a> {
        frame: String,
        index: usize,
        graph: &'a SceneGraph,
    }
    let name = frame.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let line = serde_json::to_string(&Line { frame: name, index, graph })
        .map_err(|e| PredictError::Other { what: "online frame graph".into(), msg: e.to_string() })?;
    Ok(line + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::online_scan_id;
    use crate::tests::{small_synth_scan, tiny_model, tiny_prep};
    use ksgn_model::ModelKind;
    use ksgn_pointcloud::ply::PlyFormat;
    use ksgn_vocab::Setting;

    /// Every frame's graph is one JSON line (frame name, index, the graph), and a sweep in
    /// `<scan>/sweep/` names its scene `<scan>`, not `sweep`.
    #[test]
    fn per_frame_graphs_are_json_lines_and_the_sweep_is_named_by_its_scan_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let scan = small_synth_scan(2, 3000, 5);
        ksgn_synth::write_sweep(tmp.path(), &scan, 4, PlyFormat::Ascii).unwrap();
        let dir = tmp.path().join(&scan.scan_id).join("sweep");
        assert_eq!(online_scan_id(&dir), scan.scan_id);
        let frames = list_frames(&dir).unwrap();
        let (_vs, model) = tiny_model(ModelKind::Sgpn, Setting::O27R7);
        let labels = Setting::O27R7.labels();
        let cfg = PredictConfig::default();
        let run = run_online(model.as_ref(), &frames, &scan.scan_id, labels, &tiny_prep(), &cfg, |_, _| {}).unwrap();
        let lines: Vec<serde_json::Value> = run.graph_lines.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 4);
        for (i, l) in lines.iter().enumerate() {
            assert_eq!(l["index"], i);
            assert_eq!(l["frame"], format!("frame-{i:06}.ply"));
            assert_eq!(l["graph"]["scan_id"], scan.scan_id.as_str());
            assert_eq!(l["graph"]["objects"].as_array().unwrap().len(), run.timings[i].n_objects);
        }
        let last: SceneGraph = serde_json::from_value(lines[3]["graph"].clone()).unwrap();
        assert_eq!(last, run.last_graph);
    }
}
