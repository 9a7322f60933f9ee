//! Crate tests on fixtures written in the real formats.

use crate::cache::{decode_samples, encode_samples};
use crate::cache::{prepare, PreparedDataset};
use crate::config::{EdgeRule, PrepConfig};
use crate::fixture::{box_surface, room_scan, scan_vertices, tuple, write_dataset, write_scan, BoxObject};
use crate::ply::{parse_labeled_ply, read_labeled_ply, write_labeled_ply, LabeledVertex, PlyFormat, PlyReadOptions};
use crate::prep::*;
use crate::subgraph::{sample_subgraph, SubgraphConfig};
use crate::{PointCloud, PrepError};
use ksgn_vocab::formats::{RelationshipTuple, Split, PLY_FILE};
use ksgn_vocab::{SceneSample, Setting, CONTEXT_DIM};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::Digest;
use std::collections::HashMap;
use std::path::Path;

fn parse(text: &[u8]) -> Result<crate::ply::LabeledPly, crate::ply::PlyError> {
    parse_labeled_ply(text, Path::new("scan/test.ply"), &PlyReadOptions::default())
}

fn vertices() -> Vec<LabeledVertex> {
    (0..50)
        .map(|i| LabeledVertex {
            position: [i as f32 * 0.1 - 2.0, (i as f32).sin(), 1.0 / (i as f32 + 1.0)],
            color: [i as u8, 255 - i as u8, 7],
            object_id: (i % 4) as u16,
            global_id: 300 + i as u16,
            nyu40: (i % 40) as u8,
            eigen13: (i % 13) as u8,
            rio27: (i % 27) as u8,
        })
        .collect()
}

#[test]
fn ply_roundtrip_all_formats() {
    let v = vertices();
    for f in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
        let mut buf = Vec::new();
        write_labeled_ply(&mut buf, &v, f).unwrap();
        let read = parse(&buf).unwrap();
        assert_eq!(read.format, f);
        let c = read.cloud;
        assert_eq!(c.len(), v.len());
        for (i, x) in v.iter().enumerate() {
            assert_eq!(c.positions[i], x.position, "{f:?} vertex {i}");
            assert_eq!(c.colors.as_ref().unwrap()[i], x.color);
            assert_eq!(c.instances[i], x.object_id as u32);
            assert_eq!(c.global_id.as_ref().unwrap()[i], x.global_id as u32);
            assert_eq!(c.nyu40.as_ref().unwrap()[i], x.nyu40);
            assert_eq!(c.eigen13.as_ref().unwrap()[i], x.eigen13);
            assert_eq!(c.rio27.as_ref().unwrap()[i], x.rio27);
        }
    }
}

#[test]
fn ply_hand_written_ascii_any_order_extra_props_and_faces() {
    let text = "ply\r\nformat ascii 1.0\ncomment made by hand\nobj_info x\nelement vertex 3\n\
        property uint8 NYU40\nproperty double quality\nproperty float32 z\nproperty ushort objectId\n\
        property float x\nproperty list uchar int extra_list\nproperty float y\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
        element face 2\nproperty list uchar int vertex_indices\nend_header\n\
        5 0.25 3.5 7 1.5 2 9 9 -2.25 10 20 30\n\
        \n\
        6 1e3 -1e-2 0 0 0 0.125 0 0 0\r\n\
        7 -0 +4 65535 -3 1 4 5 6 7 8\n\
        3 0 1 2\n3 2 1 0\n";
    let c = parse(text.as_bytes()).unwrap().cloud;
    assert_eq!(c.positions, vec![[1.5, -2.25, 3.5], [0.0, 0.125, -0.01], [-3.0, 5.0, 4.0]]);
    assert_eq!(c.instances, vec![7, 0, 65535]);
    assert_eq!(c.colors.unwrap(), vec![[10, 20, 30], [0, 0, 0], [6, 7, 8]]);
    assert_eq!(c.nyu40.unwrap(), vec![5, 6, 7]);
    assert!(c.global_id.is_none());
}

#[test]
fn ply_binary_big_endian_other_types_and_label_fallback() {
    let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\n\
        property double z\nproperty int label\nproperty short extra\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for (p, id) in [([1.0f64, 2.0, 3.0], 4i32), ([-0.5, 0.25, 8.0], 9)] {
        for c in p {
            b.extend_from_slice(&c.to_be_bytes());
        }
        b.extend_from_slice(&id.to_be_bytes());
        b.extend_from_slice(&(-3i16).to_be_bytes());
    }
    b.push(3);
    for i in [0i32, 1, 1] {
        b.extend_from_slice(&i.to_be_bytes());
    }
    let read = parse(&b).unwrap();
    assert_eq!(read.instance_property, "label");
    assert_eq!(read.cloud.positions, vec![[1.0, 2.0, 3.0], [-0.5, 0.25, 8.0]]);
    assert_eq!(read.cloud.instances, vec![4, 9]);
    assert!(read.cloud.colors.is_none());
    // truncated binary: error with a byte offset
    let e = parse(&b[..b.len() - 3]).unwrap_err().to_string();
    assert!(e.contains("scan/test.ply") && e.contains("byte offset") && e.contains("truncated"), "{e}");
}

#[test]
fn ply_bad_inputs_name_file_and_position() {
    let head = |n: usize| {
        format!("ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar objectId\nend_header\n")
    };
    let body = "0 0 0 1\n1 1 1 2\n";
    let cases: Vec<(String, &str)> = vec![
        (head(3) + body, "line 11"),         // header count too large
        (head(1) + body, "line 10"),         // header count too small
        (head(usize::MAX) + body, "line 3"), // absurd count: header line, no allocation
        (head(usize::MAX).replace("ascii", "binary_little_endian") + "0123456789abcdef", "line 3"),
        (head(2) + "0 0 0 1\n1 x 1 2\n", "line 10"),   // non-numeric
        (head(2) + "0 0 0 1\n1 1 1 300\n", "line 10"), // out of range for uchar
        (head(2) + "0 0 0 1\n1 1 1\n", "line 10"),     // too few values
        (head(2).replace("uchar objectId", "uchar8 objectId") + body, "line 7"), // unknown type
        (head(2).replace("property float y\n", "") + body, "'y'"), // missing y
        (head(2).replace("objectId", "foo") + body, "instance property"), // no instance property
        ("plx\n".to_string(), "line 1"),
        (head(2).replace("end_header\n", ""), "end_header"),
        (head(2).replace("ascii", "utf8"), "line 2"),
    ];
    for (text, want) in cases {
        let e = parse(text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("scan/test.ply") && e.contains(want), "expected '{want}' in: {e}\n{text}");
    }
    // NaN / Inf coordinates: counted skip
    let read = parse((head(3) + "0 0 0 1\nnan 1 1 2\n2 inf 2 3\n").as_bytes()).unwrap();
    assert_eq!(read.cloud.len(), 1);
    assert_eq!(read.nonfinite_skipped, 2);
    let at: Vec<_> = read.nonfinite_vertices.iter().map(|v| (v.index, v.pos)).collect();
    assert_eq!(at, vec![(1, crate::ply::PlyPosition::Line(10)), (2, crate::ply::PlyPosition::Line(11))]);
    // io error names the file
    let e = read_labeled_ply(Path::new("/nonexistent/x.ply"), &PlyReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/x.ply"), "{e}");
    // the vertex cap: refused on the header's element line, at the cap accepted
    let capped = |max| PlyReadOptions { max_vertices: Some(max), ..Default::default() };
    let two = head(2) + body;
    let e = parse_labeled_ply(two.as_bytes(), Path::new("scan/test.ply"), &capped(1)).unwrap_err().to_string();
    assert!(e.contains("scan/test.ply") && e.contains("line 3") && e.contains("--max-vertices"), "{e}");
    assert_eq!(parse_labeled_ply(two.as_bytes(), Path::new("scan/test.ply"), &capped(2)).unwrap().cloud.len(), 2);
}

fn labels(pairs: &[(u32, &str)]) -> HashMap<u32, String> {
    pairs.iter().map(|(i, l)| (*i, l.to_string())).collect()
}

/// Points, colours and instance ids of a set of boxes.
fn cloud(objects: &[BoxObject], seed: u64) -> (Vec<[f32; 3]>, Vec<[u8; 3]>, Vec<u32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut p, mut c, mut i) = (vec![], vec![], vec![]);
    for o in objects {
        for q in box_surface(&mut rng, o.min, o.max, o.points) {
            p.push(q);
            c.push([o.object_id as u8 * 20, 100, 200]);
            i.push(o.object_id as u32);
        }
    }
    (p, c, i)
}

/// The builder's sample (no part cache) of points, optional colours and instance ids.
fn sample_of(
    scan_id: &str,
    points: &[[f32; 3]],
    colors: Option<&[[u8; 3]]>,
    instances: &[u32],
    labels: Option<&HashMap<u32, String>>,
    relationships: &[RelationshipTuple],
    cfg: &PrepConfig,
) -> Result<(SceneSample, ScanSkips), PrepError> {
    let cloud = PointCloud::new(points.to_vec(), colors.map(<[_]>::to_vec), instances.to_vec());
    let prepared = SampleBuilder::new(cfg)?.build(scan_id, &cloud, &GroundTruth { labels, relationships })?;
    Ok((prepared.sample, prepared.skips))
}

fn edge_set(s: &SceneSample) -> Vec<[u32; 2]> {
    s.edges.iter().map(|e| [s.object_ids[e[0] as usize], s.object_ids[e[1] as usize]]).collect()
}

#[test]
fn both_edge_rules_on_a_hand_made_layout() {
    // A [0,1]³; B 0.3 m right of A; C 0.9 m right of B; D diagonal from A: AABB gap 0.4 m on x and y,
    // but the closest points are ≥ √(0.4² + 0.4²) ≈ 0.57 m apart.
    let objects = [
        BoxObject::new(1, "chair", [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 3000),
        BoxObject::new(2, "table", [1.3, 0.0, 0.0], [2.0, 1.0, 1.0], 3000),
        BoxObject::new(3, "bed", [2.9, 0.0, 0.0], [3.5, 1.0, 1.0], 3000),
        BoxObject::new(4, "lamp", [-1.4, 1.4, 0.0], [-0.4, 2.0, 1.0], 3000),
    ];
    let (p, _, i) = cloud(&objects, 1);
    let l = labels(&[(1, "chair"), (2, "table"), (3, "bed"), (4, "lamp")]);
    let run = |rule| {
        let cfg = PrepConfig { edge_rule: rule, points_per_object: 16, points_per_union: 16, ..Default::default() };
        edge_set(&sample_of("layout", &p, None, &i, Some(&l), &[], &cfg).unwrap().0)
    };
    assert_eq!(run(EdgeRule::Distance { max_m: 0.5 }), vec![[1, 2], [2, 1]]);
    assert_eq!(run(EdgeRule::BBoxOverlap { margin_m: 0.5 }), vec![[1, 2], [1, 4], [2, 1], [2, 3], [3, 2], [4, 1]]);
    assert_eq!(run(EdgeRule::Distance { max_m: 1.0 }), vec![[1, 2], [1, 4], [2, 1], [2, 3], [3, 2], [4, 1]]);
    assert_eq!(run(EdgeRule::BBoxOverlap { margin_m: 0.1 }), Vec::<[u32; 2]>::new());
}

#[test]
fn union_masks_targets_and_skips() {
    let objects = [
        BoxObject::new(1, "table", [0.0, 0.0, 0.0], [1.0, 1.0, 0.8], 2000),
        BoxObject::new(2, "chair", [1.4, 0.0, 0.0], [1.9, 0.5, 0.9], 1000),
        BoxObject::new(3, "xbox", [1.1, 0.1, 0.0], [1.3, 0.3, 0.1], 200), // unmapped, between them
        BoxObject::new(4, "lamp", [0.2, 0.2, 0.8], [0.4, 0.4, 1.2], 300),
        BoxObject::new(5, "cup", [5.0, 5.0, 0.0], [5.1, 5.1, 0.1], 4), // too few points
        BoxObject::new(6, "plant", [8.0, 0.0, 0.0], [8.5, 0.5, 1.0], 100), // no semseg entry
    ];
    let (p, col, i) = cloud(&objects, 2);
    let l = labels(&[(1, "table"), (2, "chair"), (3, "xbox"), (4, "lamp"), (5, "cup"), (7, "wall")]);
    let rels = vec![
        tuple(4, 1, 15),                                // lamp standing on table
        tuple(4, 1, 1),                                 // lamp supported by table (multi-label)
        tuple(4, 1, 1),                                 // duplicate
        tuple(2, 1, 6),                                 // chair close by table
        tuple(2, 4, 2),                                 // chair left of lamp: not a candidate pair
        tuple(3, 1, 6),                                 // xbox: not a node
        tuple(1, 1, 1),                                 // self
        RelationshipTuple(2, 1, 15, "lying on".into()), // id/name disagree
    ];
    let cfg = PrepConfig { use_rgb: true, points_per_object: 32, points_per_union: 64, ..Default::default() };
    let (s, skips) = sample_of("masks", &p, Some(&col), &i, Some(&l), &rels, &cfg).unwrap();
    s.check_shapes().unwrap();
    assert_eq!(s.object_ids, vec![1, 2, 4]);
    let o160 = Setting::O160R26.labels();
    let cls = |n: &str| o160.class_of_label(n).unwrap() as i64;
    assert_eq!(s.object_labels, vec![cls("table"), cls("chair"), cls("lamp")]);
    assert_eq!(s.channels, 6);
    assert_eq!(edge_set(&s), vec![[1, 2], [1, 4], [2, 1], [4, 1]]);
    assert_eq!(skips.objects_unmapped_label, 1);
    assert_eq!(skips.objects_too_few_points, 1);
    assert_eq!(skips.objects_without_semseg, 1);
    assert_eq!(skips.semseg_objects_without_points, 1);
    assert_eq!(skips.relationships_dangling, 0);
    assert_eq!(skips.relationships_object_not_node, 1);
    assert_eq!(skips.relationships_self, 1);
    assert_eq!(skips.relationships_name_mismatch, 1);
    assert_eq!(skips.relationships_duplicate, 1);
    assert_eq!(skips.triplets_not_candidate, 1);
    // multi-hot targets: edge (lamp → table) has standing on + supported by
    let r = s.n_predicates;
    let k = s.edges.iter().position(|e| *e == [2, 0]).unwrap();
    let on: Vec<usize> = (0..r).filter(|&j| s.predicate_targets[k * r + j] == 1.0).collect();
    assert_eq!(on, vec![o160.predicate_index(1).unwrap(), o160.predicate_index(15).unwrap()]);
    let k_rev = s.edges.iter().position(|e| *e == [0, 2]).unwrap();
    assert!(s.predicate_targets[k_rev * r..(k_rev + 1) * r].iter().all(|&v| v == 0.0));
    assert!(s.gt_triplets.contains(&[1, 2, o160.predicate_index(2).unwrap() as u32]));
    // union masks of edge (chair → table): mask channel 6; subject points inside the chair box
    let (pu, cu) = (s.points_per_union, s.channels + 1);
    let k = s.edges.iter().position(|e| *e == [1, 0]).unwrap();
    let u = &s.union_points[k * cu * pu..(k + 1) * cu * pu];
    let mean = &s.union_context[k * CONTEXT_DIM..k * CONTEXT_DIM + 3];
    let mut counts = [0usize; 3];
    for j in 0..pu {
        let m = u[6 * pu + j];
        let q = [u[j] + mean[0], u[pu + j] + mean[1], u[2 * pu + j] + mean[2]];
        // mask 0 = other scene points inside the union box: the xbox, or the lamp's lowest part
        let owners: Vec<&BoxObject> = match m as i32 {
            1 => vec![&objects[1]],
            2 => vec![&objects[0]],
            0 => vec![&objects[2], &objects[3]],
            _ => panic!("mask {m}"),
        };
        counts[m as usize] += 1;
        let inside = |o: &BoxObject| (0..3).all(|a| q[a] >= o.min[a] - 1e-4 && q[a] <= o.max[a] + 1e-4);
        assert!(owners.into_iter().any(inside), "mask {m} point {q:?}");
        let red = u[3 * pu + j];
        assert!((-1.0..=1.0).contains(&red));
    }
    assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
    // xyz of the union is zero-mean
    for a in 0..3 {
        let m: f32 = u[a * pu..(a + 1) * pu].iter().sum::<f32>() / pu as f32;
        assert!(m.abs() < 1e-4);
    }
    // object points on the unit sphere, centred
    let (c, pp) = (s.channels, s.points_per_object);
    for n in 0..s.n_objects() {
        let o = &s.object_points[n * c * pp..(n + 1) * c * pp];
        let max_norm =
            (0..pp).map(|j| (o[j].powi(2) + o[pp + j].powi(2) + o[2 * pp + j].powi(2)).sqrt()).fold(0.0, f32::max);
        assert!((max_norm - 1.0).abs() < 1e-5);
    }
    // edge descriptor = subject − object of the contexts
    let e0 = s.edges[0];
    let ds = &s.object_context[e0[0] as usize * 11..][..11];
    let dob = &s.object_context[e0[1] as usize * 11..][..11];
    assert!((s.edge_descriptor[0] - (ds[0] - dob[0])).abs() < 1e-6);
    assert!((s.edge_descriptor[9] - (ds[9] / dob[9]).ln()).abs() < 1e-4);

    // O27R7: only support predicates survive, labels are RIO27 ids − 1
    let cfg27 = PrepConfig { setting: Setting::O27R7, ..cfg.clone() };
    let (s27, sk27) = sample_of("masks", &p, Some(&col), &i, Some(&l), &rels, &cfg27).unwrap();
    assert_eq!(s27.n_predicates, 7);
    assert_eq!(sk27.relationships_not_in_setting, 3); // close by (twice), left
    assert_eq!(s27.gt_triplets.len(), 2);
    // prediction without labels: every instance with enough points, label −1
    let (sp, _) = sample_of("masks", &p, Some(&col), &i, None, &[], &cfg).unwrap();
    assert_eq!(sp.object_ids, vec![1, 2, 3, 4, 6]);
    assert!(sp.object_labels.iter().all(|&c| c == -1));
    // bad inputs are errors, not panics
    assert!(sample_of("bad", &p, None, &i[1..], Some(&l), &[], &PrepConfig::default()).is_err());
    assert!(sample_of("bad", &p, None, &i, Some(&l), &[], &cfg).is_err()); // rgb missing
    let mut pn = p.clone();
    pn[3][1] = f32::NAN;
    assert!(sample_of("bad", &pn, None, &i, Some(&l), &[], &PrepConfig::default()).is_err());
    let bad_cfg = PrepConfig { edge_rule: EdgeRule::Distance { max_m: 0.0 }, ..Default::default() };
    assert!(sample_of("bad", &p, None, &i, Some(&l), &[], &bad_cfg).is_err());
    // ... and objects with too few points, when the builder refuses them
    let e = SampleBuilder::new(&cfg)
        .unwrap()
        .too_few_points(TooFewPoints::Error)
        .build("masks", &PointCloud::new(p, Some(col), i), &GroundTruth { labels: Some(&l), relationships: &rels })
        .unwrap_err();
    assert!(matches!(e, PrepError::TooFewPoints { object_id: 5, n_points: 4, .. }), "{e}");
    assert!(e.to_string().contains("object 5 has 4 points"), "{e}");
}

/// The part cache changes nothing: a builder that reuses parts gives the sample (and skips and
/// geometry) of one that does not, bit for bit, on the same scan again, after an object moved and
/// with the points in another order.
#[test]
fn part_cache_gives_the_sample_of_a_fresh_builder() {
    let scan = room_scan("cached", 6000, 4);
    let vertices = scan_vertices(&scan.objects, 300, 2);
    let cloud = PointCloud::new(
        vertices.iter().map(|v| v.position).collect(),
        Some(vertices.iter().map(|v| v.color).collect()),
        vertices.iter().map(|v| v.object_id as u32).collect(),
    );
    let labels: HashMap<u32, String> = scan.objects.iter().map(|o| (o.object_id as u32, o.label.clone())).collect();
    let truth = GroundTruth { labels: Some(&labels), relationships: &scan.relationships };
    for cfg in [
        PrepConfig { points_per_object: 32, points_per_union: 64, ..Default::default() },
        PrepConfig { use_rgb: true, edge_rule: EdgeRule::BBoxOverlap { margin_m: 0.3 }, seed: 9, ..Default::default() },
        PrepConfig { max_points_per_scan: Some(5000), max_edges_per_scan: Some(10), ..Default::default() },
    ] {
        let fresh = |c: &PointCloud| SampleBuilder::new(&cfg).unwrap().build("cached", c, &truth).unwrap();
        let same = |a: &PreparedScan, b: &PreparedScan| {
            assert_eq!(a.sample, b.sample);
            assert_eq!(a.skips, b.skips);
            assert_eq!(a.geometry, b.geometry);
        };
        let want = fresh(&cloud);
        assert!(want.sample.n_edges() > 0 && !want.sample.gt_triplets.is_empty());
        assert_eq!((want.reuse.objects_reused, want.reuse.edges_reused), (0, 0));
        let mut cached = SampleBuilder::new(&cfg).unwrap().with_part_cache();
        let first = cached.build("cached", &cloud, &truth).unwrap();
        same(&first, &want);
        assert_eq!(first.reuse, want.reuse);
        let again = cached.build("cached", &cloud, &truth).unwrap();
        same(&again, &want);
        assert_eq!(again.reuse.objects_reused, again.reuse.objects_total);
        assert_eq!(again.reuse.edges_reused, again.reuse.edges_total);
        // One object moved: only its part is made again.
        let moved_id = want.sample.object_ids[1];
        let mut moved = cloud.clone();
        for (p, &id) in moved.positions.iter_mut().zip(&moved.instances) {
            if id == moved_id {
                p[2] += 0.01;
            }
        }
        let after = cached.build("cached", &moved, &truth).unwrap();
        same(&after, &fresh(&moved));
        assert_eq!(after.reuse.objects_reused, after.reuse.objects_total - 1);
        // Another point order (the vertex cap keeps points by index, so only without it).
        if cfg.max_points_per_scan.is_none() {
            let mut rev = moved.clone();
            rev.positions.reverse();
            rev.colors.as_mut().unwrap().reverse();
            rev.instances.reverse();
            let reversed = cached.build("cached", &rev, &truth).unwrap();
            same(&reversed, &after);
            assert_eq!(reversed.reuse.objects_reused, reversed.reuse.objects_total);
        }
    }
}

#[test]
fn ascii_and_binary_scans_give_identical_samples() {
    let dir = tempfile::tempdir().unwrap();
    let scan = room_scan("scan-a", 6000, 3);
    let cfg = PrepConfig { seed: 11, ..Default::default() };
    let mut samples = vec![];
    for (k, f) in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian].into_iter().enumerate()
    {
        let root = dir.path().join(k.to_string());
        write_scan(&root, &scan, 300, f, 5).unwrap();
        let rels = ksgn_vocab::formats::ScanRelationships {
            scan: scan.scan_id.clone(),
            split: None,
            objects: None,
            relationships: scan.relationships.clone(),
        };
        let (s, skips) = sample_scan(&root.join("scan-a"), Some(&rels), &cfg).unwrap();
        assert_eq!(skips.objects_unmapped_label, 1); // the xbox
        samples.push(s);
    }
    assert!(samples[0].n_edges() > 10 && !samples[0].gt_triplets.is_empty());
    assert_eq!(samples[0], samples[1]);
    assert_eq!(samples[0], samples[2]);
    // a different seed changes the sampling, the same seed repeats it
    let root = dir.path().join("0");
    let again = sample_scan(&root.join("scan-a"), None, &cfg).unwrap().0;
    assert_eq!(again.object_points, samples[0].object_points);
    let other = sample_scan(&root.join("scan-a"), None, &PrepConfig { seed: 12, ..cfg }).unwrap().0;
    assert_ne!(other.object_points, samples[0].object_points);
}

/// The bytes of a few scans' samples, pinned (first 8 bytes of the SHA-256 of their `.samples`
/// encoding, from before the sample builder was unified). A change of the sampling on purpose
/// bumps the cache format version and these digests; any other change is a bug.
#[test]
fn sample_bytes_are_pinned() {
    let dir = tempfile::tempdir().unwrap();
    let scan = room_scan("scan-a", 8000, 3);
    write_scan(dir.path(), &scan, 500, PlyFormat::BinaryLittleEndian, 5).unwrap();
    let rels = ksgn_vocab::formats::ScanRelationships {
        scan: scan.scan_id.clone(),
        split: None,
        objects: None,
        relationships: scan.relationships.clone(),
    };
    let caps =
        PrepConfig { max_edges_per_scan: Some(2), max_points_per_scan: Some(5000), seed: 3, ..Default::default() };
    for (cfg, want) in [
        (PrepConfig::default(), "44ea57c2725e2d63"),
        (PrepConfig { use_rgb: true, ..Default::default() }, "31c07aaffec43bcb"),
        (PrepConfig { edge_rule: EdgeRule::BBoxOverlap { margin_m: 0.5 }, ..Default::default() }, "e472d6e6a4a1fd65"),
        (caps, "097e20b1cd58687d"),
    ] {
        let (s, _) = sample_scan(&dir.path().join("scan-a"), Some(&rels), &cfg).unwrap();
        let digest = sha2::Sha256::digest(encode_samples(&[s]));
        assert_eq!(hex::encode(&digest[..8]), want, "{cfg:?}");
    }
}

#[test]
fn prepare_caches_rebuilds_and_counts_bad_scans() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let ids = write_dataset(&root, 6, 3000, PlyFormat::BinaryLittleEndian, 1).unwrap();
    // corrupt one scan: truncated binary PLY
    let bad = root.join(&ids[1]).join(PLY_FILE);
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() - 5]).unwrap();
    // one listed scan has an empty folder
    let mut train = std::fs::read_to_string(root.join("train_scans.txt")).unwrap();
    train.push_str("empty-scan\n");
    std::fs::write(root.join("train_scans.txt"), train).unwrap();
    std::fs::create_dir(root.join("empty-scan")).unwrap();

    let cache = dir.path().join("cache");
    let cfg = PrepConfig { points_per_object: 32, points_per_union: 32, ..Default::default() };
    let ds = prepare(&root, &cfg, &cache, false).unwrap();
    assert!(!ds.summary.from_cache);
    assert_eq!(ds.summary.scans_skipped["unreadable PLY"], 1);
    assert_eq!(ds.summary.scans_skipped["missing PLY"], 1);
    assert!(ds.summary.skip_examples.iter().any(|m| m.contains(PLY_FILE) && m.contains("byte offset")));
    let text = ds.summary.to_string();
    assert!(text.contains("unreadable PLY: 1") && text.contains("train"), "{text}");
    let train = ds.load_split(Split::Train).unwrap();
    assert_eq!(train.len(), ds.summary.splits["train"].scans_used);
    assert_eq!(train.len(), 3); // ids 0, 2 (1 is corrupt) + …
                                // the cached sample equals a direct sample of the same scan
    let rels = crate::readers::read_relationships(&root.join("relationships.json")).unwrap();
    let r0 = rels.scans.iter().find(|r| r.scan == ids[0]).unwrap();
    assert_eq!(train[0], sample_scan(&root.join(&ids[0]), Some(r0), &cfg).unwrap().0);
    // second run: from cache, same content
    let again = prepare(&root, &cfg, &cache, false).unwrap();
    assert!(again.summary.from_cache);
    assert_eq!(again.dir, ds.dir);
    assert_eq!(again.load_split(Split::Train).unwrap(), train);
    let reopened = PreparedDataset::open(&ds.dir).unwrap();
    assert_eq!(reopened.config, cfg);
    // changed settings → a new cache
    let cfg2 = PrepConfig { edge_rule: EdgeRule::BBoxOverlap { margin_m: 0.5 }, ..cfg.clone() };
    let ds2 = prepare(&root, &cfg2, &cache, false).unwrap();
    assert!(!ds2.summary.from_cache);
    assert_ne!(ds2.dir, ds.dir);
    // changed data → rebuilt
    std::fs::write(&bad, &bytes).unwrap();
    let ds3 = prepare(&root, &cfg, &cache, false).unwrap();
    assert!(!ds3.summary.from_cache);
    assert_eq!(ds3.summary.splits["train"].scans_used, 4);
    // no temporary folders left behind
    let leftovers: Vec<_> = std::fs::read_dir(&cache)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    // a folder without manifest is not a cache; a truncated samples file is an error
    assert!(PreparedDataset::open(dir.path()).is_err());
    let enc = encode_samples(&train);
    assert_eq!(decode_samples(&enc, Path::new("x.samples")).unwrap(), train);
    let e = decode_samples(&enc[..enc.len() - 3], Path::new("x.samples")).unwrap_err().to_string();
    assert!(e.contains("x.samples") && e.contains("byte offset"), "{e}");
}

#[test]
fn prepare_without_split_files_uses_3rscan_json() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let ids = write_dataset(&root, 2, 2000, PlyFormat::Ascii, 2).unwrap();
    for s in Split::ALL {
        std::fs::remove_file(root.join(s.scans_file())).unwrap();
    }
    let e = prepare(&root, &PrepConfig::default(), &dir.path().join("c"), false).unwrap_err().to_string();
    assert!(e.contains("3RScan.json"), "{e}");
    let scenes =
        format!(r#"[{{"reference": "{}", "type": "validation", "scans": [{{"reference": "{}"}}]}}]"#, ids[0], ids[1]);
    std::fs::write(root.join("3RScan.json"), scenes).unwrap();
    let ds = prepare(&root, &PrepConfig::default(), &dir.path().join("c"), false).unwrap();
    assert_eq!(ds.summary.splits["validation"].scans_used, 2);
    assert_eq!(ds.load_split(Split::Validation).unwrap().len(), 2);
    // no scene of type train: using the train split names 3RScan.json
    let e = ds.load_split(Split::Train).unwrap_err();
    assert!(matches!(e, PrepError::EmptySplit { split: "train", listed: 0, .. }), "{e}");
    assert!(e.to_string().starts_with(&format!("{}: the train split", root.join("3RScan.json").display())), "{e}");
}

/// A scan in two split files, or in 3RScan.json both under train and test, is refused with
/// both places; so is a split file naming a scan that has no folder.
#[test]
fn list_scans_refuses_scans_listed_twice_or_missing() {
    use crate::cache::list_scans;
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let ids = write_dataset(&root, 5, 500, PlyFormat::Ascii, 3).unwrap();
    assert_eq!(list_scans(&root).unwrap().len(), 5);
    let (train, test) = (root.join("train_scans.txt"), root.join("test_scans.txt"));
    let original = std::fs::read_to_string(&train).unwrap();

    // ids[4] is the test scan (line 1 of test_scans.txt); train lists it again as line 4
    std::fs::write(&train, format!("{original}{}\n", ids[4])).unwrap();
    let e = list_scans(&root).unwrap_err().to_string();
    let want = format!("scan {} is listed twice: {}:4 and {}:1", ids[4], train.display(), test.display());
    assert!(e.contains(&want), "{e}\nwanted {want}");

    std::fs::write(&train, format!("{original}# a comment\nno-such-scan\n")).unwrap();
    let e = list_scans(&root).unwrap_err();
    assert!(matches!(&e, PrepError::MissingScan { scan, .. } if scan == "no-such-scan"), "{e}");
    assert!(e.to_string().starts_with(&format!("{}:5: scan no-such-scan does not exist", train.display())), "{e}");

    for s in Split::ALL {
        std::fs::remove_file(root.join(s.scans_file())).unwrap();
    }
    let scenes = format!(
        r#"[{{"reference": "{0}", "type": "train", "scans": [{{"reference": "{1}"}}]}},
            {{"reference": "{2}", "type": "test", "scans": [{{"reference": "{1}"}}]}}]"#,
        ids[0], ids[1], ids[2]
    );
    std::fs::write(root.join("3RScan.json"), scenes).unwrap();
    let e = list_scans(&root).unwrap_err().to_string();
    let f = root.join("3RScan.json");
    let want = format!(
        "scan {} is listed twice: {1} [0].scans[0].reference and {1} [1].scans[0].reference",
        ids[1],
        f.display()
    );
    assert!(e.contains(&want), "{e}\nwanted {want}");
}

/// An empty split is fine until a command uses it: then the split file is named, with the
/// count of scans it lists (none usable).
#[test]
fn an_empty_split_is_an_error_when_used() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let ids = write_dataset(&root, 4, 500, PlyFormat::Ascii, 4).unwrap();
    let cfg = PrepConfig { points_per_object: 16, points_per_union: 16, ..Default::default() };
    // 4 scans: 3 train, 1 validation, none in test
    let ds = prepare(&root, &cfg, &dir.path().join("c"), false).unwrap();
    assert_eq!(ds.load_split(Split::Train).unwrap().len(), 3);
    let e = ds.load_split(Split::Test).unwrap_err().to_string();
    let want = format!("{}: the test split has no usable scan (0 listed)", root.join("test_scans.txt").display());
    assert!(e.starts_with(&want), "{e}");
    // a validation scan that cannot be used: listed, still empty
    std::fs::remove_file(root.join(&ids[3]).join(PLY_FILE)).unwrap();
    let ds = prepare(&root, &cfg, &dir.path().join("c"), false).unwrap();
    let e = ds.load_split(Split::Validation).unwrap_err().to_string();
    assert!(e.contains("validation_scans.txt: the validation split has no usable scan (1 listed)"), "{e}");
}

#[test]
fn subgraph_sampling_keeps_fields_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let scan = room_scan("sub", 5000, 9);
    write_scan(dir.path(), &scan, 100, PlyFormat::BinaryLittleEndian, 1).unwrap();
    let rels = ksgn_vocab::formats::ScanRelationships {
        scan: "sub".into(),
        split: None,
        objects: None,
        relationships: scan.relationships.clone(),
    };
    let cfg = PrepConfig {
        points_per_object: 8,
        points_per_union: 8,
        edge_rule: EdgeRule::BBoxOverlap { margin_m: 0.5 },
        ..Default::default()
    };
    let (full, _) = sample_scan(&dir.path().join("sub"), Some(&rels), &cfg).unwrap();
    let sc = SubgraphConfig { max_nodes: 6, max_edges: 10, ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..20 {
        let s = sample_subgraph(&full, &sc, &mut rng);
        s.check_shapes().unwrap();
        assert!(s.n_objects() <= 6 && s.n_objects() >= 1);
        assert!(s.n_edges() <= 10);
        for (k, e) in s.edges.iter().enumerate() {
            let (so, oo) = (s.object_ids[e[0] as usize], s.object_ids[e[1] as usize]);
            let fk = full
                .edges
                .iter()
                .position(|f| full.object_ids[f[0] as usize] == so && full.object_ids[f[1] as usize] == oo)
                .unwrap();
            assert_eq!(s.union_context[k * 11..(k + 1) * 11], full.union_context[fk * 11..(fk + 1) * 11]);
            let r = s.n_predicates;
            assert_eq!(s.predicate_targets[k * r..(k + 1) * r], full.predicate_targets[fk * r..(fk + 1) * r]);
        }
        for t in &s.gt_triplets {
            let (so, oo) = (s.object_ids[t[0] as usize], s.object_ids[t[1] as usize]);
            let fs = full.object_ids.iter().position(|&x| x == so).unwrap() as u32;
            let fo = full.object_ids.iter().position(|&x| x == oo).unwrap() as u32;
            assert!(full.gt_triplets.contains(&[fs, fo, t[2]]));
        }
    }
    let a = sample_subgraph(&full, &sc, &mut ChaCha8Rng::seed_from_u64(1));
    let b = sample_subgraph(&full, &sc, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(a, b);
    let all = sample_subgraph(
        &full,
        &SubgraphConfig { seeds: 50, hops: 10, max_nodes: 100, max_edges: 10_000, drop_edge: 0.0 },
        &mut rng,
    );
    assert_eq!(all.n_objects(), full.n_objects());
    assert_eq!(all, full);
}

/// Label side of the real 3DSSG training annotations: per-predicate counts after filtering,
/// against an independent computation over the raw JSON.
#[test]
#[ignore = "needs ../shared/data (3DSSG relationships_train.json)"]
fn shared_data_real_3dssg_predicate_counts_per_setting() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/3dssg/relationships_train.json");
    let file = crate::readers::read_relationships(&path).unwrap();
    let raw: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let names: Vec<&str> = ksgn_vocab::RELATIONSHIPS_TXT.lines().map(str::trim).collect();
    for setting in Setting::ALL {
        let ls = setting.labels();
        let (counts, _) = subset_predicate_counts(&file, setting);
        // independent: raw JSON values, a set of seen (s, o, p) per sub-graph
        let mut want: HashMap<u64, usize> = HashMap::new();
        for entry in raw["scans"].as_array().unwrap() {
            let objects = entry["objects"].as_object().unwrap();
            let kept = |id: &serde_json::Value| -> bool {
                let key = match id {
                    serde_json::Value::String(s) => s.clone(),
                    v => v.to_string(),
                };
                objects.get(&key).and_then(|l| ls.class_of_label(l.as_str().unwrap())).is_some()
            };
            let num = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| v.as_str().unwrap().parse().unwrap());
            let mut seen = std::collections::HashSet::new();
            for t in entry["relationships"].as_array().unwrap() {
                let t = t.as_array().unwrap();
                let (s, o, p) = (num(&t[0]), num(&t[1]), num(&t[2]));
                let name_ok = names.get(p as usize) == Some(&t[3].as_str().unwrap());
                if name_ok
                    && ls.predicate_ids.contains(&(p as u8))
                    && s != o
                    && kept(&t[0])
                    && kept(&t[1])
                    && seen.insert((s, o, p))
                {
                    *want.entry(p).or_default() += 1;
                }
            }
        }
        let total: usize = counts.iter().sum();
        assert!(total > 1000, "{setting}: {total}");
        for (k, &pid) in ls.predicate_ids.iter().enumerate() {
            assert_eq!(counts[k], want.get(&(pid as u64)).copied().unwrap_or(0), "{setting} {}", ls.predicate_name(k));
        }
        eprintln!("{setting}: {total} tuples kept; {:?}", ls.predicate_ids.iter().zip(&counts).collect::<Vec<_>>());
    }
}

/// Each defect is a record with its tuple's index; what the setting leaves out (an object outside
/// it, a predicate outside it) is only counted.
#[test]
fn filter_relationships_records_each_defect_with_its_index() {
    use crate::drops::{DropKind, RelationshipDrop};
    let ls = Setting::O27R7.labels();
    let tuples = vec![
        tuple(2, 1, 1),                                      // kept
        RelationshipTuple(2, 1, 14, "supported by".into()),  // 14 is "attached to"
        RelationshipTuple(2, 1, 200, "supported by".into()), // no predicate 200
        tuple(1, 1, 1),                                      // self
        tuple(2, 99, 1),                                     // 99 is not in the scan
        tuple(3, 1, 1),                                      // 3 is in the scan, not a node
        tuple(2, 1, 1),                                      // a repeat of the first
    ];
    let node_of = |id: u32| [1, 2].iter().position(|&n| n == id);
    let (kept, skips, dropped, left_out) = filter_relationships(&tuples, node_of, |id| (1..=3).contains(&id), ls);
    assert_eq!(kept.len(), 1);
    use crate::drops::{LeftOut, LeftOutKind};
    assert_eq!(
        left_out,
        [
            LeftOut::relationship(LeftOutKind::ObjectNotNode, 3, 5),
            LeftOut::relationship(LeftOutKind::DuplicateRelationship, 2, 6)
        ]
    );
    assert_eq!(skips.relationships_duplicate, 1);
    let d = |index, kind| RelationshipDrop { index, kind };
    assert_eq!(
        dropped,
        vec![
            d(1, DropKind::PredicateIdMismatch { id_names: Some("attached to".into()) }),
            d(2, DropKind::PredicateIdMismatch { id_names: None }),
            d(3, DropKind::SelfRelationship),
            d(4, DropKind::MissingObject { object_id: 99 }),
        ]
    );
    assert_eq!((skips.relationships_name_mismatch, skips.relationships_self), (2, 1));
    assert_eq!((skips.relationships_dangling, skips.relationships_object_not_node), (1, 1));
}

/// A one-scan dataset whose tuples are the room's plus `extra`; returns the root, the scan id
/// and the index of the first extra tuple.
fn dataset_with_extra_tuples(
    dir: &Path,
    extra: &[RelationshipTuple],
    keep_valid: bool,
) -> (std::path::PathBuf, String, usize) {
    let root = dir.join("data");
    let mut scan = room_scan("drops", 3000, 5);
    if !keep_valid {
        scan.relationships.clear();
    }
    let first = scan.relationships.len();
    scan.relationships.extend(extra.iter().cloned());
    crate::fixture::write_one_scan_dataset(&root, &scan, 5).unwrap();
    (root, scan.scan_id, first)
}

fn small_cfg() -> PrepConfig {
    PrepConfig { points_per_object: 16, points_per_union: 16, ..Default::default() }
}

/// The summary names each dropped record (file, scan, array index, ids, names, action), the
/// report in the cache has them all, and a strict run refuses with the first.
#[test]
fn prepare_names_dropped_records_and_strict_refuses_them() {
    use crate::cache::prepare_with;
    use crate::drops::{DropAction, DropKind, DropPolicy, PrepReport, RecordPosition, REPORT_FILE};
    let dir = tempfile::tempdir().unwrap();
    let extra = [RelationshipTuple(2, 1, 14, "supported by".into()), tuple(2, 99, 1)];
    let (root, scan, first) = dataset_with_extra_tuples(dir.path(), &extra, true);
    let cache = dir.path().join("c");
    let strict = DropPolicy { strict: true, ..Default::default() };
    let e = prepare_with(&root, &small_cfg(), &cache, false, strict).unwrap_err();
    let rels_file = root.join("relationships.json");
    let want =
        format!("{}: scan {scan}: scans[0].relationships[{first}] [2, 1, 14, \"supported by\"]", rels_file.display());
    assert!(matches!(e, PrepError::Dropped { count: 2, .. }) && e.to_string().contains(&want), "{e}\nwanted {want}");
    assert!(!cache.exists(), "a refused run writes nothing");

    let ds = prepare(&root, &small_cfg(), &cache, false).unwrap();
    let s = &ds.summary;
    assert_eq!(s.dropped, 2);
    let r = &s.first_dropped[1];
    assert_eq!((r.file.as_path(), r.scan.as_str()), (rels_file.as_path(), scan.as_str()));
    assert_eq!(r.position, RecordPosition::Relationship { entry: 0, index: first + 1 });
    assert_eq!(r.kind, DropKind::MissingObject { object_id: 99 });
    let v = r.relationship.as_ref().unwrap();
    assert_eq!((v.subject, v.object, v.predicate_id, v.predicate_name.as_str()), (2, 99, 1, "supported by"));
    assert_eq!(r.action, DropAction::Dropped);
    let printed = s.to_string();
    let report = ds.dir.join(REPORT_FILE);
    assert!(printed.contains(&format!("dropped records: 2 (all in {})", report.display())), "{printed}");
    assert!(printed.contains(&format!("{want}: predicate id names \"attached to\"; dropped")), "{printed}");
    let written: PrepReport = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(written.dropped, s.first_dropped);
    // the reused cache is checked again under the strict policy
    assert!(matches!(prepare_with(&root, &small_cfg(), &cache, false, strict), Err(PrepError::Dropped { .. })));
}

/// Every drop the summary counts is named in `prep-report.json` with its scan and object (a
/// relationship also with its file position): the room's xbox, a label outside the setting, and
/// its tuple; a repeated tuple; pairs that are not candidates. `--strict` still passes (these
/// are the setting's choices, not defects).
#[test]
fn prep_report_names_every_counted_left_out() {
    use crate::cache::prepare_with;
    use crate::drops::{DropPolicy, LeftOutKind, PrepReport, RecordPosition, REPORT_FILE};
    let dir = tempfile::tempdir().unwrap();
    let (root, scan, first) = dataset_with_extra_tuples(dir.path(), &[tuple(2, 1, 1)], true);
    let strict = DropPolicy { strict: true, ..Default::default() };
    let ds = prepare_with(&root, &small_cfg(), &dir.path().join("c"), false, strict).unwrap();
    let report: PrepReport = serde_json::from_slice(&std::fs::read(ds.dir.join(REPORT_FILE)).unwrap()).unwrap();
    let k = &ds.summary.skips;
    assert_eq!((k.objects_unmapped_label, k.relationships_duplicate), (1, 1), "the fixture has both");
    let records = |reason: &str| {
        report.left_out.iter().filter(|r| serde_json::to_value(&r.kind).unwrap()["reason"] == reason).count()
    };
    let capped =
        |f: fn(&LeftOutKind) -> Option<usize>| report.left_out.iter().filter_map(|r| f(&r.kind)).sum::<usize>();
    for (count, reason) in [
        (k.objects_without_semseg, "object_without_semseg"),
        (k.objects_unmapped_label, "object_label_outside_setting"),
        (k.objects_too_few_points, "object_too_few_points"),
        (k.semseg_objects_without_points, "semseg_object_without_points"),
        (k.relationships_not_in_setting, "predicate_outside_setting"),
        (k.relationships_object_not_node, "object_not_node"),
        (k.relationships_duplicate, "duplicate_relationship"),
        (k.triplets_not_candidate, "triplet_not_candidate"),
        (k.scans_without_relationships, "no_relationships_entry"),
    ] {
        assert_eq!(records(reason), count, "{reason}: {:?}", report.left_out);
    }
    let vertices = capped(|k| if let LeftOutKind::VerticesOverCap { count } = k { Some(*count) } else { None });
    let edges = capped(|k| if let LeftOutKind::EdgesOverCap { count } = k { Some(*count) } else { None });
    assert_eq!((vertices, edges), (k.vertices_over_cap, k.edges_over_cap));
    let xbox =
        report.left_out.iter().find(|r| r.kind == LeftOutKind::ObjectLabelOutsideSetting { label: "xbox".into() });
    let xbox = xbox.expect("the xbox is named");
    assert_eq!((xbox.scan.as_str(), xbox.object_id.is_some()), (scan.as_str(), true));
    let not_node = report.left_out.iter().find(|r| r.kind == LeftOutKind::ObjectNotNode).expect("the xbox's tuple");
    assert_eq!(not_node.object_id, xbox.object_id);
    let repeat = report.left_out.iter().find(|r| r.kind == LeftOutKind::DuplicateRelationship).unwrap();
    assert_eq!(repeat.position, Some(RecordPosition::Relationship { entry: 0, index: first }));
    assert_eq!(repeat.file.as_deref(), Some(root.join("relationships.json").as_path()));
    assert!(report.dropped.is_empty());
}

/// A strict run over valid data reuses the cache of a default run: the policy is not in the key.
#[test]
fn strict_over_valid_data_reuses_the_same_cache() {
    use crate::cache::prepare_with;
    use crate::drops::{DropPolicy, PrepReport, REPORT_FILE};
    let dir = tempfile::tempdir().unwrap();
    let (root, _, _) = dataset_with_extra_tuples(dir.path(), &[], true);
    let cache = dir.path().join("c");
    let ds = prepare(&root, &small_cfg(), &cache, false).unwrap();
    assert_eq!(ds.summary.dropped, 0);
    let written: PrepReport = serde_json::from_slice(&std::fs::read(ds.dir.join(REPORT_FILE)).unwrap()).unwrap();
    assert!(written.dropped.is_empty());
    let strict = prepare_with(&root, &small_cfg(), &cache, false, DropPolicy { strict: true, ..Default::default() });
    let strict = strict.unwrap();
    assert!(strict.summary.from_cache);
    assert_eq!(strict.dir, ds.dir);
}

/// A scan losing more than half of its relationships is refused by default, with the file, the
/// scan, the count and the first record; accepted (and printed) with `allow_lossy`.
#[test]
fn a_scan_losing_most_relationships_is_refused_by_default() {
    use crate::cache::prepare_with;
    use crate::drops::DropPolicy;
    let dir = tempfile::tempdir().unwrap();
    // 40-predicate-release style: ids that disagree with this label set's names
    let extra = [
        tuple(2, 1, 1),
        RelationshipTuple(2, 1, 14, "supported by".into()),
        RelationshipTuple(3, 1, 15, "attached to".into()),
    ];
    let (root, scan, _) = dataset_with_extra_tuples(dir.path(), &extra, false);
    let cache = dir.path().join("c");
    let e = prepare(&root, &small_cfg(), &cache, false).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PrepError::LossyScan { n_lossy: 1, .. }), "{msg}");
    let file = root.join("relationships.json");
    assert!(msg.contains(&format!("scan {scan} loses 2 of its 3 relationships")), "{msg}");
    assert!(msg.contains(&format!("{}: scan {scan}: scans[0].relationships[1]", file.display())), "{msg}");
    let allow = DropPolicy { allow_lossy: true, ..Default::default() };
    let ds = prepare_with(&root, &small_cfg(), &cache, false, allow).unwrap();
    assert_eq!(ds.summary.lossy_scans, 1);
    assert!(ds.summary.to_string().contains("(accepted): 1"), "{}", ds.summary);
    // the accepted cache is refused again by a default run
    assert!(matches!(prepare(&root, &small_cfg(), &cache, false), Err(PrepError::LossyScan { .. })));
}

/// Merged 3DSSG_subset files: a record names the file and entry its tuple came from.
#[test]
fn dropped_records_of_merged_subset_files_name_their_file_and_entry() {
    use crate::drops::RecordPosition;
    use ksgn_vocab::formats::{RelationshipsFile, ScanRelationships};
    let dir = tempfile::tempdir().unwrap();
    let (root, scan, _) = dataset_with_extra_tuples(dir.path(), &[], true);
    let full = root.join("relationships.json");
    let mut file: RelationshipsFile = serde_json::from_slice(&std::fs::read(&full).unwrap()).unwrap();
    std::fs::remove_file(&full).unwrap();
    let entry = |relationships| ScanRelationships { scan: scan.clone(), split: Some(0), objects: None, relationships };
    std::fs::write(root.join("relationships_train.json"), serde_json::to_vec(&file).unwrap()).unwrap();
    file.scans = vec![entry(vec![tuple(2, 1, 1)]), entry(vec![tuple(1, 2, 1), tuple(4, 4, 1)])];
    let second = root.join("relationships_validation.json");
    std::fs::write(&second, serde_json::to_vec(&file).unwrap()).unwrap();
    let ds = prepare(&root, &small_cfg(), &dir.path().join("c"), false).unwrap();
    assert_eq!(ds.summary.dropped, 1);
    let r = &ds.summary.first_dropped[0];
    assert_eq!(r.file, second);
    assert_eq!(r.position, RecordPosition::Relationship { entry: 1, index: 1 });
}

/// The annotation files moved to a separate root (`DatasetRoots`) key the cache as they did in
/// the one root (renames keep name, size and time), so the samples are found again; and they
/// are the same samples.
#[test]
fn separate_annotation_root_keys_and_prepares_as_one_root() {
    use crate::cache::{cache_key, list_scans, DatasetRoots};
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("one");
    write_dataset(&root, 5, 500, crate::ply::PlyFormat::Ascii, 4).unwrap();
    let cfg = PrepConfig { points_per_object: 16, points_per_union: 16, ..PrepConfig::default() };
    let one = prepare(&root, &cfg, &t.path().join("cache"), false).unwrap();
    let key = cache_key(&root, &cfg, &list_scans(&root).unwrap(), &mut Default::default());
    let annotations = t.path().join("3DSSG");
    std::fs::create_dir_all(&annotations).unwrap();
    for split in Split::ALL {
        std::fs::rename(root.join(split.scans_file()), annotations.join(split.scans_file())).unwrap();
    }
    let rel = ksgn_vocab::formats::RELATIONSHIPS_FILE;
    std::fs::rename(root.join(rel), annotations.join(rel)).unwrap();
    assert!(list_scans(&root).is_err(), "the scans root alone has no splits any more");
    let roots = DatasetRoots::new(&root, Some(&annotations));
    assert_eq!(cache_key(&roots, &cfg, &list_scans(&roots).unwrap(), &mut Default::default()), key);
    let two = prepare(&roots, &cfg, &t.path().join("cache"), false).unwrap();
    assert!(two.summary.from_cache && two.dir == one.dir, "{:?}", two.summary);
    let fresh = prepare(&roots, &cfg, &t.path().join("cache-2"), false).unwrap();
    for split in Split::ALL {
        assert_eq!(fresh.load_split(split).unwrap(), one.load_split(split).unwrap());
    }
}

/// A rescan listed in `3RScan.json` with its transform is prepared in its reference scan's frame:
/// a copy of a scan as its rescan, translated by `3RScan.json` by (10, −20, 5) m, has its
/// objects' centroids (context slots 0–2) moved by that much and its sizes unchanged; prep
/// without the transform leaves the copy where the reference is.
#[test]
fn rescans_are_moved_into_their_reference_frame() {
    use ksgn_vocab::formats::{RelationshipsFile, Rescan, SceneEntry, SCENES_FILE};
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("data");
    let ids = write_dataset(&root, 5, 800, crate::ply::PlyFormat::Ascii, 6).unwrap();
    let (reference, rescan) = (ids[0].clone(), "fixture-rescan".to_string());
    std::fs::create_dir_all(root.join(&rescan)).unwrap();
    for f in [PLY_FILE, ksgn_vocab::formats::SEMSEG_FILE] {
        std::fs::copy(root.join(&reference).join(f), root.join(&rescan).join(f)).unwrap();
    }
    let train = root.join(Split::Train.scans_file());
    let listed = std::fs::read_to_string(&train).unwrap();
    std::fs::write(&train, format!("{listed}{rescan}\n")).unwrap();
    let rel_path = root.join(ksgn_vocab::formats::RELATIONSHIPS_FILE);
    let mut rels: RelationshipsFile = serde_json::from_slice(&std::fs::read(&rel_path).unwrap()).unwrap();
    let mut copy = rels.scans.iter().find(|s| s.scan == reference).unwrap().clone();
    copy.scan = rescan.clone();
    rels.scans.push(copy);
    std::fs::write(&rel_path, serde_json::to_vec(&rels).unwrap()).unwrap();
    let shift = [10.0f32, -20.0, 5.0];
    let mut m = [0.0f64; 16];
    (0..4).for_each(|i| m[5 * i] = 1.0);
    m[12..15].copy_from_slice(&shift.map(f64::from));
    let scenes = |transform| {
        vec![SceneEntry {
            reference: reference.clone(),
            split: "train".into(),
            scans: vec![Rescan { reference: rescan.clone(), transform }],
        }]
    };
    let cfg = PrepConfig { points_per_object: 64, points_per_union: 16, ..PrepConfig::default() };
    let contexts = |transform: Option<[f64; 16]>, cache: &str| {
        std::fs::write(root.join(SCENES_FILE), serde_json::to_vec(&scenes(transform)).unwrap()).unwrap();
        let ds = prepare(&root, &cfg, &t.path().join(cache), false).unwrap();
        let samples = ds.load_split(Split::Train).unwrap();
        let of = |id: &str| samples.iter().find(|s| s.scan_id == id).unwrap().object_context.clone();
        (of(&reference), of(&rescan))
    };
    for (transform, cache, expected) in [(Some(m), "aligned", shift), (None, "as-is", [0.0; 3])] {
        let (a, b) = contexts(transform, cache);
        assert_eq!(a.len(), b.len());
        for (o, (ca, cb)) in a.chunks(CONTEXT_DIM).zip(b.chunks(CONTEXT_DIM)).enumerate() {
            for k in 0..3 {
                let moved = cb[k] - ca[k];
                assert!((moved - expected[k]).abs() < 0.5, "{cache}: object {o} centroid axis {k} moved {moved}");
            }
            for k in 6..9 {
                assert!((cb[k] - ca[k]).abs() < 0.5, "{cache}: object {o} size axis {k} changed");
            }
        }
    }
}

/// The cache key is the inputs' content: a copy of the dataset elsewhere (new modification
/// times) finds the same prepared samples, and an edited file does not. (An edit that keeps both
/// size and modification time is not seen, as with make or cargo: the memo trusts them.)
#[test]
fn cache_key_follows_content_not_modification_times() {
    fn copy(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                copy(&p, &to.join(e.file_name()));
            } else {
                std::fs::copy(&p, to.join(e.file_name())).unwrap();
            }
        }
    }
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("a");
    let ids = write_dataset(&root, 5, 400, crate::ply::PlyFormat::Ascii, 8).unwrap();
    let cfg = PrepConfig { points_per_object: 16, points_per_union: 16, ..PrepConfig::default() };
    let cache = t.path().join("cache");
    let first = prepare(&root, &cfg, &cache, false).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let copied = t.path().join("b");
    copy(&root, &copied);
    let again = prepare(&copied, &cfg, &cache, false).unwrap();
    assert!(again.summary.from_cache && again.dir == first.dir, "a copy keys as the original");
    assert!(cache.join(crate::cache::FINGERPRINTS_FILE).exists());
    // One byte changed in place (same size): the content differs, so does the key.
    let ply = copied.join(&ids[0]).join(PLY_FILE);
    let mut bytes = std::fs::read(&ply).unwrap();
    let last = bytes.len() - 2;
    bytes[last] = if bytes[last] == b'1' { b'2' } else { b'1' };
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&ply, &bytes).unwrap();
    let edited = prepare(&copied, &cfg, &cache, false).unwrap();
    assert_ne!(edited.dir, first.dir, "edited content: a new key");
}
