//! Convergence plots like the paper's Fig. 4: one curve per model of a value (validation RE,
//! training loss) against the iteration, written as PNG and SVG. A curve over several seeds is
//! their mean with a shaded min–max band ([`seed_band`]).
//!
//! Text is laid out and rasterised with `ab_glyph` from DejaVu Sans embedded in the binary
//! (`data/DejaVuSans.ttf`, Bitstream Vera licence, see `data/SOURCES.md`), so the plots need
//! neither fontconfig nor installed fonts.

use crate::{EvalError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::OnceLock;

/// One point of a curve: the value (over several seeds, their mean) and the band drawn around it
/// (min and max over the seeds; both equal to `value` for one seed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub iteration: u64,
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

impl CurvePoint {
    /// A point without a band.
    pub fn new(iteration: u64, value: f64) -> CurvePoint {
        CurvePoint { iteration, value, low: value, high: value }
    }

    /// The point with its value and band multiplied by `factor` (fractions to percent).
    pub fn scaled(self, factor: f64) -> CurvePoint {
        CurvePoint { value: factor * self.value, low: factor * self.low, high: factor * self.high, ..self }
    }
}

/// The mean over seeds with its min–max band, at the iterations every seed's curve has (runs of
/// one study share a validation interval, so these are all of them).
pub fn seed_band(seeds: &[Vec<CurvePoint>]) -> Vec<CurvePoint> {
    let Some(first) = seeds.first() else { return Vec::new() };
    first
        .iter()
        .filter_map(|p| {
            let values: Vec<f64> = seeds
                .iter()
                .map(|c| c.iter().find(|q| q.iteration == p.iteration).map(|q| q.value))
                .collect::<Option<_>>()?;
            let finite = values.iter().all(|v| v.is_finite());
            let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let mean = if finite { values.iter().sum::<f64>() / values.len() as f64 } else { f64::NAN };
            Some(CurvePoint { iteration: p.iteration, value: mean, low: lo, high: hi })
        })
        .collect()
}

const FONT: &[u8] = include_bytes!("../data/DejaVuSans.ttf");
pub const FONT_FAMILY: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 560);
/// Colour-blind-safe palette (Okabe–Ito), then plotters' palette for more curves.
const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process), so that plots
/// have text on machines without system fonts. Other crates' plots call it too.
pub fn register_font() -> std::result::Result<(), String> {
    static REGISTERED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "the embedded DejaVu Sans font did not parse".to_string())
        })
        .clone()
}

/// Draws a `size` bitmap with `draw` and writes it to `path` as a PNG, atomically. The image is
/// encoded in memory and written by `write_atomic`, so a failed write (a full disk, a file-size
/// limit) is an error naming the file; plotters' own PNG file writer lets a short write pass.
pub fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
) -> Result<()> {
    let err = |msg: String| EvalError::Plot { path: path.to_path_buf(), msg };
    let mut rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area()).map_err(err)?;
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&rgb))
        .map_err(|e| err(format!("encoding the PNG: {e}")))?;
    Ok(ksgn_plumbing::write_atomic(path, &bytes)?)
}

fn colour(i: usize) -> RGBColor {
    if i < COLOURS.len() {
        COLOURS[i]
    } else {
        let c = Palette99::pick(i).to_rgba();
        RGBColor(c.0, c.1, c.2)
    }
}

/// Axis ranges over the finite points (a unit range when there are none or all are equal).
fn ranges(curves: &[(String, Vec<CurvePoint>)]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let pts = curves.iter().flat_map(|(_, c)| c.iter()).filter(|p| p.value.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        x0 = x0.min(p.iteration as f64);
        x1 = x1.max(p.iteration as f64);
        y0 = y0.min(p.value).min(p.low);
        y1 = y1.max(p.value).max(p.high);
    }
    if !x0.is_finite() {
        return (0.0..1.0, 0.0..1.0);
    }
    if x1 <= x0 {
        // One iteration: it sits in the middle, between the integers on either side.
        x0 = (x0 - 1.0).max(0.0);
        x1 = x0 + 2.0;
    }
    let pad = if y1 > y0 { 0.05 * (y1 - y0) } else { 0.5f64.max(0.05 * y0.abs()) };
    (x0..x1, (y0 - pad)..(y1 + pad))
}

/// Legend away from where the curves end: rising curves (validation RE) end high, so the legend
/// goes to the lower right; falling ones (loss) end low, so it goes to the upper right.
fn legend_position(curves: &[(String, Vec<CurvePoint>)], yr: &std::ops::Range<f64>) -> SeriesLabelPosition {
    let ends: Vec<f64> = curves
        .iter()
        .filter_map(|(_, c)| c.iter().rev().find(|p| p.value.is_finite()))
        .map(|p| (p.value - yr.start) / (yr.end - yr.start))
        .collect();
    let mean = ends.iter().sum::<f64>() / ends.len().max(1) as f64;
    if mean > 0.5 {
        SeriesLabelPosition::LowerRight
    } else {
        SeriesLabelPosition::UpperRight
    }
}

/// plotters' default number of axis labels.
const MAX_X_LABELS: usize = 11;

/// At most one x label per integer: iterations are whole, and a short range labelled at
/// plotters' fractional steps reads `100 100 100 … 101` once printed without decimals. A span
/// of 10 or more gets the default count (whose steps are then whole anyway).
fn x_label_count(xr: &std::ops::Range<f64>) -> usize {
    let span = (xr.end - xr.start).max(0.0).floor() as usize;
    (span + 1).clamp(1, MAX_X_LABELS)
}

/// The points of a curve that no line passes through: a curve with a single finite value
/// (a run validated once) would otherwise not be drawn at all.
fn lone_points(points: &[CurvePoint]) -> Vec<(f64, f64)> {
    let finite: Vec<(f64, f64)> =
        points.iter().filter(|p| p.value.is_finite()).map(|p| (p.iteration as f64, p.value)).collect();
    if finite.len() == 1 {
        finite
    } else {
        Vec::new()
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &[(String, Vec<CurvePoint>)],
    title: &str,
    y_label: &str,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (xr, yr) = ranges(curves);
    let yr_legend = yr.clone();
    let x_labels = x_label_count(&xr);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT_FAMILY, 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(xr, yr)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .x_labels(x_labels)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(y_label)
        .label_style((FONT_FAMILY, 14))
        .axis_desc_style((FONT_FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (i, (_, points)) in curves.iter().enumerate() {
        let band: Vec<&CurvePoint> =
            points.iter().filter(|p| p.value.is_finite() && p.low.is_finite() && p.high.is_finite()).collect();
        if band.iter().any(|p| p.high > p.low) {
            let outline = band
                .iter()
                .map(|p| (p.iteration as f64, p.high))
                .chain(band.iter().rev().map(|p| (p.iteration as f64, p.low)))
                .collect::<Vec<_>>();
            chart.draw_series(std::iter::once(Polygon::new(outline, colour(i).mix(0.18).filled()))).map_err(e)?;
        }
    }
    for (i, (label, points)) in curves.iter().enumerate() {
        let c = colour(i);
        let series = points.iter().filter(|p| p.value.is_finite()).map(|p| (p.iteration as f64, p.value));
        chart
            .draw_series(LineSeries::new(series, c.stroke_width(2)))
            .map_err(e)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(lone_points(points).into_iter().map(|p| Circle::new(p, 5, c.filled()))).map_err(e)?;
    }
    if !curves.is_empty() {
        chart
            .configure_series_labels()
            .label_font((FONT_FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(legend_position(curves, &yr_legend))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Draws `curves` (label, points; non-finite values skipped) into `out_png` and `out_svg`,
/// each written atomically.
pub fn convergence_plot(
    curves: &[(String, Vec<CurvePoint>)],
    title: &str,
    y_label: &str,
    out_png: &Path,
    out_svg: &Path,
) -> Result<()> {
    register_font().map_err(|msg| EvalError::Plot { path: out_png.to_path_buf(), msg })?;

    write_png(out_png, SIZE, |root| draw(root, curves, title, y_label))?;

    let mut svg = String::new();
    draw(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(), curves, title, y_label)
        .map_err(|msg| EvalError::Plot { path: out_svg.to_path_buf(), msg })?;
    Ok(ksgn_plumbing::write_atomic(out_svg, svg.as_bytes())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curves() -> Vec<(String, Vec<CurvePoint>)> {
        let curve = |f: fn(f64) -> f64| (0..50).map(|i| CurvePoint::new(i * 100, f(i as f64))).collect::<Vec<_>>();
        let seeds = [curve(|x| 1.0 - (-x / 5.0).exp()), curve(|x| 0.9 - (-x / 4.0).exp())];
        vec![
            ("SGPN".to_string(), curve(|x| 1.0 - (-x / 10.0).exp())),
            ("KSGN (external KG)".to_string(), seed_band(&seeds)),
            ("with NaN".to_string(), vec![CurvePoint::new(0, f64::NAN), CurvePoint::new(10, 0.5)]),
        ]
    }

    #[test]
    fn seed_band_is_mean_with_min_and_max() {
        let a = vec![CurvePoint::new(500, 0.2), CurvePoint::new(1000, 0.4)];
        let b = vec![CurvePoint::new(500, 0.4), CurvePoint::new(1000, 0.3), CurvePoint::new(1500, 0.5)];
        let band = seed_band(&[a, b]);
        assert_eq!(band.len(), 2, "1500 is not in every seed's curve");
        assert!((band[0].value - 0.3).abs() < 1e-12 && band[0].low == 0.2 && band[0].high == 0.4);
        assert!((band[1].value - 0.35).abs() < 1e-12 && band[1].low == 0.3 && band[1].high == 0.4);
        assert!(seed_band(&[]).is_empty());
    }

    /// Minimal well-formedness check: every start tag is closed in order.
    fn check_xml(text: &str) {
        let mut stack: Vec<String> = Vec::new();
        let mut rest = text;
        while let Some(start) = rest.find('<') {
            let end = rest[start..].find('>').expect("unterminated tag") + start;
            let tag = &rest[start + 1..end];
            rest = &rest[end + 1..];
            if tag.starts_with('?') || tag.starts_with('!') {
                continue;
            }
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop().as_deref(), Some(name.trim()), "mismatched </{name}>");
            } else if !tag.ends_with('/') {
                stack.push(tag.split_whitespace().next().unwrap().to_string());
            }
        }
        assert!(stack.is_empty(), "unclosed tags {stack:?}");
    }

    #[test]
    fn writes_valid_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("re.png"), dir.path().join("re.svg"));
        convergence_plot(&curves(), "Validation RE", "RE", &png, &svg).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&bytes[12..16], b"IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), SIZE);
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.trim_start().starts_with("<svg") || text.trim_start().starts_with("<?xml"));
        check_xml(&text);
        for needle in ["Validation RE", "SGPN", "KSGN (external KG)", "iteration", "<polyline", "<polygon"] {
            assert!(text.contains(needle), "{needle} missing from the SVG");
        }
        // no temporary file left behind
        let names: Vec<String> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        // text is rasterised: a different title gives a different PNG
        convergence_plot(&curves(), "Training loss", "RE", &png, &svg).unwrap();
        assert_ne!(std::fs::read(&png).unwrap(), bytes);
    }

    /// A 100-iteration run validated once: its point is drawn (a marker; a line through one
    /// point is invisible) and the x axis is labelled at whole iterations, each once.
    #[test]
    fn a_single_validation_is_a_marker_on_integer_ticks() {
        register_font().unwrap();
        let one = vec![("SGFN".to_string(), vec![CurvePoint::new(100, 7.5)])];
        let mut svg = String::new();
        draw(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(), &one, "t", "RE (%)").unwrap();
        assert!(svg.contains("<circle"), "no marker for the single point");
        // Every text element's content: the axis ticks are the numeric ones.
        let texts: Vec<&str> = svg.split("</text>").filter_map(|t| t.rsplit_once('>').map(|(_, x)| x.trim())).collect();
        let ticks: Vec<&str> = texts.iter().copied().filter(|t| t.parse::<u64>().is_ok()).collect();
        assert_eq!(ticks, ["99", "100", "101"], "x ticks (the y axis has decimals): {texts:?}");
        assert_eq!(x_label_count(&(100.0..104.0)), 5);
        assert_eq!(x_label_count(&(0.0..5000.0)), MAX_X_LABELS, "long axes keep plotters' default");
        // Curves of several points get no markers (the study's plots are unchanged).
        let two = vec![("a".to_string(), vec![CurvePoint::new(0, 1.0), CurvePoint::new(10, 2.0)])];
        let mut svg = String::new();
        draw(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(), &two, "t", "y").unwrap();
        assert!(!svg.contains("<circle"));
    }

    #[test]
    fn empty_and_degenerate_curves_still_plot() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("a.png"), dir.path().join("a.svg"));
        convergence_plot(&[], "nothing", "loss", &png, &svg).unwrap();
        let one = vec![("one".to_string(), vec![CurvePoint::new(5, 2.0)])];
        convergence_plot(&one, "one point", "loss", &png, &svg).unwrap();
        check_xml(&std::fs::read_to_string(&svg).unwrap());
        // A parent that is a file: the write fails and names the path.
        std::fs::write(dir.path().join("no"), b"a file").unwrap();
        let err = convergence_plot(&one, "t", "y", &dir.path().join("no/x.png"), &svg).unwrap_err();
        assert!(err.to_string().contains("no"), "{err}");
    }
}
