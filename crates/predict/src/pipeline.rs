//! The whole `ksgn predict` job as one library call (the CLI only parses flags).

use crate::error::{PredictError, Result};
use crate::infer::{predict_prepared, PredictConfig};
use crate::input::{read_scan, scan_id_of};
use crate::online::{list_frames, run_online};
use crate::output::write_outputs;
use crate::render::DotBinary;
use ksgn_plumbing::write_atomic;
use ksgn_pointcloud::config::{PrepConfig, ResourceLimits};
use ksgn_pointcloud::prep::{GroundTruth, SampleBuilder, TooFewPoints};
use ksgn_run::{load_model, Expect};
use std::path::{Path, PathBuf};

/// One prediction job.
#[derive(Debug, Clone)]
pub struct PredictRequest {
    pub run_dir: PathBuf,
    /// Scan folder or PLY (one-shot); for online, optional (names the scene).
    pub scan: Option<PathBuf>,
    pub instance_property: String,
    /// Caps on the scan's vertices, objects and candidate edges.
    pub limits: ResourceLimits,
    pub out: PathBuf,
    pub threshold: f32,
    /// `Some(dir)`: online mode over `dir/frame-*.ply`.
    pub frames: Option<PathBuf>,
    pub dot_binary: DotBinary,
    pub expect: Expect,
    pub threads: usize,
    /// What the model computes in (`ksgn_run::LoadedModel::at_precision`), online mode included.
    pub precision: ksgn_model::Precision,
    pub device: ksgn_model::DeviceChoice,
}

/// The sample builder of a one-shot prediction: the training preprocessing without its
/// subsampling caps ([`PrepConfig::for_prediction`]); an object with too few points is an error
/// (the input is wrong).
pub fn one_shot_builder(prep: &PrepConfig) -> Result<SampleBuilder> {
    Ok(SampleBuilder::new(&prep.for_prediction())?.too_few_points(TooFewPoints::Error))
}

/// Name of the per-frame timing table written in online mode.
pub const ONLINE_TIMINGS_FILE: &str = "online_frames.tsv";

/// Name of the per-frame graphs written in online mode (JSON lines, one frame per line).
pub const ONLINE_GRAPHS_FILE: &str = "online_graphs.jsonl";

/// The scene name of an online run without `--scan`: the folder that holds the frames folder
/// (a sweep lies in `<scan>/sweep/`), or the frames folder itself when it has no named parent.
pub fn online_scan_id(frames_dir: &Path) -> String {
    let dir = std::path::absolute(frames_dir).unwrap_or_else(|_| frames_dir.to_path_buf());
    match dir.parent().filter(|p| p.file_name().is_some()) {
        Some(parent) => scan_id_of(parent),
        None => scan_id_of(frames_dir),
    }
}

/// Runs the job; `print` receives the stdout text (triplet lines, per-frame lines). Returns a
/// summary of what was written.
pub fn run_request(req: &PredictRequest, mut print: impl FnMut(&str)) -> Result<String> {
    tch::set_num_threads(req.threads.max(1) as i32);
    let device = req.device.resolve()?;
    let loaded = load_model(&req.run_dir, &req.expect, device)?.at_precision(req.precision);
    let labels = loaded.setting.labels();
    let cfg = PredictConfig {
        model_name: loaded.kind.id().into(),
        checkpoint: Some(req.run_dir.display().to_string()),
        predicate_threshold: req.threshold,
        top_k: 5,
        min_points_per_object: loaded.prep.min_object_points,
    };
    let mut prep = loaded.prep.clone();
    prep.instance_property = req.instance_property.clone();
    prep.limits = req.limits;
    if let Some(frames_dir) = &req.frames {
        let frames = list_frames(frames_dir)?;
        let scan_id = req.scan.as_deref().map(scan_id_of).unwrap_or_else(|| online_scan_id(frames_dir));
        let run = run_online(loaded.model.as_ref(), &frames, &scan_id, labels, &prep, &cfg, |i, u| {
            print(&format!(
                "# frame {i}: {} objects ({} reused), {} edges ({} reused), {} triplets\n",
                u.graph.objects.len(),
                u.stats.objects_reused,
                u.stats.edges_total,
                u.stats.edges_reused,
                u.graph.relationships.len()
            ))
        })?;
        print(&run.last_graph.triplet_lines());
        let files = write_outputs(&run.last_graph, &run.last_scan, &req.out, req.dot_binary)?;
        write_atomic(&req.out.join(ONLINE_TIMINGS_FILE), run.report().as_bytes())?;
        write_atomic(&req.out.join(ONLINE_GRAPHS_FILE), run.graph_lines.as_bytes())?;
        return Ok(format!(
            "{} frames, {:.1} frames per second; last graph: {} objects, {} triplets -> {} (per-frame latencies in {}, \
             per-frame graphs in {ONLINE_GRAPHS_FILE})",
            run.timings.len(),
            run.frames_per_second(),
            run.last_graph.objects.len(),
            run.last_graph.relationships.len(),
            files.json.parent().unwrap_or(&req.out).display(),
            ONLINE_TIMINGS_FILE
        ));
    }
    let scan_path = req.scan.as_ref().ok_or_else(|| PredictError::Other {
        what: "input".into(),
        msg: "a scan (folder or PLY) is needed unless frames are given (online mode)".into(),
    })?;
    let scan = read_scan(scan_path, &prep)?;
    let prepared = one_shot_builder(&prep)?.build(&scan_id_of(scan_path), &scan, &GroundTruth::NONE)?;
    if prepared.sample.n_objects() == 0 {
        // The scan id is the file stem; name the file the user gave instead.
        return Err(PredictError::NoObjects { scan: scan_path.display().to_string() });
    }
    let graph = predict_prepared(loaded.model.as_ref(), &prepared, labels, &cfg)?;
    print(&graph.triplet_lines());
    let files = write_outputs(&graph, &scan, &req.out, req.dot_binary)?;
    Ok(format!(
        "{}: {} objects, {} candidate edges, {} triplets ≥ {}\n{}\n{}",
        graph.scan_id,
        graph.objects.len(),
        graph.metadata.n_candidate_edges,
        graph.relationships.len(),
        req.threshold,
        model_line(&loaded, device)?,
        files.describe()
    ))
}

/// What predicted: the model, its checkpoint (kind and iteration) and the device.
fn model_line(loaded: &ksgn_run::LoadedModel, device: tch::Device) -> Result<String> {
    let dir = loaded.weights.parent().unwrap_or(&loaded.weights);
    let state = ksgn_run::checkpoint::read_state(dir)?;
    Ok(format!(
        "model {} ({}), checkpoint {} (iteration {}), device {}",
        loaded.kind.id(),
        loaded.setting,
        dir.display(),
        state.iteration,
        ksgn_model::device_name(device)
    ))
}
