//! Small synthetic scans written in the real 3RScan / 3DSSG formats, for tests and benchmarks
//! (the project's full synthetic dataset is `ksgn-synth`). A scan is a room of axis-aligned boxes
//! (floor, walls, furniture) whose surfaces are sampled uniformly. Compiled for this crate's tests
//! and, for other crates, with the feature `fixtures`.

use crate::ply::{write_labeled_ply, LabeledVertex, PlyFormat};
use ksgn_vocab::formats::{
    RelationshipTuple, RelationshipsFile, ScanRelationships, SegGroup, SemSeg, Split, PLY_FILE, RELATIONSHIPS_FILE,
    SEMSEG_FILE,
};
use ksgn_vocab::{mapping_table, predicate_name};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io;
use std::path::Path;

/// One box-shaped object of a fixture scan.
#[derive(Debug, Clone)]
pub struct BoxObject {
    pub object_id: u16,
    pub label: String,
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Vertices sampled on its surface.
    pub points: usize,
}

impl BoxObject {
    pub fn new(object_id: u16, label: &str, min: [f32; 3], max: [f32; 3], points: usize) -> Self {
        BoxObject { object_id, label: label.to_string(), min, max, points }
    }
}

/// A fixture scan: its objects and relationship tuples.
#[derive(Debug, Clone)]
pub struct FixtureScan {
    pub scan_id: String,
    pub objects: Vec<BoxObject>,
    pub relationships: Vec<RelationshipTuple>,
}

/// A 3DSSG tuple with the predicate name of its id.
pub fn tuple(s: u32, o: u32, predicate_id: u8) -> RelationshipTuple {
    RelationshipTuple(s, o, predicate_id, predicate_name(predicate_id).unwrap_or("?").to_string())
}

/// Uniform points on the surface of a box (faces weighted by area).
pub fn box_surface(rng: &mut impl Rng, min: [f32; 3], max: [f32; 3], n: usize) -> Vec<[f32; 3]> {
    let d = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
    let areas = [d[1] * d[2], d[0] * d[2], d[0] * d[1]];
    let total: f32 = areas.iter().sum::<f32>() * 2.0;
    (0..n)
        .map(|_| {
            let mut p = [0f32; 3];
            for a in 0..3 {
                p[a] = min[a] + rng.gen::<f32>() * d[a];
            }
            if total > 0.0 {
                let mut t = rng.gen::<f32>() * total;
                let mut axis = 0;
                for (a, &ar) in areas.iter().enumerate() {
                    if t < 2.0 * ar {
                        axis = a;
                        break;
                    }
                    t -= 2.0 * ar;
                    axis = a;
                }
                p[axis] = if rng.gen::<bool>() { min[axis] } else { max[axis] };
            }
            p
        })
        .collect()
}

/// The labelled vertices of a scan: each object's surface points, plus `unlabelled` points
/// (objectId 0) spread over the room; ids of the 3RScan mapping table fill globalId/NYU40/….
pub fn scan_vertices(objects: &[BoxObject], unlabelled: usize, seed: u64) -> Vec<LabeledVertex> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for o in objects {
        let row = mapping_table().by_label(&o.label);
        let color = [rng.gen(), rng.gen(), rng.gen()];
        for position in box_surface(&mut rng, o.min, o.max, o.points) {
            out.push(LabeledVertex {
                position,
                color,
                object_id: o.object_id,
                global_id: row.map_or(0, |r| r.global_id),
                nyu40: row.map_or(0, |r| r.nyu40_id),
                eigen13: row.map_or(0, |r| r.eigen13_id),
                rio27: row.map_or(0, |r| r.rio27_id),
            });
        }
    }
    for _ in 0..unlabelled {
        let position = [rng.gen_range(0.0..6.0f32), rng.gen_range(0.0..5.0f32), rng.gen_range(0.0..2.5f32)];
        out.push(LabeledVertex { position, color: [128, 128, 128], ..Default::default() });
    }
    out
}

/// semseg.v2.json of a list of objects.
pub fn semseg_of(scan_id: &str, objects: &[BoxObject]) -> SemSeg {
    SemSeg {
        scan_id: scan_id.to_string(),
        seg_groups: objects
            .iter()
            .map(|o| SegGroup {
                id: o.object_id as u32,
                object_id: o.object_id as u32,
                label: o.label.clone(),
                segments: vec![],
                obb: None,
            })
            .collect(),
    }
}

/// Writes `<root>/<scan_id>/` (PLY in `format` and semseg.v2.json).
pub fn write_scan(root: &Path, scan: &FixtureScan, unlabelled: usize, format: PlyFormat, seed: u64) -> io::Result<()> {
    let dir = root.join(&scan.scan_id);
    std::fs::create_dir_all(&dir)?;
    let vertices = scan_vertices(&scan.objects, unlabelled, seed);
    let f = io::BufWriter::new(std::fs::File::create(dir.join(PLY_FILE))?);
    write_labeled_ply(f, &vertices, format)?;
    let semseg = serde_json::to_vec(&semseg_of(&scan.scan_id, &scan.objects)).map_err(io::Error::other)?;
    std::fs::write(dir.join(SEMSEG_FILE), semseg)
}

/// A furnished room of about `vertices` vertices: floor, 4 walls, and furniture (beds, tables,
/// chairs, cabinets, lamps, pillows, pictures, an unmapped "xbox") at seeded positions, with
/// support / proximity relationships as 3DSSG annotates them.
pub fn room_scan(scan_id: &str, vertices: usize, seed: u64) -> FixtureScan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let share = |f: f32| ((vertices as f32 * f) as usize).max(8);
    let mut objects = vec![
        BoxObject::new(1, "floor", [0.0, 0.0, -0.02], [6.0, 5.0, 0.0], share(0.25)),
        BoxObject::new(2, "wall", [0.0, 0.0, 0.0], [6.0, 0.05, 2.5], share(0.08)),
        BoxObject::new(3, "wall", [0.0, 4.95, 0.0], [6.0, 5.0, 2.5], share(0.08)),
        BoxObject::new(4, "wall", [0.0, 0.0, 0.0], [0.05, 5.0, 2.5], share(0.07)),
        BoxObject::new(5, "wall", [5.95, 0.0, 0.0], [6.0, 5.0, 2.5], share(0.07)),
    ];
    let mut rels = vec![];
    for w in 2..=5 {
        rels.push(tuple(w, 1, 1)); // wall supported by floor
    }
    let furniture = [
        ("bed", [2.0, 1.6, 0.5]),
        ("table", [1.2, 0.8, 0.75]),
        ("chair", [0.5, 0.5, 0.9]),
        ("chair", [0.5, 0.5, 0.9]),
        ("cabinet", [0.6, 0.5, 1.8]),
        ("nightstand", [0.45, 0.4, 0.5]),
        ("sofa", [1.8, 0.9, 0.8]),
        ("desk", [1.4, 0.7, 0.75]),
        ("xbox", [0.3, 0.3, 0.1]),
    ];
    let mut id = 6u16;
    let mut placed: Vec<(u16, [f32; 3], [f32; 3])> = Vec::new();
    for (label, size) in furniture {
        let x = rng.gen_range(0.1..(5.9 - size[0]));
        let y = rng.gen_range(0.1..(4.9 - size[1]));
        let (min, max) = ([x, y, 0.0], [x + size[0], y + size[1], size[2]]);
        objects.push(BoxObject::new(id, label, min, max, share(0.035)));
        rels.push(tuple(id as u32, 1, 15)); // standing on floor
        for &(other, omin, omax) in &placed {
            let gap = (0..2).map(|a| (omin[a] - max[a]).max(min[a] - omax[a])).fold(f32::MIN, f32::max);
            if gap < 0.5 {
                rels.push(tuple(id as u32, other as u32, 6)); // close by
                rels.push(tuple(other as u32, id as u32, 6));
            }
        }
        placed.push((id, min, max));
        id += 1;
    }
    // Items on furniture and walls.
    let (bed_min, bed_max) = (placed[0].1, placed[0].2);
    let pillow = BoxObject::new(
        id,
        "pillow",
        [bed_min[0] + 0.1, bed_min[1] + 0.1, bed_max[2]],
        [bed_min[0] + 0.6, bed_min[1] + 0.5, bed_max[2] + 0.15],
        share(0.01),
    );
    rels.push(tuple(id as u32, placed[0].0 as u32, 16)); // lying on bed
    objects.push(pillow);
    id += 1;
    let (t_min, t_max) = (placed[1].1, placed[1].2);
    objects.push(BoxObject::new(
        id,
        "lamp",
        [t_min[0] + 0.2, t_min[1] + 0.2, t_max[2]],
        [t_min[0] + 0.4, t_min[1] + 0.4, t_max[2] + 0.5],
        share(0.01),
    ));
    rels.push(tuple(id as u32, placed[1].0 as u32, 15)); // standing on table
    rels.push(tuple(id as u32, placed[1].0 as u32, 1)); // and supported by table (multi-label pair)
    id += 1;
    objects.push(BoxObject::new(id, "picture", [2.0, 0.05, 1.2], [2.8, 0.08, 1.8], share(0.01)));
    rels.push(tuple(id as u32, 2, 17)); // hanging on wall
    rels.push(tuple(id as u32, 2, 14)); // attached to wall (multi-label pair)
    FixtureScan { scan_id: scan_id.to_string(), objects, relationships: rels }
}

/// Writes a dataset root: `scans` room scans (split 60/20/20 by index into the split files),
/// `relationships.json`, and returns the scan ids.
pub fn write_dataset(
    root: &Path,
    scans: usize,
    vertices: usize,
    format: PlyFormat,
    seed: u64,
) -> io::Result<Vec<String>> {
    let rooms: Vec<FixtureScan> = (0..scans)
        .map(|i| {
            room_scan(&format!("fixture-{seed:04}-{i:04}"), vertices, seed.wrapping_mul(1000).wrapping_add(i as u64))
        })
        .collect();
    write_scans(root, &rooms, vertices / 20, format, seed)
}

/// Writes a dataset root of the given scans (each with `unlabelled` extra vertices), split
/// 60/20/20 by index (train, validation, test, in a cycle of five) into the split files, and
/// `relationships.json`; returns the scan ids.
pub fn write_scans(
    root: &Path,
    scans: &[FixtureScan],
    unlabelled: usize,
    format: PlyFormat,
    seed: u64,
) -> io::Result<Vec<String>> {
    std::fs::create_dir_all(root)?;
    let mut ids = Vec::new();
    let mut rels = Vec::new();
    let mut split_lists: [Vec<String>; 3] = Default::default();
    for (i, scan) in scans.iter().enumerate() {
        write_scan(root, scan, unlabelled, format, seed ^ (i as u64) << 8)?;
        rels.push(ScanRelationships {
            scan: scan.scan_id.clone(),
            split: None,
            objects: None,
            relationships: scan.relationships.clone(),
        });
        let split = match i % 5 {
            0..=2 => 0,
            3 => 1,
            _ => 2,
        };
        split_lists[split].push(scan.scan_id.clone());
        ids.push(scan.scan_id.clone());
    }
    let json = serde_json::to_vec(&RelationshipsFile { scans: rels }).map_err(io::Error::other)?;
    std::fs::write(root.join(RELATIONSHIPS_FILE), json)?;
    for (k, split) in Split::ALL.iter().enumerate() {
        std::fs::write(root.join(split.scans_file()), split_lists[k].join("\n") + "\n")?;
    }
    Ok(ids)
}

/// The stress scene of the resource bounds: `objects` cubes of 2 cm side on a line with 5.7 cm
/// pitch, `vertices` vertices in all. Each cube has 9 neighbours per side within 0.5 m (closest
/// points), so the paper's rule gives 2·(9·objects − 45) directed candidate edges: 5,310 for 300
/// cubes. Object k + 1 is "supported by" object k.
pub fn line_of_cubes(scan_id: &str, vertices: usize, objects: usize) -> FixtureScan {
    const PITCH: f32 = 0.057;
    const SIDE: f32 = 0.02;
    let labels = ["chair", "table", "box", "lamp", "shelf", "pillow"];
    let per = vertices / objects.max(1);
    let objects: Vec<BoxObject> = (0..objects)
        .map(|k| {
            let x = k as f32 * PITCH;
            let n = if k + 1 == objects { vertices - per * k } else { per };
            BoxObject::new(k as u16 + 1, labels[k % labels.len()], [x, 0.0, 0.0], [x + SIDE, SIDE, SIDE], n)
        })
        .collect();
    let relationships = (1..objects.len() as u32).map(|k| tuple(k + 1, k, 1)).collect();
    FixtureScan { scan_id: scan_id.to_string(), objects, relationships }
}

/// Writes a one-scan dataset root (`train_scans.txt`, `relationships.json`, binary PLY) of `scan`.
pub fn write_one_scan_dataset(root: &Path, scan: &FixtureScan, seed: u64) -> io::Result<()> {
    write_scan(root, scan, 0, PlyFormat::BinaryLittleEndian, seed)?;
    let rels = RelationshipsFile {
        scans: vec![ScanRelationships {
            scan: scan.scan_id.clone(),
            split: None,
            objects: None,
            relationships: scan.relationships.clone(),
        }],
    };
    std::fs::write(root.join(RELATIONSHIPS_FILE), serde_json::to_vec(&rels).map_err(io::Error::other)?)?;
    std::fs::write(root.join(Split::Train.scans_file()), format!("{}\n", scan.scan_id))
}
