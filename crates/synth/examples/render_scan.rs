//! A picture of one generated scan beside the same room's box layout, seen from above: left,
//! every placed object's footprint (the construction boxes, in their colours); right, the fused
//! vertices the simulated scanner measured (what the scan holds, without floor and ceiling; the
//! vertices' own colours), drawn lowest first so that a
//! surface hides what lies under it. Objects the scanner never saw, undersides and the backs of
//! things against walls are absent on the right.
//!
//! `cargo run --release -p ksgn-synth --example render_scan -- [SCAN_INDEX] [OUT.png]`
//! (default: scan 0 of the default preset, seed 0, to `crates/synth/docs/scan-0.png`).

use ksgn_synth::{generate_scan, layout_scans, SceneStatistics, SynthConfig};
use plotters::prelude::*;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let index: usize = args.first().map_or(Ok(0), |a| a.parse())?;
    let out = args.get(1).map_or_else(|| PathBuf::from(format!("crates/synth/docs/scan-{index}.png")), PathBuf::from);
    let stats = SceneStatistics::embedded();
    let cfg = SynthConfig::preset("default")?;
    let layout = layout_scans(&stats, cfg.seed, &SynthConfig { scans: index + 1, ..cfg.clone() })?.remove(index);
    let scan = generate_scan(&stats, index, cfg.seed, &cfg)?;
    let [w, d, _] = scan.room;
    let px_per_m = 900.0 / w.max(d);
    let panel = ((w * px_per_m) as u32 + 60, (d * px_per_m) as u32 + 90);
    ksgn_eval::plot::register_font()?;
    let title = |n: usize| {
        [
            format!("box layout: {} objects placed", layout.objects.len()),
            format!("generated scan: {} vertices, {} objects seen", scan.vertices.len(), n),
        ]
    };
    let titles = title(scan.objects.len());
    ksgn_eval::plot::write_png(&out, (2 * panel.0, panel.1), |root| {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (left, right) = root.split_horizontally(panel.0);
        for (area, t) in [(&left, &titles[0]), (&right, &titles[1])] {
            area.titled(t, ("sans-serif", 20)).map_err(e)?;
        }
        let to_px = |x: f64, y: f64| (30 + (x * px_per_m) as i32, 60 + ((d - y) * px_per_m) as i32);
        // Boxes, lowest top first; the floor as an outline only.
        let mut objects: Vec<_> =
            layout.objects.iter().filter(|o| o.label != "floor" && o.label != "ceiling").collect();
        objects.sort_by(|a, b| a.max[2].total_cmp(&b.max[2]));
        for o in objects {
            let corners: Vec<(i32, i32)> =
                o.rule_object().footprint().corners().iter().map(|c| to_px(c[0], c[1])).collect();
            let [r, g, b] = o.color;
            left.draw(&Polygon::new(corners.clone(), RGBColor(r, g, b).mix(0.85).filled())).map_err(e)?;
            let mut ring = corners.clone();
            ring.push(corners[0]);
            left.draw(&PathElement::new(ring, BLACK.stroke_width(1))).map_err(e)?;
            let c = o.rule_object().centre();
            if o.size[0] * o.size[1] > 0.15 && !o.shape.is_structural() {
                left.draw(&Text::new(o.label.clone(), to_px(c[0] - 0.2, c[1]), ("sans-serif", 12))).map_err(e)?;
            }
        }
        // Without the ceiling (it would cover everything) and the floor (it would fill the gaps).
        let hidden: Vec<u32> =
            scan.objects.iter().filter(|o| o.label == "ceiling" || o.label == "floor").map(|o| o.id).collect();
        let mut points: Vec<_> = scan.vertices.iter().filter(|v| !hidden.contains(&(v.object_id as u32))).collect();
        points.sort_by(|a, b| a.position[2].total_cmp(&b.position[2]));
        for v in points {
            let [r, g, b] = v.color;
            // The scan is written turned (ScanFrame); drawn in the room frame beside its layout.
            let q = scan.frame.to_room(v.position.map(f64::from));
            let p = to_px(q[0], q[1]);
            right.draw(&Rectangle::new([p, (p.0 + 1, p.1 + 1)], RGBColor(r, g, b).filled())).map_err(e)?;
        }
        Ok(())
    })?;
    println!("scan {} ({}): written {}", index, scan.scan_id, out.display());
    Ok(())
}
