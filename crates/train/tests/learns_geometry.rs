//! The baselines learn a predicate that their geometric inputs decide: a dataset of boxes on a
//! jittered grid where `left` holds exactly when the object's centre lies more than 0.25 m
//! further along +x than the subject's (the synthetic generator's rule, `ksgn_synth::rules`). SGFN's edge descriptor
//! carries that offset (subject − object centres) and SGPN's union cloud carries it (the
//! subject- and object-masked points); each must recall `left` at the default threshold of 0.5
//! while keeping the pairs without a predicate empty. This is what a zero viewpoint recall in
//! the study is checked against.

use ksgn_model::{ModelConfig, ModelKind};
use ksgn_pointcloud::fixture::{tuple, write_scans, BoxObject, FixtureScan};
use ksgn_pointcloud::ply::PlyFormat;
use ksgn_run::{Preset, TrainConfig};
use ksgn_train::{evaluate_checkpoint, train, RunOptions};
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The 3DSSG predicate id of `left`.
const LEFT: u8 = 2;

/// Two rows of three boxes 0.2–0.28 m wide and deep, 0.5 m apart along x and 0.4 m along y, each
/// centre jittered by up to 3 cm: every side-by-side or diagonal pair is a candidate edge (box
/// gaps 0.06–0.44 m, under the 0.5 m rule), the next-but-one along x is not (gap ≥ 0.66 m). The
/// x offsets of candidate pairs lie within 6 cm of 0 or of ±0.5 m, so the 0.25 m rule never sits
/// on a noisy boundary: half of the diagonal and side-by-side pairs are `left`, the rest none
/// (the pairs with the floor included).
fn grid_scan(scan_id: &str, seed: u64) -> FixtureScan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let labels = ["chair", "table", "box", "lamp"];
    let mut objects = Vec::new();
    for gy in 0..2 {
        for gx in 0..3 {
            let id = objects.len() as u16 + 1;
            let c = [gx as f32 * 0.5 + rng.gen_range(-0.03..0.03), gy as f32 * 0.4 + rng.gen_range(-0.03..0.03)];
            let half = [rng.gen_range(0.1..0.14), rng.gen_range(0.1..0.14)];
            let height = rng.gen_range(0.3..0.6);
            let label = labels[rng.gen_range(0..labels.len())];
            let (min, max) = ([c[0] - half[0], c[1] - half[1], 0.0], [c[0] + half[0], c[1] + half[1], height]);
            objects.push(BoxObject::new(id, label, min, max, 600));
        }
    }
    let centre_x = |o: &BoxObject| (o.min[0] + o.max[0]) / 2.0;
    let mut relationships = Vec::new();
    for s in &objects {
        for o in &objects {
            // Only neighbours (x offset about 0.5 m, not 1.0 m): the pairs that are candidates.
            let dx = centre_x(o) - centre_x(s);
            if dx > 0.25 && dx < 0.75 {
                relationships.push(tuple(s.object_id as u32, o.object_id as u32, LEFT));
            }
        }
    }
    // A floor under them: its points fill every union box, as the floor does in a real scan.
    objects.push(BoxObject::new(7, "floor", [-0.4, -0.4, -0.02], [1.6, 0.9, 0.0], 2400));
    FixtureScan { scan_id: scan_id.to_string(), objects, relationships }
}

fn dataset(root: &Path) {
    let scans: Vec<FixtureScan> = (0..50).map(|i| grid_scan(&format!("grid-{i:03}"), 1000 + i)).collect();
    write_scans(root, &scans, 0, PlyFormat::BinaryLittleEndian, 5).unwrap();
}

/// Trains `model` (the study's quick config with `adjust` applied) and returns the test recall of
/// `left` at the default threshold and the 3DSSG predicate R@1 over all candidate edges (none
/// edges included: high only when the pairs without `left` stay below the threshold).
fn left_recall(root: &Path, model: ModelKind, adjust: impl FnOnce(&mut ModelConfig)) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = TrainConfig::preset(Preset::Quick, model, None, Setting::O160R26);
    cfg.data = root.to_path_buf();
    cfg.out = dir.path().join("run");
    cfg.threads = 1;
    cfg.prep.points_per_object = 64;
    cfg.prep.points_per_union = 128;
    cfg.optim.iterations = 1500;
    cfg.validation.interval = 500;
    adjust(&mut cfg.model);
    train(&cfg, &RunOptions::default()).unwrap();
    let m = evaluate_checkpoint(
        &cfg.out,
        None,
        Split::Test,
        ksgn_model::Precision::Fp32,
        ksgn_model::DeviceChoice::Cpu,
        &dir.path().join("eval"),
    )
    .unwrap();
    let left = m.per_class_predicates.iter().find(|p| p.name == "left").unwrap();
    assert!(left.support > 50, "{} test pairs with left", left.support);
    eprintln!(
        "{model:?}: left recall {:.3} of {} test pairs, predicate R@1 {:.3}",
        left.recall, left.support, m.pred_r1
    );
    (left.recall, m.pred_r1)
}

#[test]
fn sgfn_learns_left_from_its_edge_descriptor() {
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path());
    let (recall, r1) = left_recall(dir.path(), ModelKind::Sgfn, |_| {});
    assert!(recall >= 0.9 && r1 >= 0.9, "SGFN: left recall {recall:.3}, predicate R@1 {r1:.3}");
}

/// With the reference's one mask channel (1 subject, 2 object) SGPN's union PointNet never
/// learns where the subject lies against the object (its `left` scores stay at the prior); with
/// the mask as two indicator channels it does.
#[test]
fn sgpn_learns_left_from_its_union_cloud_with_mask_indicators() {
    use ksgn_model::sgpn::MaskEncoding;
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path());
    let with = |encoding: MaskEncoding| {
        left_recall(dir.path(), ModelKind::Sgpn, |m| {
            let ModelConfig::Sgpn(c) = m else { unreachable!() };
            c.mask_encoding = encoding;
        })
    };
    let (recall, r1) = with(MaskEncoding::OneHot);
    assert!(recall >= 0.9 && r1 >= 0.9, "SGPN, mask indicators: left recall {recall:.3}, predicate R@1 {r1:.3}");
    let (recall, _) = with(MaskEncoding::Value);
    assert!(recall < 0.5, "SGPN, one mask channel: left recall {recall:.3}; the diagnosis in sgpn.rs no longer holds");
}
