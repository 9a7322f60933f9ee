//! Tests on small data made here (a few scans of ~4k vertices).

use super::*;
use crate::rules::{support_kind, SupportKind};
use crate::shapes::shape_table;
use ksgn_pointcloud::ply::{read_labeled_ply, PlyReadOptions};
use ksgn_pointcloud::readers;
use ksgn_vocab::formats::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet, HashMap};

fn tiny_cfg(scans: usize, seed: u64) -> SynthConfig {
    SynthConfig { scans, seed, target_vertices: 4000, ..SynthConfig::preset("small").unwrap() }
}

#[test]
fn shape_table_covers_exactly_the_160_classes_and_the_mapping() {
    let t = shape_table();
    let labels: Vec<&str> = t.rows().iter().map(|r| r.label.as_str()).collect();
    let classes: Vec<&str> = ksgn_vocab::classes160().iter().map(|s| s.as_str()).collect();
    assert_eq!(labels, classes);
    for l in classes {
        let row = ksgn_vocab::mapping_table().by_label(l).unwrap_or_else(|| panic!("{l} not in mapping table"));
        assert!(row.global_id > 0);
    }
}

#[test]
fn embedded_statistics_are_valid() {
    let s = SceneStatistics::embedded();
    assert_eq!(s.classes.len(), 160);
    assert_eq!(s.predicate_counts.len(), 27);
}

#[test]
#[ignore = "needs ../shared/data (3DSSG relationships_train.json)"]
fn shared_data_embedded_statistics_equal_a_refit_of_the_source() {
    let src =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/3dssg/relationships_train.json");
    assert_eq!(fit_statistics(&src).unwrap(), SceneStatistics::embedded());
}

fn write_json(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const TINY: &str = r#"{"scans":[
 {"scan":"s1","split":1,"objects":{"1":"floor","2":"wall","3":"chair","4":"chair","5":"table"},
  "relationships":[[3,1,15,"standing on"],[5,1,15,"standing on"],[3,4,2,"left"],[2,1,14,"attached to"]]},
 {"scan":"s1","split":2,"objects":{"5":"table","6":"lamp","1":"floor"},
  "relationships":[[6,5,15,"standing on"],[5,1,15,"standing on"]]},
 {"scan":"s2","split":1,"objects":{"1":"floor","2":"pillow","3":"bed"},
  "relationships":[[2,3,16,"lying on"],[3,1,15,"standing on"]]}]}"#;

#[test]
fn fit_merges_subgraphs_per_scan() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_json(dir.path(), "rel.json", TINY);
    let s = fit_statistics(&p).unwrap();
    assert_eq!((s.n_scans, s.n_subgraphs, s.n_objects), (2, 3, 9));
    // duplicate [5,1,15] across splits counted once
    assert_eq!(s.n_tuples, 7);
    assert_eq!(s.predicate_counts[15], 4);
    let chair = s.classes.iter().find(|c| c.label == "chair").unwrap();
    assert_eq!((chair.n_objects, chair.n_scans, chair.n_unsupported), (2, 1, 1));
    assert_eq!(chair.supports, vec![stats::SupportOption { predicate: 15, parent: "floor".into(), count: 1 }]);
    assert_eq!(s.objects_per_scan, vec![[3, 1], [6, 1]]);
    let back = dir.path().join("stats.json");
    s.save(&back).unwrap();
    assert_eq!(SceneStatistics::load(&back).unwrap(), s);
}

#[test]
fn bad_inputs_name_file_and_entry() {
    let dir = tempfile::tempdir().unwrap();
    let missing = SceneStatistics::load(&dir.path().join("nope.json")).unwrap_err().to_string();
    assert!(missing.contains("nope.json"), "{missing}");
    let p = write_json(dir.path(), "bad.json", "{\"version\": 1,\n \"source\": }");
    let e = SceneStatistics::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.json:2:"), "{e}");
    let mut s = SceneStatistics::embedded();
    s.classes[3].label = "spaceship".into();
    let p = dir.path().join("unknown.json");
    std::fs::write(&p, serde_json::to_string(&s).unwrap()).unwrap();
    let e = SceneStatistics::load(&p).unwrap_err().to_string();
    assert!(e.contains("unknown.json") && e.contains("classes[3]") && e.contains("spaceship"), "{e}");
    // blueprints: unknown class, no objects map
    let bp = write_json(
        dir.path(),
        "bp.json",
        r#"{"scans":[{"scan":"x","objects":{"1":"floor","7":"dragon"},"relationships":[]}]}"#,
    );
    let cfg = SynthConfig { blueprints: Some(bp), ..tiny_cfg(1, 0) };
    let e = generate_scan(&s_ok(), 0, 0, &cfg).unwrap_err().to_string();
    assert!(e.contains("bp.json") && e.contains("object 7") && e.contains("dragon"), "{e}");
    let bp = write_json(dir.path(), "bp2.json", r#"{"scans":[{"scan":"x","relationships":[]}]}"#);
    let cfg = SynthConfig { blueprints: Some(bp), ..tiny_cfg(1, 0) };
    let e = generate_scan(&s_ok(), 0, 0, &cfg).unwrap_err().to_string();
    assert!(e.contains("bp2.json") && e.contains("scans[0]"), "{e}");
    // shape table: impossible size, unknown class
    let e = shapes::ShapeTable::parse(
        "chair\tchair\t0.5\t-1\t0.9\t0.1\t0.1\t0.1\t-\t#000000\t1\n",
        std::path::Path::new("t.tsv"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("t.tsv:1:") && e.contains("impossible size"), "{e}");
    let e = shapes::ShapeTable::parse(
        "# c\nunicorn\tbox\t1\t1\t1\t0.1\t0.1\t0.1\t-\t#000000\t1\n",
        std::path::Path::new("t.tsv"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("t.tsv:2:") && e.contains("unicorn"), "{e}");
    assert!(SynthConfig::preset("huge").is_err());
}

fn s_ok() -> SceneStatistics {
    SceneStatistics::embedded()
}

/// A written object: label, centre, world extent (of the turned box), object-frame size, yaw.
type Geo = (String, [f64; 3], [f64; 3], [f64; 3], f64);

/// Footprint corners of a written box (counter-clockwise), independent of `shapes::Footprint`.
fn corners(o: &Geo) -> [[f64; 2]; 4] {
    let (s, c) = o.4.sin_cos();
    let (hx, hy) = (0.5 * o.3[0], 0.5 * o.3[1]);
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)].map(|(x, y)| [o.1[0] + c * x - s * y, o.1[1] + s * x + c * y])
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether `p` lies in the convex polygon `q` (counter-clockwise) grown by `tol`.
fn in_polygon(p: [f64; 2], q: &[[f64; 2]; 4], tol: f64) -> bool {
    (0..4).all(|i| {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        cross(a, b, p) / (b[0] - a[0]).hypot(b[1] - a[1]) >= -tol
    })
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    cross(a, b, c) * cross(a, b, d) < 0.0 && cross(c, d, a) * cross(c, d, b) < 0.0
}

fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Distance of two footprints in the plane by edge crossings and vertex-edge distances.
fn plane_distance(a: &Geo, b: &Geo) -> f64 {
    let (ca, cb) = (corners(a), corners(b));
    let meet = ca.iter().any(|&p| in_polygon(p, &cb, 0.0))
        || cb.iter().any(|&p| in_polygon(p, &ca, 0.0))
        || (0..4).any(|i| (0..4).any(|j| segments_cross(ca[i], ca[(i + 1) % 4], cb[j], cb[(j + 1) % 4])));
    if meet {
        return 0.0;
    }
    let mut d = f64::INFINITY;
    for i in 0..4 {
        for j in 0..4 {
            d = d.min(seg_dist(ca[i], cb[j], cb[(j + 1) % 4])).min(seg_dist(cb[j], ca[i], ca[(i + 1) % 4]));
        }
    }
    d
}

fn box_gap(a: &Geo, b: &Geo) -> f64 {
    let gz = ((b.1[2] - a.1[2]).abs() - 0.5 * (a.2[2] + b.2[2])).max(0.0);
    plane_distance(a, b).hypot(gz)
}

/// Independent re-implementation of the documented geometric rules on the written OBBs;
/// `support` holds the written support-like tuples `(child, parent)`.
fn expected_geometric(objs: &BTreeMap<u32, Geo>, support: &BTreeSet<(u32, u32)>) -> BTreeSet<(u32, u32, u8)> {
    let sym = |l: &str| shape_table().get(l).unwrap().shape.is_rotationally_symmetric();
    let parents = |id: u32| support.iter().filter(|t| t.0 == id).map(|t| t.1).collect::<BTreeSet<u32>>();
    let mut out = BTreeSet::new();
    for (&a, ga) in objs {
        for (&b, gb) in objs {
            let ((la, ca, _, sa, _), (lb, cb, _, sb, _)) = (ga, gb);
            let structural = |l: &str| matches!(l, "floor" | "wall" | "ceiling");
            if a == b || structural(la) || structural(lb) || support.contains(&(a, b)) || support.contains(&(b, a)) {
                continue;
            }
            let g = box_gap(ga, gb);
            let (pa, pb) = (parents(a), parents(b));
            let viewpoint = g <= 0.5 + 1e-9 && (pa.is_empty() || pb.is_empty() || !pa.is_disjoint(&pb));
            let mut add = |p| {
                out.insert((a, b, p));
            };
            if viewpoint {
                if cb[0] - ca[0] > 0.25 {
                    add(2)
                }
                if ca[0] - cb[0] > 0.25 {
                    add(3)
                }
                if cb[1] - ca[1] > 0.6 {
                    add(4)
                }
                if ca[1] - cb[1] > 0.6 {
                    add(5)
                }
                if g <= 0.15 {
                    add(6)
                }
            }
            let va: f64 = sa.iter().product();
            let vb: f64 = sb.iter().product();
            let mut xa = *sa;
            let mut xb = *sb;
            xa.sort_by(|x, y| x.partial_cmp(y).unwrap());
            xb.sort_by(|x, y| x.partial_cmp(y).unwrap());
            let same = la == lb && (0..3).all(|k| (xa[k] - xb[k]).abs() <= 0.05 * xa[k].max(xb[k]));
            if la == lb {
                if va >= 1.8 * vb {
                    add(8)
                }
                if vb >= 1.8 * va {
                    add(9)
                }
                if ca[2] - cb[2] > 0.3 {
                    add(10)
                }
                if cb[2] - ca[2] > 0.3 {
                    add(11)
                }
            }
            if viewpoint && sym(la) && sym(lb) && !same {
                add(12)
            }
            if same {
                add(13)
            }
        }
    }
    out
}

/// The generated tuples follow the real 3DSSG training mix: each kind's share and the
/// multi-label share of related pairs within 5 points (layouts of the default preset).
#[test]
fn predicate_mix_and_proximity_follow_the_real_annotations() {
    predicate_mix_and_proximity_follow(false);
}

#[test]
fn turned_rooms_keep_the_predicate_mix_and_proximity() {
    predicate_mix_and_proximity_follow(true);
}

fn predicate_mix_and_proximity_follow(turn_rooms: bool) {
    let stats = SceneStatistics::embedded();
    let cfg = SynthConfig { turn_rooms, ..SynthConfig::preset("default").unwrap() };
    let m = crate::stats_match(&stats, &crate::layout_scans(&stats, 0, &cfg).unwrap());
    for ((name, got), (_, real)) in
        m.predicate_mix_generated.entries().into_iter().zip(m.predicate_mix_source.entries())
    {
        assert!((got - real).abs() <= 0.05, "{name}: generated {got:.3}, real {real:.3}");
    }
    assert!((m.predicate_mix_source.multilabel_pairs - 0.327).abs() < 0.001, "{:?}", m.predicate_mix_source);
    assert!((m.tuples_per_scan_generated / m.tuples_per_scan_source - 1.0).abs() < 0.2, "{m:?}");
    // What stands near what follows the real close-by pairs per class pair (measured r 0.478;
    // 0.317 when positions ignore the proximity statistics, measured once with `place` given no
    // proximity table).
    assert!(m.proximity_r >= 0.4, "close-by pairs per class pair: r = {:.3}", m.proximity_r);
}

#[test]
fn dataset_formats_roundtrip_and_tuples_hold() {
    formats_roundtrip_and_tuples_hold(false);
}

/// The same checks on rooms written turned: every tuple re-derived from the turned OBBs.
#[test]
fn turned_rooms_roundtrip_and_tuples_hold_in_the_scan_frame() {
    formats_roundtrip_and_tuples_hold(true);
}

fn formats_roundtrip_and_tuples_hold(turn_rooms: bool) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SynthConfig { turn_rooms, ..tiny_cfg(5, 7) };
    let stats = s_ok();
    let rep = generate(dir.path(), &stats, &cfg, false).unwrap();
    assert_eq!((rep.scans, rep.scans_skipped), (5, 0));
    let root = dir.path();
    let rels = readers::read_relationships(&root.join(RELATIONSHIPS_FILE)).unwrap();
    let objects = readers::read_objects(&root.join(OBJECTS_FILE)).unwrap();
    let scenes = readers::read_scenes(&root.join(SCENES_FILE)).unwrap();
    assert_eq!(rels.scans.len(), 5);
    assert_eq!(scenes.len(), 5);
    let classes = std::fs::read_to_string(root.join(CLASSES_FILE)).unwrap();
    assert_eq!(classes.lines().count(), 160);
    let preds = std::fs::read_to_string(root.join(PREDICATES_FILE)).unwrap();
    assert_eq!(
        preds.lines().collect::<Vec<_>>(),
        ksgn_vocab::predicates().iter().map(|s| s.as_str()).collect::<Vec<_>>()
    );
    let mut split_ids = BTreeSet::new();
    for sp in Split::ALL {
        for id in readers::read_split_file(&root.join(sp.scans_file())).unwrap().into_iter().map(|l| l.id) {
            let scene = scenes.iter().find(|s| s.reference == id).unwrap();
            assert_eq!(scene.split, sp.name());
            assert!(split_ids.insert(id));
        }
    }
    assert_eq!(split_ids.len(), 5);
    let mut total_points = 0;
    for (sr, so) in rels.scans.iter().zip(&objects.scans) {
        assert_eq!(sr.scan, so.scan);
        let dir = root.join(&sr.scan);
        // header and property types
        let bytes = std::fs::read(dir.join(PLY_FILE)).unwrap();
        let text = String::from_utf8_lossy(&bytes[..600.min(bytes.len())]).to_string();
        assert!(text.starts_with("ply\nformat ascii 1.0\nelement vertex "), "{text}");
        for prop in [
            "float x",
            "float y",
            "float z",
            "uchar red",
            "uchar green",
            "uchar blue",
            "ushort objectId",
            "ushort globalId",
            "uchar NYU40",
            "uchar Eigen13",
            "uchar RIO27",
        ] {
            assert!(text.contains(&format!("property {prop}\n")), "missing {prop}");
        }
        let cloud = read_labeled_ply(&dir.join(PLY_FILE), &PlyReadOptions::default()).unwrap().cloud;
        total_points += cloud.len();
        let semseg = readers::read_semseg(&dir.join(SEMSEG_FILE)).unwrap();
        assert_eq!(semseg.scan_id, sr.scan);
        let seg: HashMap<u32, &SegGroup> = semseg.seg_groups.iter().map(|g| (g.object_id, g)).collect();
        let in_ply: BTreeSet<u32> = cloud.instances.iter().copied().collect();
        assert_eq!(in_ply, seg.keys().copied().collect::<BTreeSet<u32>>(), "PLY objectIds vs semseg in {}", sr.scan);
        // Only what the scan saw is annotated: every annotated object has enough vertices.
        let mut per_object: BTreeMap<u32, usize> = BTreeMap::new();
        for &i in &cloud.instances {
            *per_object.entry(i).or_default() += 1;
        }
        assert!(per_object.values().all(|&n| n >= scanner::MIN_ANNOTATED_VERTICES), "{per_object:?}");
        let gid = cloud.global_id.as_ref().unwrap();
        let (nyu, eig, rio) =
            (cloud.nyu40.as_ref().unwrap(), cloud.eigen13.as_ref().unwrap(), cloud.rio27.as_ref().unwrap());
        for i in 0..cloud.len() {
            let row = ksgn_vocab::mapping_table().by_label(&seg[&cloud.instances[i]].label).unwrap();
            assert_eq!(
                (gid[i], nyu[i], eig[i], rio[i]),
                (row.global_id as u32, row.nyu40_id, row.eigen13_id, row.rio27_id)
            );
            assert!(nyu[i] <= 40 && eig[i] <= 13 && rio[i] <= 27);
        }
        // objects.json, relationships objects map and semseg agree
        let omap = sr.objects.as_ref().unwrap();
        assert_eq!(omap.len(), seg.len());
        for o in &so.objects {
            let id: u32 = o.id.parse().unwrap();
            assert_eq!(seg[&id].label, o.label);
            assert_eq!(omap[&o.id], o.label);
        }
        // geometry from the OBBs: (label, centre, world extent, object-frame size, yaw)
        let geo: BTreeMap<u32, Geo> = semseg
            .seg_groups
            .iter()
            .map(|g| {
                let obb = g.obb.as_ref().unwrap();
                let ax = &obb.normalized_axes;
                assert_eq!((ax[2], ax[5], ax[8]), (0.0, 0.0, 1.0), "turns about z only");
                let ext = [0, 1, 2].map(|k| (0..3).map(|r| (ax[3 * r + k] * obb.axes_lengths[r]).abs()).sum::<f64>());
                (g.object_id, (g.label.clone(), obb.centroid, ext, obb.axes_lengths, ax[1].atan2(ax[0])))
            })
            .collect();
        // Walls lie on the axes of the written frame unless the room is turned.
        let walls: Vec<f64> = geo.values().filter(|g| g.0 == "wall").map(|g| g.4).collect();
        let on_axes = walls.iter().all(|y| (y.sin() * y.cos()).abs() < 1e-9);
        assert!(walls.is_empty() || on_axes != turn_rooms, "scan {}: wall yaws {walls:?}", sr.scan);
        let mut support_pairs = BTreeSet::new();
        let mut got_geo = BTreeSet::new();
        for t in &sr.relationships {
            assert!(geo.contains_key(&t.0) && geo.contains_key(&t.1), "tuple names unknown object: {t:?}");
            assert_eq!(Some(t.3.as_str()), ksgn_vocab::predicate_name(t.2));
            if let Some(kind) = support_kind(t.2) {
                support_pairs.insert((t.0, t.1));
                let (c, p) = (&geo[&t.0], &geo[&t.1]);
                let lo = |o: &Geo| o.1[2] - 0.5 * o.2[2];
                let hi = |o: &Geo| o.1[2] + 0.5 * o.2[2];
                let z_overlap = hi(c).min(hi(p)) - lo(c).max(lo(p));
                // Footprints that share area: one's corner strictly inside the other or crossing edges.
                let (cc, cp) = (corners(c), corners(p));
                let share = cc.iter().any(|&q| in_polygon(q, &cp, -1e-6))
                    || cp.iter().any(|&q| in_polygon(q, &cc, -1e-6))
                    || (0..4).any(|i| (0..4).any(|j| segments_cross(cc[i], cc[(i + 1) % 4], cp[j], cp[(j + 1) % 4])));
                let room_surface = matches!(p.0.as_str(), "wall" | "ceiling");
                let ok = match (kind, room_surface) {
                    (SupportKind::BuildIn, _) => share && z_overlap > 0.0,
                    (_, true) | (SupportKind::Contact, _) => box_gap(c, p) <= 0.011,
                    (SupportKind::On, _) => share && lo(c) >= lo(p) - 0.011 && lo(c) <= hi(p) + 0.011,
                    (SupportKind::Inside, _) => {
                        cc.iter().all(|&q| in_polygon(q, &cp, 0.011))
                            && lo(c) >= lo(p) - 0.011
                            && hi(c) <= hi(p) + 0.011
                    }
                };
                assert!(ok, "support tuple {t:?} does not hold: child {c:?} parent {p:?}");
            } else {
                got_geo.insert((t.0, t.1, t.2));
            }
        }
        let want = expected_geometric(&geo, &support_pairs);
        let extra: Vec<_> = got_geo.difference(&want).collect();
        let missing: Vec<_> = want.difference(&got_geo).collect();
        assert!(
            extra.is_empty() && missing.is_empty(),
            "scan {}: emitted but not rule-derived {extra:?}; rule-derived but missing {missing:?}",
            sr.scan
        );
    }
    assert_eq!(total_points, rep.points);
    // Some support and geometric tuples exist at all.
    let all: Vec<u8> = rels.scans.iter().flat_map(|s| s.relationships.iter().map(|t| t.2)).collect();
    assert!(all.contains(&15) && all.contains(&2) && all.contains(&6), "{all:?}");
}

#[test]
fn deterministic_resumable_and_binary() {
    let stats = s_ok();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = tiny_cfg(3, 11);
    generate(a.path(), &stats, &cfg, false).unwrap();
    generate(b.path(), &stats, &cfg, false).unwrap();
    let files = |root: &std::path::Path| -> BTreeMap<String, Vec<u8>> {
        let mut m = BTreeMap::new();
        let mut stack = vec![root.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    m.insert(p.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&p).unwrap());
                }
            }
        }
        m
    };
    let fa = files(a.path());
    assert_eq!(fa.len(), 3 * 2 + 8);
    assert_eq!(fa, files(b.path()));
    // Resume: everything present is skipped and the files are unchanged, the root files not even
    // rewritten (a rewrite costs the prep cache's hashing of them again).
    let rel = a.path().join(ksgn_vocab::formats::RELATIONSHIPS_FILE);
    let mtime = std::fs::metadata(&rel).unwrap().modified().unwrap();
    let r = generate(a.path(), &stats, &cfg, false).unwrap();
    assert_eq!(r.scans_skipped, 3);
    assert_eq!(files(a.path()), fa);
    assert_eq!(std::fs::metadata(&rel).unwrap().modified().unwrap(), mtime);
    // A different seed changes the data; binary output reads back to the same vertices.
    let c = tempfile::tempdir().unwrap();
    let cfg_bin = SynthConfig { ply_format: PlyFormat::BinaryLittleEndian, ..cfg.clone() };
    generate(c.path(), &stats, &cfg_bin, false).unwrap();
    let scan = generate_scan(&stats, 0, 11, &cfg).unwrap();
    let read = read_labeled_ply(&c.path().join(&scan.scan_id).join(PLY_FILE), &PlyReadOptions::default()).unwrap();
    assert_eq!(read.format, PlyFormat::BinaryLittleEndian);
    let cloud = read.cloud;
    assert_eq!(cloud.len(), scan.vertices.len());
    assert!(cloud.positions.iter().zip(&scan.vertices).all(|(p, v)| *p == v.position));
    assert_ne!(generate_scan(&stats, 0, 12, &cfg).unwrap().vertices, scan.vertices);
}

#[test]
fn objects_do_not_interpenetrate_and_points_are_realistic() {
    let stats = s_ok();
    // Rooms written turned: the vertices must map back onto the room-frame boxes.
    let cfg = SynthConfig { target_vertices: 20_000, turn_rooms: true, ..tiny_cfg(4, 3) };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut turned = 0;
    for i in 0..4 {
        let s = generate_scan(&stats, i, 3, &cfg).unwrap();
        assert!(s.objects.len() >= 5, "{} objects", s.objects.len());
        let n = s.vertices.len() as f64;
        assert!((0.6..1.5).contains(&(n / 20_000.0)), "{n} vertices");
        for a in &s.objects {
            for b in &s.objects {
                if a.id >= b.id || a.containers.contains(&b.id) || b.containers.contains(&a.id) {
                    continue;
                }
                // Points inside a part of one object must not lie deeper than 2 mm inside a part of
                // the other (points drawn in the part's world bounds, kept when inside the part).
                for pa in &a.parts {
                    let (lo, hi) = pa.bounds();
                    for pb in &b.parts {
                        let (blo, bhi) = pb.bounds();
                        if (0..3).any(|k| lo[k] > bhi[k] || blo[k] > hi[k]) {
                            continue;
                        }
                        for _ in 0..200 {
                            let p = [0, 1, 2].map(|k| lo[k] + rng.gen::<f64>() * (hi[k] - lo[k]));
                            assert!(
                                !(pa.contains(p, 0.0) && pb.contains(p, -0.0021)),
                                "{} {} and {} {} interpenetrate at {p:?}",
                                a.label,
                                a.id,
                                b.label,
                                b.id
                            );
                        }
                    }
                }
            }
        }
        // Objects turn freely: some yaw is not a quarter turn.
        turned += s.objects.iter().filter(|o| (o.yaw / std::f64::consts::FRAC_PI_2).fract().abs() > 0.01).count();
        // Points lie near their object's box (depth noise σ is 2.6 cm at 4 m: 0.15 m is about 6σ,
        // never reached among a dataset's vertices; 4σ is, in a few); every object has
        // at least MIN_ANNOTATED_VERTICES points; small objects are sparse.
        let mut count: HashMap<u32, usize> = HashMap::new();
        for v in &s.vertices {
            let o = s.objects.iter().find(|o| o.id == v.object_id as u32).unwrap();
            // Vertices are written in the scan frame, the objects' boxes are in the room frame.
            let p = s.frame.to_room(v.position.map(f64::from));
            assert!(
                (0..3).all(|k| p[k] >= o.min[k] - 0.15 && p[k] <= o.max[k] + 0.15),
                "{} {}: vertex {p:?} (room frame) far from box {:?}..{:?}",
                o.label,
                o.id,
                o.min,
                o.max
            );
            *count.entry(o.id).or_default() += 1;
        }
        assert_eq!(count.len(), s.objects.len());
        assert!(count.values().all(|&n| n >= scanner::MIN_ANNOTATED_VERTICES), "{count:?}");
        let floor = s.objects.iter().find(|o| o.label == "floor");
        let small = s.objects.iter().filter(|o| o.size.iter().product::<f64>() < 0.01).map(|o| count[&o.id]).max();
        if let (Some(f), Some(sm)) = (floor, small) {
            assert!(count[&f.id] > 10 * sm);
        }
    }
    assert!(turned > 0);
}

#[test]
fn blueprint_keeps_the_real_graph() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_json(dir.path(), "bp.json", TINY);
    let cfg = SynthConfig { blueprints: Some(p), ..tiny_cfg(10, 1) };
    let rep = generate(dir.path().join("out").as_path(), &s_ok(), &cfg, false).unwrap();
    assert_eq!(rep.scans, 2);
    let s = generate_scan(&s_ok(), 0, 1, &cfg).unwrap();
    assert_eq!(s.scan_id, "s1");
    let labels: BTreeMap<u32, &str> = s.objects.iter().map(|o| (o.id, o.label.as_str())).collect();
    assert_eq!(
        labels,
        BTreeMap::from([(1, "floor"), (2, "wall"), (3, "chair"), (4, "chair"), (5, "table"), (6, "lamp")])
    );
    let t: BTreeSet<(u32, u32, u8)> = s.relationships.iter().map(|t| (t.0, t.1, t.2)).collect();
    assert!(t.contains(&(6, 5, 15)) && t.contains(&(3, 1, 15)) && t.contains(&(2, 1, 14)), "{t:?}");
}

#[test]
fn sweep_grows_to_all_vertices() {
    let stats = s_ok();
    let cfg = tiny_cfg(1, 5);
    let s = generate_scan(&stats, 0, 5, &cfg).unwrap();
    let f = camera_sweep(&s, 6);
    assert_eq!(f.len(), 6);
    for w in f.windows(2) {
        let a: BTreeSet<_> = w[0].iter().collect();
        assert!(
            w[1].len() >= w[0].len() && w[0].iter().all(|i| w[1].binary_search(i).is_ok()) && a.len() == w[0].len()
        );
    }
    assert!(f[0].len() < s.vertices.len() && !f[0].is_empty());
    assert_eq!(f[5], (0..s.vertices.len()).collect::<Vec<_>>());
    let dir = tempfile::tempdir().unwrap();
    write_sweep(dir.path(), &s, 3, PlyFormat::Ascii).unwrap();
    let last =
        read_labeled_ply(&dir.path().join(&s.scan_id).join("sweep/frame-000002.ply"), &PlyReadOptions::default())
            .unwrap()
            .cloud;
    assert_eq!(last.len(), s.vertices.len());
}

#[test]
fn splits_follow_the_fractions() {
    let s = assign_splits(160, [0.795, 0.088, 0.117], 0);
    let c = |x| s.iter().filter(|&&v| v == x).count();
    assert_eq!((c(Split::Train), c(Split::Validation), c(Split::Test)), (127, 14, 19));
    assert_ne!(assign_splits(160, [0.795, 0.088, 0.117], 1), s);
}

#[test]
fn layout_scans_are_the_generated_scans_without_points() {
    let (stats, cfg) = (SceneStatistics::embedded(), tiny_cfg(3, 5));
    let layouts = layout_scans(&stats, 5, &cfg).unwrap();
    assert_eq!(layouts.len(), 3);
    let mut dropped = 0;
    for (i, layout) in layouts.iter().enumerate() {
        let scan = generate_scan(&stats, i, 5, &cfg).unwrap();
        assert!(layout.vertices.is_empty() && !scan.vertices.is_empty());
        // The scan keeps the objects its scanner saw, and exactly the layout's tuples among them.
        let kept: BTreeSet<u32> = scan.objects.iter().map(|o| o.id).collect();
        let mut cut = layout.clone();
        keep_objects(&mut cut, &kept);
        dropped += layout.objects.len() - cut.objects.len();
        assert_eq!(cut, SyntheticScan { vertices: Vec::new(), first_seen: Vec::new(), ..scan });
    }
    eprintln!("objects placed but not annotated (too few points seen): {dropped}");
}

/// An extra object of [`tiny_room`]: label, template (given, so that the tests do not depend on
/// the shape table's templates), size, yaw, bottom centre.
type Extra<'a> = (&'a str, shapes::ShapeKind, [f64; 3], f64, [f64; 3]);

/// A room of `room` with a floor and four walls, plus `extra` objects.
fn tiny_room(room: [f64; 3], extra: &[Extra]) -> Vec<SynthObject> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let surfaces: Vec<scene::Planned> = ["floor", "wall", "wall", "wall", "wall"]
        .iter()
        .enumerate()
        .map(|(i, l)| scene::Planned { id: i as u32 + 1, label: l.to_string(), support: None, same_model: 0.0 })
        .collect();
    let mut objects = scene::place(&mut rng, &surfaces, room, None);
    for (i, &(label, shape, size, yaw, base)) in extra.iter().enumerate() {
        objects.push(scene::make_shaped_object(10 + i as u32, label, shape, size, yaw, base, [128; 3]));
    }
    objects
}

const BOX: shapes::ShapeKind = shapes::ShapeKind::Box;

/// Cameras at x = 1 m looking along +x over a spread of heights, sideways offsets and pitches.
fn poses_looking_east() -> Vec<scanner::Pose> {
    let mut v = Vec::new();
    for y in [0.8, 1.6, 2.4, 3.2] {
        for z in [1.2, 1.45, 1.7] {
            for (yaw, pitch) in [(0.0, -0.6), (0.0, -0.2), (0.3, 0.1), (-0.3, -0.4)] {
                v.push(scanner::Pose { eye: [1.0, y, z], yaw, pitch });
            }
        }
    }
    v
}

#[test]
fn a_box_hidden_behind_an_occluder_gets_no_points() {
    let room = [6.0, 4.0, 2.6];
    let target = ("box", BOX, [0.4, 0.4, 0.4], 0.7, [4.0, 2.0, 0.0]);
    // A full-height partition across the room between the cameras and the box.
    let partition = ("cabinet", BOX, [0.2, 4.0, 2.6], 0.0, [2.5, 2.0, 0.0]);
    let measured = |objects: &[SynthObject]| -> usize {
        let id = objects.iter().position(|o| o.label == "box").unwrap();
        let scene = scanner::RayScene::new(objects, room, None);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        poses_looking_east()
            .iter()
            .enumerate()
            .map(|(t, p)| scene.scan_frame(&mut rng, p, t as u16, 4000).iter().filter(|m| m.object == id).count())
            .sum()
    };
    assert!(measured(&tiny_room(room, &[target])) > 100, "the box in view is measured");
    assert_eq!(measured(&tiny_room(room, &[partition, target])), 0);
    // Behind a wall (outside the room): nothing from the whole walk, and not annotated.
    let outside = ("box", BOX, [0.4, 0.4, 0.4], 0.3, [6.5, 2.0, 0.0]);
    let objects = tiny_room(room, &[outside, ("box", BOX, [0.4, 0.4, 0.4], 0.0, [3.0, 2.0, 0.0])]);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let obs = scanner::observe(&mut rng, &objects, room, 20_000);
    let ids: BTreeSet<u16> = obs.vertices.iter().map(|v| v.object_id).collect();
    assert!(!ids.contains(&10) && ids.contains(&11), "{ids:?}");
}

#[test]
fn undersides_and_faces_against_the_floor_are_never_measured() {
    let room = [5.0, 4.0, 2.6];
    let objects = tiny_room(
        room,
        &[
            ("box", BOX, [0.6, 0.5, 0.5], 0.4, [2.0, 2.0, 0.0]),
            ("table", shapes::ShapeKind::Table, [1.2, 0.8, 0.75], 2.0, [3.2, 2.2, 0.0]),
        ],
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let poses = scanner::trajectory(&mut rng, room, &objects);
    assert!(poses.len() > scanner::FRAMES / 2, "{} poses", poses.len());
    let scene = scanner::RayScene::new(&objects, room, None);
    let mut seen = [0usize; 2];
    for (t, p) in poses.iter().enumerate() {
        for m in scene.scan_frame(&mut rng, p, t as u16, 3000) {
            let o = &objects[m.object];
            if o.id >= 10 {
                seen[(o.id - 10) as usize] += 1;
                assert!(m.normal[2] > -0.5, "{} {}: downward face measured at {:?}", o.label, o.id, m.point);
            }
        }
    }
    assert!(seen.iter().all(|&n| n > 50), "{seen:?}");
}

#[test]
fn depth_noise_grows_with_range_as_the_sensor_model() {
    let room = [6.0, 4.0, 2.6];
    let objects = tiny_room(room, &[]);
    let scene = scanner::RayScene::new(&objects, room, None);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    // Residual off the east wall (x = 6) of cameras looking straight at it from `range`.
    let spread = |range: f64, rng: &mut ChaCha8Rng| -> f64 {
        let pose = scanner::Pose { eye: [6.0 - range, 2.0, 1.3], yaw: 0.0, pitch: 0.0 };
        let r: Vec<f64> = (0..20)
            .flat_map(|t| scene.scan_frame(rng, &pose, t, 3000))
            .filter(|m| (m.normal[0] + 1.0).abs() < 1e-9)
            .map(|m| m.point[0] - 6.0)
            .collect();
        assert!(r.len() > 1000, "{} wall points at {range} m", r.len());
        (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt()
    };
    let (near, far) = (spread(1.0, &mut rng), spread(3.5, &mut rng));
    // The model at normal incidence (pixels off the axis add a little incidence noise).
    let (mn, mf) = (scanner::axial_sigma(1.0, 0.0), scanner::axial_sigma(3.5, 0.0));
    assert!((0.9 * mn..1.4 * mn).contains(&near), "σ at 1 m {near} vs model {mn}");
    assert!((0.9 * mf..1.4 * mf).contains(&far), "σ at 3.5 m {far} vs model {mf}");
    assert!(far > 5.0 * near);
}

#[test]
fn scan_frame_turns_about_the_room_centre_and_keeps_the_boxes() {
    let room = [4.0, 3.0, 2.5];
    let frame = ScanFrame::turned(room, 0.7);
    let p = [1.0, 2.5, 0.3];
    let q = frame.to_scan(p);
    assert!((0..3).all(|k| (frame.to_room(q)[k] - p[k]).abs() < 1e-12), "{q:?}");
    assert_eq!(frame.to_scan([2.0, 1.5, 1.0]), [2.0, 1.5, 1.0], "the centre stays");
    // Distances to the centre and heights are kept.
    let r = |a: [f64; 3]| (a[0] - 2.0).hypot(a[1] - 1.5);
    assert!((r(p) - r(q)).abs() < 1e-12 && q[2] == p[2]);
    // An object's rule box turns with the room: its footprint corners are the turned corners.
    let o = scene::make_shaped_object(1, "box", shapes::ShapeKind::Box, [0.6, 0.4, 0.5], 0.2, [1.0, 1.0, 0.0], [0; 3]);
    let (turned, built) = (frame.rule_object(&o), o.rule_object());
    assert!((turned.yaw - 0.9).abs() < 1e-12 && turned.size == built.size);
    assert_eq!((turned.min[2], turned.max[2]), (built.min[2], built.max[2]));
    for (a, b) in turned.footprint().corners().iter().zip(built.footprint().corners()) {
        let b = frame.to_scan([b[0], b[1], 0.0]);
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9, "{a:?} vs {b:?}");
    }
    // Not turned: exactly the built geometry.
    assert_eq!(ScanFrame::default().rule_object(&o), built);
}

/// Real data (`../shared/data/scannet_s3dis`, absent on users' machines): a handheld capture's
/// frame is not aligned with its walls, which is why `turn_rooms` exists. The smallest
/// axis-aligned footprint of ScanNet scene0000_00's raw points is at a turn far from any
/// multiple of 90° (measured: 69°, 50.6 m² against 73.6 m² unturned).
#[test]
#[ignore = "needs ../shared/data (a ScanNet capture)"]
fn shared_data_a_real_capture_frame_is_not_aligned_with_its_walls() {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/scannet_s3dis/scannet_scene0000_00_demo_40684pts_xyzrgb_f32.bin");
    let bytes = std::fs::read(&src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let f: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let xy: Vec<(f64, f64)> = f.chunks_exact(6).map(|p| (p[0] as f64, p[1] as f64)).collect();
    assert_eq!(xy.len(), 40_684);
    let area = |deg: u32| {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &(x, y) in &xy {
            let (u, v) = shapes::rotate_xy((deg as f64).to_radians(), x, y);
            lo = [lo[0].min(u), lo[1].min(v)];
            hi = [hi[0].max(u), hi[1].max(v)];
        }
        (hi[0] - lo[0]) * (hi[1] - lo[1])
    };
    let best = (0..90).min_by(|&a, &b| area(a).total_cmp(&area(b))).unwrap();
    assert!((10..=80).contains(&best), "smallest footprint at {best}°: {:.1} m² (unturned {:.1})", area(best), area(0));
    assert!(area(best) < 0.8 * area(0));
}
