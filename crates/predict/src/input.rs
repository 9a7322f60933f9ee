//! Scan input: a 3RScan scan folder (`<scan>/labels.instances.annotated.v2.ply`) or a bare PLY
//! with x, y, z (rgb optional) and a per-vertex instance id property (name configurable).
//! Read through the workspace reader `ksgn_pointcloud::ply`.

use crate::error::{PredictError, Result};
use ksgn_pointcloud::config::PrepConfig;
use ksgn_pointcloud::ply::{read_labeled_ply, LabeledPly, PlyReadOptions};
use ksgn_pointcloud::PointCloud;
use ksgn_vocab::formats::PLY_FILE;
use std::path::{Path, PathBuf};

/// The PLY file of a scan argument: the folder's labelled PLY, or the file itself.
pub fn scan_ply_path(scan: &Path) -> Result<PathBuf> {
    if scan.is_dir() {
        let p = scan.join(PLY_FILE);
        if p.is_file() {
            return Ok(p);
        }
    } else if scan.is_file() && scan.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply")) {
        return Ok(scan.to_path_buf());
    }
    Err(PredictError::NotAScan { path: scan.to_path_buf(), ply: PLY_FILE })
}

/// Scan id of a scan argument: the folder name, or the PLY's file stem.
pub fn scan_id_of(scan: &Path) -> String {
    let name = if scan.is_dir() { scan.file_name() } else { scan.file_stem() };
    name.map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "scan".into())
}

/// Reads a scan folder or bare PLY with the instance property and vertex cap of `cfg` (its scan
/// id is [`scan_id_of`]).
pub fn read_scan(scan: &Path, cfg: &PrepConfig) -> Result<PointCloud> {
    let ply = scan_ply_path(scan)?;
    let read = read_ply_file(&ply, cfg)?;
    if read.cloud.is_empty() {
        // A scan (unlike one frame of a sweep) without a single vertex has nothing to predict on.
        return Err(PredictError::PlyLine {
            path: ply,
            line: read.vertex_line,
            msg: match read.nonfinite_skipped {
                0 => "the vertex element is empty: no object to predict on".to_string(),
                n => format!("all {n} vertices have a NaN / infinite coordinate: no object to predict on"),
            },
        });
    }
    Ok(read.cloud)
}

/// Reads one PLY (a frame of a sweep, a bare scan); an empty one is an empty cloud.
pub fn read_ply(ply: &Path, cfg: &PrepConfig) -> Result<PointCloud> {
    Ok(read_ply_file(ply, cfg)?.cloud)
}

fn read_ply_file(ply: &Path, cfg: &PrepConfig) -> Result<LabeledPly> {
    Ok(read_labeled_ply(
        ply,
        &PlyReadOptions {
            instance_property: cfg.instance_property.clone(),
            max_vertices: Some(cfg.limits.max_vertices),
        },
    )?)
}
