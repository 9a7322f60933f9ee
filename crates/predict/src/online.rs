//! Online mode: a sequence of growing partial scans of one scene (`frame-NNNNNN.ply`, each the
//! points seen so far) and one updated scene graph per frame.
//!
//! **What is reused between frames** (the part cache of the sample builder,
//! [`ksgn_pointcloud::part_cache`]): the sampled, normalised points and
//! the 11-d context of every object whose point set did not change (keyed by an
//! order-independent hash of its points), and the union points and union context of every
//! candidate edge whose subject, object and nearby scene points did not change. What is redone
//! every frame: reading the frame, grouping and hashing points, the neighbour search, the edge
//! descriptors, and the model forward pass (the models expose no separate object-encoding step,
//! and KSGN/SGFN message passing mixes every node anyway).
//! Objects with fewer than `min_points_per_object` points are left out until they have enough.

use crate::error::{io_err, PredictError, Result};
use crate::graph::{GraphMetadata, SceneGraph, SCHEMA_VERSION};
use crate::infer::{predict_prepared, PredictConfig};
use crate::input::read_ply;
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
    /// Seconds spent in preprocessing (grouping, hashing, sampling what changed).
    pub prep_s: f64,
    /// Seconds spent in the model and graph building.
    pub model_s: f64,
}

/// Keeps the sample builder, and with it the part cache, between frames of one scene.
pub struct OnlinePredictor<'m> {
    model: &'m dyn SceneGraphModel,
    labels: &'static LabelSet,
    cfg: PredictConfig,
    builder: SampleBuilder,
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
        Ok(OnlinePredictor { model, labels, cfg: cfg.clone(), builder })
    }

    /// Updates the graph of scene `scan_id` with the points seen so far.
    pub fn update(&mut self, scan_id: &str, points: &PointCloud) -> Result<FrameUpdate> {
        let t0 = Instant::now();
        let prepared = self.builder.build(scan_id, points, &GroundTruth::NONE)?;
        let prep_s = t0.elapsed().as_secs_f64();
        if prepared.sample.n_objects() == 0 {
            // Nothing seen yet that is large enough: an empty graph, not an error.
            return Ok(FrameUpdate {
                graph: empty_graph(scan_id, self.labels, &self.cfg),
                stats: ReuseStats::default(),
                prep_s,
                model_s: 0.0,
            });
        }
        let t1 = Instant::now();
        let graph = predict_prepared(self.model, &prepared, self.labels, &self.cfg)?;
        Ok(FrameUpdate { graph, stats: prepared.reuse, prep_s, model_s: t1.elapsed().as_secs_f64() })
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
    pub model_s: f64,
    pub n_objects: usize,
    pub n_edges: usize,
    pub n_relationships: usize,
    pub stats: ReuseStats,
}

/// A whole online run.
#[derive(Debug, Clone)]
pub struct OnlineRun {
    pub timings: Vec<FrameTiming>,
    /// The graph after the last frame.
    pub last_graph: SceneGraph,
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
        let mut s = String::from("frame\tobjects\tedges\ttriplets\treused_objects\treused_edges\tlatency_ms\n");
        for t in &self.timings {
            s.push_str(&format!(
                "{}\t{}\t{}\t{}\t{}/{}\t{}/{}\t{:.1}\n",
                t.frame.file_name().map(|n| n.to_string_lossy()).unwrap_or_default(),
                t.n_objects,
                t.n_edges,
                t.n_relationships,
                t.stats.objects_reused,
                t.stats.objects_total,
                t.stats.edges_reused,
                t.stats.edges_total,
                t.latency_s * 1e3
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
            model_s: update.model_s,
            n_objects: update.graph.objects.len(),
            n_edges: update.graph.metadata.n_candidate_edges,
            n_relationships: update.graph.relationships.len(),
            stats: update.stats,
        });
        last = Some((update.graph, scan));
    }
    let (last_graph, last_scan) = last.ok_or_else(|| PredictError::NoFrames { dir: PathBuf::new() })?;
    Ok(OnlineRun { timings, last_graph, last_scan })
}
