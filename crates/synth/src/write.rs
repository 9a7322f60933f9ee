//! On-disk layout, exactly as 3RScan + 3DSSG (docs/reference-implementations.md §1):
//! * per scan `<root>/<scan_id>/labels.instances.annotated.v2.ply` (ascii by default, vertex
//!   properties x y z red green blue objectId globalId NYU40 Eigen13 RIO27) and `semseg.v2.json`
//!   (one segGroup per object: id = objectId, label, obb of the construction box, segments = [id]);
//! * at the root `objects.json`, `relationships.json` (scan, objects id → label, tuples with the
//!   27-predicate ids), `classes.txt` (the 160 classes), `relationships.txt` (27 predicates),
//!   `3RScan.json` (one reference scene per scan with its `type`), and
//!   `{train,validation,test}_scans.txt`.
//!
//! Every file is written atomically (`ksgn_plumbing`).

use crate::{SynthError, SyntheticScan};
use ksgn_plumbing::write_atomic_with;
use ksgn_pointcloud::ply::{write_labeled_ply, PlyFormat};
use ksgn_vocab::formats::*;
use std::path::Path;

/// Writes through `ksgn_plumbing::write_atomic_if_changed`: a rerun of `ksgn synth` (or of the
/// study) on a complete dataset leaves unchanged files and their modification times alone.
pub fn write_if_changed(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    ksgn_plumbing::write_atomic_if_changed(path, bytes)?;
    Ok(())
}

fn json<T: serde::Serialize>(v: &T) -> Vec<u8> {
    let mut s = serde_json::to_vec(v).expect("records serialise");
    s.push(b'\n');
    s
}

/// The semseg record of a scan (obb = construction box in the scan frame; normalizedAxes = the
/// object's rotated x, y, z axes, row after row).
pub fn semseg_of(scan: &SyntheticScan) -> SemSeg {
    let seg_groups = scan
        .objects
        .iter()
        .map(|o| {
            let r = scan.frame.rule_object(o);
            let (ax, ay) = crate::shapes::rotate_xy(r.yaw, 1.0, 0.0);
            let (bx, by) = crate::shapes::rotate_xy(r.yaw, 0.0, 1.0);
            SegGroup {
                id: o.id,
                object_id: o.id,
                label: o.label.clone(),
                segments: vec![o.id],
                obb: Some(Obb {
                    centroid: r.centre(),
                    axes_lengths: o.size,
                    normalized_axes: [ax, ay, 0.0, bx, by, 0.0, 0.0, 0.0, 1.0],
                }),
            }
        })
        .collect();
    SemSeg { scan_id: scan.scan_id.clone(), seg_groups }
}

/// Whether a scan folder already holds a complete scan (the semseg is written last).
pub fn scan_complete(dir: &Path) -> bool {
    dir.join(PLY_FILE).is_file() && dir.join(SEMSEG_FILE).is_file()
}

/// The object ids of a written scan's `semseg.v2.json`.
pub fn semseg_object_ids(dir: &Path) -> Result<std::collections::BTreeSet<u32>, SynthError> {
    let path = dir.join(SEMSEG_FILE);
    let text =
        std::fs::read_to_string(&path).map_err(|e| SynthError::Io { path: path.display().to_string(), source: e })?;
    let semseg: SemSeg = serde_json::from_str(&text).map_err(|e| SynthError::Json {
        file: path.display().to_string(),
        line: e.line(),
        column: e.column(),
        msg: e.to_string(),
    })?;
    Ok(semseg.seg_groups.iter().map(|g| g.object_id).collect())
}

/// Vertex count from a PLY header.
pub fn ply_vertex_count(dir: &Path) -> Option<usize> {
    use std::io::BufRead;
    let f = std::fs::File::open(dir.join(PLY_FILE)).ok()?;
    for line in std::io::BufReader::new(f).lines().take(30) {
        let line = line.ok()?;
        if let Some(n) = line.strip_prefix("element vertex ") {
            return n.trim().parse().ok();
        }
    }
    None
}

/// Writes the PLY, then the semseg, of one scan.
pub fn write_scan(dir: &Path, scan: &SyntheticScan, format: PlyFormat) -> Result<(), SynthError> {
    write_atomic_with(&dir.join(PLY_FILE), |w| write_labeled_ply(w, &scan.vertices, format))?;
    write_if_changed(&dir.join(SEMSEG_FILE), &json(&semseg_of(scan)))
}

/// The dataset-level files.
pub fn write_dataset_files(root: &Path, scans: &[SyntheticScan]) -> Result<(), SynthError> {
    let table = crate::shapes::shape_table();
    let objects = ObjectsFile {
        scans: scans
            .iter()
            .map(|s| ScanObjects {
                scan: s.scan_id.clone(),
                objects: s
                    .objects
                    .iter()
                    .map(|o| {
                        let row = ksgn_vocab::mapping_table().by_label(&o.label);
                        let c = table.get(&o.label).map_or([0; 3], |r| r.color);
                        ObjectRecord {
                            id: o.id.to_string(),
                            global_id: row.map_or(String::new(), |r| r.global_id.to_string()),
                            label: o.label.clone(),
                            ply_color: format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2]),
                            nyu40: row.map_or(String::new(), |r| r.nyu40_id.to_string()),
                            eigen13: row.map_or(String::new(), |r| r.eigen13_id.to_string()),
                            rio27: row.map_or(String::new(), |r| r.rio27_id.to_string()),
                            attributes: Default::default(),
                        }
                    })
                    .collect(),
            })
            .collect(),
    };
    write_if_changed(&root.join(OBJECTS_FILE), &json(&objects))?;
    let rels = RelationshipsFile {
        scans: scans
            .iter()
            .map(|s| ScanRelationships {
                scan: s.scan_id.clone(),
                split: None,
                objects: Some(s.objects.iter().map(|o| (o.id.to_string(), o.label.clone())).collect()),
                relationships: s.relationships.clone(),
            })
            .collect(),
    };
    write_if_changed(&root.join(RELATIONSHIPS_FILE), &json(&rels))?;
    let scenes: ScenesFile = scans
        .iter()
        .map(|s| SceneEntry { reference: s.scan_id.clone(), split: s.split.name().to_string(), scans: Vec::new() })
        .collect();
    write_if_changed(&root.join(SCENES_FILE), &json(&scenes))?;
    let mut classes = ksgn_vocab::classes160().join("\n");
    classes.push('\n');
    write_if_changed(&root.join(CLASSES_FILE), classes.as_bytes())?;
    let mut preds = ksgn_vocab::predicates().join("\n");
    preds.push('\n');
    write_if_changed(&root.join(PREDICATES_FILE), preds.as_bytes())?;
    for split in Split::ALL {
        let mut ids: String = scans.iter().filter(|s| s.split == split).map(|s| format!("{}\n", s.scan_id)).collect();
        if ids.is_empty() {
            ids = String::new();
        }
        write_if_changed(&root.join(split.scans_file()), ids.as_bytes())?;
    }
    Ok(())
}
