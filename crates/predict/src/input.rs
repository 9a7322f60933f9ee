//! Scan input: a 3RScan scan folder (`<scan>/labels.instances.annotated.v2.ply`) or a bare PLY
//! with x, y, z (rgb optional) and a per-vertex instance id property (name configurable).
//! Read through the workspace reader `ksgn_pointcloud::ply`.

use crate::error::{PredictError, Result};
use crate::prep::{PrepConfig, ScanPoints};
use ksgn_pointcloud::ply::{read_labeled_ply, LabeledCloud, PlyReadOptions};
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

/// Reads a scan folder or bare PLY with the instance property and vertex cap of `cfg`.
pub fn read_scan(scan: &Path, cfg: &PrepConfig) -> Result<ScanPoints> {
    let ply = scan_ply_path(scan)?;
    let cloud = read_cloud(&ply, cfg)?;
    if cloud.is_empty() {
        // A scan (unlike one frame of a sweep) without a single vertex has nothing to predict on.
        return Err(PredictError::PlyLine {
            path: ply,
            line: cloud.vertex_line,
            msg: match cloud.nonfinite_skipped {
                0 => "the vertex element is empty: no object to predict on".to_string(),
                n => format!("all {n} vertices have a NaN / infinite coordinate: no object to predict on"),
            },
        });
    }
    Ok(points_of(cloud, &scan_id_of(scan)))
}

/// Reads one PLY (a frame of a sweep, a bare scan) under a given scan id.
pub fn read_ply_as(ply: &Path, scan_id: &str, cfg: &PrepConfig) -> Result<ScanPoints> {
    Ok(points_of(read_cloud(ply, cfg)?, scan_id))
}

fn read_cloud(ply: &Path, cfg: &PrepConfig) -> Result<LabeledCloud> {
    Ok(read_labeled_ply(
        ply,
        &PlyReadOptions {
            instance_property: cfg.instance_property.clone(),
            max_vertices: Some(cfg.limits.max_vertices),
        },
    )?)
}

fn points_of(cloud: LabeledCloud, scan_id: &str) -> ScanPoints {
    ScanPoints {
        scan_id: scan_id.to_string(),
        positions: cloud.positions,
        colors: cloud.colors,
        instances: cloud.instance,
    }
}
