//! The scanner's walk as it happens, for the online (incremental) prediction mode: the vertices
//! measured up to each frame.
//!
//! Every vertex of a scanned room keeps the frame of [`crate::scanner`]'s walk that first
//! measured it ([`SyntheticScan::first_seen`]). Sweep frame t of `frames` holds the vertices first
//! measured in the first (t + 1) / `frames` of the walk, so the sets grow monotonically and the
//! last holds all vertices. A scan without a walk (the probe's) is complete from the first frame.

use crate::{scanner, SynthError, SyntheticScan};
use ksgn_pointcloud::ply::{write_labeled_ply, LabeledVertex, PlyFormat};
use std::path::Path;

/// `frames` sorted vertex-index sets, each containing the previous; the last is all vertices.
pub fn camera_sweep(scan: &SyntheticScan, frames: usize) -> Vec<Vec<usize>> {
    let frames = frames.max(1);
    let n = scan.vertices.len();
    (0..frames)
        .map(|t| {
            if t + 1 == frames || scan.first_seen.len() != n {
                return (0..n).collect();
            }
            // Walk frames [0, end) are seen by sweep frame t.
            let end = ((t + 1) * scanner::FRAMES).div_ceil(frames);
            (0..n).filter(|&i| (scan.first_seen[i] as usize) < end).collect()
        })
        .collect()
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
