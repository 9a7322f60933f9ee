//! Tests on small data made here (a few scans of ~4k vertices).

use super::*;
use crate::rules::{support_kind, SupportKind};
use crate::shapes::shape_table;
use ksgn_pointcloud::ply::{read_labeled_ply, PlyReadOptions};
use ksgn_pointcloud::readers;
use ksgn_vocab::formats::*;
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
fn embedded_statistics_are_valid_and_equal_a_refit_of_the_shared_file() {
    let s = SceneStatistics::embedded();
    assert_eq!(s.classes.len(), 160);
    assert_eq!(s.predicate_counts.len(), 27);
    let src =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/3dssg/relationships_train.json");
    if !src.exists() {
        eprintln!("SKIPPED embedded_statistics_equal_refit: {} absent", src.display());
        return;
    }
    assert_eq!(fit_statistics(&src).unwrap(), s);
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

/// Independent re-implementation of the documented geometric rules on the written OBBs.
fn expected_geometric(
    objs: &BTreeMap<u32, (String, [f64; 3], [f64; 3], [f64; 3])>,
    support_pairs: &BTreeSet<(u32, u32)>,
) -> BTreeSet<(u32, u32, u8)> {
    let sym = |l: &str| shape_table().get(l).unwrap().shape.is_rotationally_symmetric();
    let mut out = BTreeSet::new();
    for (&a, (la, ca, ea, sa)) in objs {
        for (&b, (lb, cb, eb, sb)) in objs {
            let structural = |l: &str| matches!(l, "floor" | "wall" | "ceiling");
            if a == b
                || structural(la)
                || structural(lb)
                || support_pairs.contains(&(a, b))
                || support_pairs.contains(&(b, a))
            {
                continue;
            }
            let g: f64 =
                (0..3).map(|k| ((cb[k] - ca[k]).abs() - 0.5 * (ea[k] + eb[k])).max(0.0).powi(2)).sum::<f64>().sqrt();
            if g > 0.5 + 1e-9 {
                continue;
            }
            let mut add = |p| {
                out.insert((a, b, p));
            };
            if cb[0] - ca[0] > 0.1 {
                add(2)
            }
            if ca[0] - cb[0] > 0.1 {
                add(3)
            }
            if cb[1] - ca[1] > 0.2 {
                add(4)
            }
            if ca[1] - cb[1] > 0.2 {
                add(5)
            }
            if g <= 0.2 {
                add(6)
            }
            let va: f64 = sa.iter().product();
            let vb: f64 = sb.iter().product();
            let mut xa = *sa;
            let mut xb = *sb;
            xa.sort_by(|x, y| x.partial_cmp(y).unwrap());
            xb.sort_by(|x, y| x.partial_cmp(y).unwrap());
            let same = la == lb && (0..3).all(|k| (xa[k] - xb[k]).abs() <= 0.05 * xa[k].max(xb[k]));
            if la == lb {
                if va >= 1.5 * vb {
                    add(8)
                }
                if vb >= 1.5 * va {
                    add(9)
                }
                if ca[2] - cb[2] > 0.2 {
                    add(10)
                }
                if cb[2] - ca[2] > 0.2 {
                    add(11)
                }
            }
            if sym(la) && sym(lb) && !same {
                add(12)
            }
            if same {
                add(13)
            }
        }
    }
    out
}

#[test]
fn dataset_formats_roundtrip_and_tuples_hold() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_cfg(5, 7);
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
        // geometry from the OBBs: (label, centre, world extent, object-frame size)
        let geo: BTreeMap<u32, (String, [f64; 3], [f64; 3], [f64; 3])> = semseg
            .seg_groups
            .iter()
            .map(|g| {
                let obb = g.obb.as_ref().unwrap();
                let ax = &obb.normalized_axes;
                let ext = [0, 1, 2].map(|k| (0..3).map(|r| (ax[3 * r + k] * obb.axes_lengths[r]).abs()).sum::<f64>());
                (g.object_id, (g.label.clone(), obb.centroid, ext, obb.axes_lengths))
            })
            .collect();
        let mut support_pairs = BTreeSet::new();
        let mut got_geo = BTreeSet::new();
        for t in &sr.relationships {
            assert!(geo.contains_key(&t.0) && geo.contains_key(&t.1), "tuple names unknown object: {t:?}");
            assert_eq!(Some(t.3.as_str()), ksgn_vocab::predicate_name(t.2));
            if let Some(kind) = support_kind(t.2) {
                support_pairs.insert((t.0, t.1));
                let (c, p) = (&geo[&t.0], &geo[&t.1]);
                let lo = |o: &(String, [f64; 3], [f64; 3], [f64; 3]), k: usize| o.1[k] - 0.5 * o.2[k];
                let hi = |o: &(String, [f64; 3], [f64; 3], [f64; 3]), k: usize| o.1[k] + 0.5 * o.2[k];
                let ov = |k: usize| hi(c, k).min(hi(p, k)) - lo(c, k).max(lo(p, k));
                let gap: f64 = (0..3).map(|k| (-ov(k)).max(0.0).powi(2)).sum::<f64>().sqrt();
                let room_surface = matches!(p.0.as_str(), "wall" | "ceiling");
                let ok = match (kind, room_surface) {
                    (SupportKind::BuildIn, _) => (0..3).all(|k| ov(k) > 0.0),
                    (_, true) | (SupportKind::Contact, _) => gap <= 0.011,
                    (SupportKind::On, _) => {
                        ov(0) > 0.0 && ov(1) > 0.0 && lo(c, 2) >= lo(p, 2) - 0.011 && lo(c, 2) <= hi(p, 2) + 0.011
                    }
                    (SupportKind::Inside, _) => {
                        (0..3).all(|k| lo(c, k) >= lo(p, k) - 0.011 && hi(c, k) <= hi(p, k) + 0.011)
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
    // rewritten (their mtimes are part of the prep cache key).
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
    let cfg = SynthConfig { target_vertices: 20_000, ..tiny_cfg(4, 3) };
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
                for pa in &a.parts {
                    for pb in &b.parts {
                        let ((amin, amax), (bmin, bmax)) = (pa.bounds(), pb.bounds());
                        let pen =
                            (0..3).map(|k| amax[k].min(bmax[k]) - amin[k].max(bmin[k])).fold(f64::INFINITY, f64::min);
                        assert!(pen <= 0.0021, "{} {} and {} {} interpenetrate by {pen}", a.label, a.id, b.label, b.id);
                    }
                }
            }
        }
        // Points lie near their object's box; every object has points; small objects are sparse.
        let mut count: HashMap<u32, usize> = HashMap::new();
        for v in &s.vertices {
            let o = s.objects.iter().find(|o| o.id == v.object_id as u32).unwrap();
            assert!(
                (0..3).all(|k| (v.position[k] as f64) >= o.min[k] - 0.03 && (v.position[k] as f64) <= o.max[k] + 0.03)
            );
            *count.entry(o.id).or_default() += 1;
        }
        assert_eq!(count.len(), s.objects.len());
        let floor = s.objects.iter().find(|o| o.label == "floor");
        let small = s.objects.iter().filter(|o| o.size.iter().product::<f64>() < 0.01).map(|o| count[&o.id]).max();
        if let (Some(f), Some(sm)) = (floor, small) {
            assert!(count[&f.id] > 10 * sm);
        }
    }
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
    for (i, layout) in layouts.iter().enumerate() {
        let scan = generate_scan(&stats, i, 5, &cfg).unwrap();
        assert!(layout.vertices.is_empty() && !scan.vertices.is_empty());
        assert_eq!(layout, &SyntheticScan { vertices: Vec::new(), ..scan });
    }
}
