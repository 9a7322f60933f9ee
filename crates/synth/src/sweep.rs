//! A camera moving through a room, for the online (incremental) prediction mode: the vertices
//! seen up to each frame.
//!
//! The camera walks once around an ellipse centred in the room (radii 0.3 × room width/depth,
//! 1.5 m high), frame t at angle 2πt/frames, and sees every vertex within 2.5 m. A vertex seen
//! at frame t stays seen afterwards, so the sets grow monotonically; the last frame holds all
//! vertices (points the walk never came near are added there, as a final look around).

use crate::{SynthError, SyntheticScan};
use ksgn_pointcloud::ply::{write_labeled_ply, LabeledVertex, PlyFormat};
use std::path::Path;

/// Viewing range of the sweep camera (metres).
pub const SWEEP_RANGE: f64 = 2.5;

/// Camera position of frame `t` of `frames`.
pub fn camera_position(room: [f64; 3], t: usize, frames: usize) -> [f64; 3] {
    let a = std::f64::consts::TAU * t as f64 / frames.max(1) as f64;
    [0.5 * room[0] + 0.3 * room[0] * a.cos(), 0.5 * room[1] + 0.3 * room[1] * a.sin(), 1.5]
}

/// `frames` sorted vertex-index sets, each containing the previous; the last is all vertices.
pub fn camera_sweep(scan: &SyntheticScan, frames: usize) -> Vec<Vec<usize>> {
    let frames = frames.max(1);
    let cams: Vec<[f64; 3]> = (0..frames).map(|t| camera_position(scan.room, t, frames)).collect();
    let first: Vec<usize> = scan
        .vertices
        .iter()
        .map(|v| {
            let p = v.position.map(|c| c as f64);
            cams.iter()
                .position(|c| (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>() <= SWEEP_RANGE * SWEEP_RANGE)
                .unwrap_or(frames - 1)
        })
        .collect();
    (0..frames).map(|t| (0..first.len()).filter(|&i| first[i] <= t).collect()).collect()
}

/// Writes `<root>/<scan_id>/sweep/frame-000NNN.ply` (NNN = frame index), each a labelled PLY of
/// the points seen so far.
pub fn write_sweep(root: &Path, scan: &SyntheticScan, frames: usize, format: PlyFormat) -> Result<(), SynthError> {
    let dir = root.join(&scan.scan_id).join("sweep");
    for (t, idx) in camera_sweep(scan, frames).iter().enumerate() {
        let verts: Vec<LabeledVertex> = idx.iter().map(|&i| scan.vertices[i]).collect();
        ksgn_plumbing::write_atomic_with(&dir.join(format!("frame-{t:06}.ply")), |w| {
            write_labeled_ply(w, &verts, format)
        })?;
    }
    Ok(())
}
