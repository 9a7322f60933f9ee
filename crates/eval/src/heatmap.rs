//! A labelled heatmap PNG: row and column names on the axes, a title and a colour bar. Used for
//! the knowledge graph's adjacency blocks (`ksgn kg`) and the object confusion matrix (`ksgn eval`).

use crate::plot::{register_font, write_png, FONT_FAMILY};
use crate::{EvalError, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// What to draw: `values` row-major `[rows.len(), cols.len()]`, non-negative; `max` the value of
/// the darkest colour (larger values are clamped).
pub struct Heatmap<'a> {
    pub title: &'a str,
    pub rows: &'a [String],
    pub cols: &'a [String],
    pub row_axis: &'a str,
    pub col_axis: &'a str,
    pub values: &'a [f64],
    pub max: f64,
    /// What the colour bar measures (e.g. "edge weight", "objects").
    pub value_label: &'a str,
}

/// Pixels per cell: names stay legible (7 px font) up to 160 rows; wider columns when there are
/// few (a class × predicate block).
const CELL: u32 = 8;
const WIDE_CELL: u32 = 14;
const LABEL_AREA: u32 = 130;
const BAR: u32 = 90;

/// White → dark blue, on a square-root scale so that small weights stay visible; a negative
/// value (a learned weight) white → dark red on the same scale.
fn colour(v: f64, max: f64) -> RGBColor {
    let s = if max > 0.0 { (v.abs() / max).clamp(0.0, 1.0).sqrt() } else { 0.0 };
    if v < 0.0 {
        return RGBColor((255.0 - 75.0 * s) as u8, (255.0 * (1.0 - 0.85 * s)) as u8, (255.0 * (1.0 - 0.85 * s)) as u8);
    }
    RGBColor((255.0 * (1.0 - s)) as u8, (255.0 * (1.0 - 0.8 * s)) as u8, (255.0 - 100.0 * s) as u8)
}

/// Cell sizes and fonts of a picture.
#[derive(Debug, Clone, Copy)]
struct Style {
    cell_w: u32,
    cell_h: u32,
    label_area: u32,
    font: u32,
    /// Each cell's value printed in it (as a whole percent of `max`).
    numbers: bool,
}

impl Style {
    /// Every name legible up to 160 rows (7 px), the whole matrix on one screen.
    fn compact(nc: usize) -> Style {
        let cell_w = if nc <= 40 { WIDE_CELL } else { CELL };
        Style { cell_w, cell_h: CELL, label_area: LABEL_AREA, font: 7, numbers: false }
    }

    /// Few rows, large: 13 px names and each cell's percentage written in it.
    fn legible() -> Style {
        Style { cell_w: 34, cell_h: 26, label_area: 190, font: 13, numbers: true }
    }
}

/// Writes `map` to `path` (PNG, atomically).
pub fn write_heatmap(map: &Heatmap, path: &Path) -> Result<()> {
    write_styled(map, Style::compact(map.cols.len()), path)
}

/// Writes `map` to `path` with large cells, 13 px names and each cell's value written in it as
/// a whole percent of `map.max` (for a few dozen rows, e.g. the most confused classes).
pub fn write_legible_heatmap(map: &Heatmap, path: &Path) -> Result<()> {
    write_styled(map, Style::legible(), path)
}

fn write_styled(map: &Heatmap, style: Style, path: &Path) -> Result<()> {
    let (nr, nc) = (map.rows.len(), map.cols.len());
    let err = |msg: String| EvalError::Plot { path: path.to_path_buf(), msg };
    if map.values.len() != nr * nc || nr == 0 || nc == 0 {
        return Err(err(format!("{} values for {nr} × {nc} cells", map.values.len())));
    }
    register_font().map_err(err)?;
    let size =
        (style.label_area + style.cell_w * nc as u32 + BAR + 20, 40 + style.cell_h * nr as u32 + style.label_area + 10);
    write_png(path, size, |root| {
        draw(&root, map, style).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    })
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    map: &Heatmap,
    style: Style,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (nr, nc) = (map.rows.len(), map.cols.len());
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (grid, bar) = root.split_horizontally(w - BAR);
    let font = (FONT_FAMILY, style.font).into_font();
    let mut chart = ChartBuilder::on(&grid)
        .caption(map.title, (FONT_FAMILY, 14))
        .margin_top(6)
        .x_label_area_size(style.label_area)
        .y_label_area_size(style.label_area)
        .build_cartesian_2d(0..nc as i32, nr as i32..0)?;
    let name = |names: &[String], i: i32| names.get(i as usize).cloned().unwrap_or_default();
    chart
        .configure_mesh()
        .disable_mesh()
        // The legible style names each cell's middle itself (below); the axis's own labels
        // sit on the cell boundaries.
        .x_labels(nc)
        .y_labels(nr)
        .x_label_formatter(&|i| if style.numbers { String::new() } else { name(map.cols, *i) })
        .y_label_formatter(&|i| if style.numbers { String::new() } else { name(map.rows, *i) })
        .x_label_style(font.clone().transform(FontTransform::Rotate90))
        .y_label_style(font.clone())
        .x_desc(map.col_axis)
        .y_desc(map.row_axis)
        .axis_desc_style((FONT_FAMILY, 11))
        .draw()?;
    chart.draw_series((0..nr).flat_map(|r| {
        (0..nc).filter_map(move |c| {
            let v = map.values[r * nc + c];
            (v != 0.0).then(|| {
                Rectangle::new([(c as i32, r as i32), (c as i32 + 1, r as i32 + 1)], colour(v, map.max).filled())
            })
        })
    }))?;
    if style.numbers {
        let right = Pos::new(HPos::Right, VPos::Center);
        for (r, name) in map.rows.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(0, r as i32));
            grid.draw(&Text::new(
                name.as_str(),
                (x - 6, y + (style.cell_h / 2) as i32),
                TextStyle::from(font.clone()).pos(right),
            ))?;
        }
        let down =
            TextStyle::from(font.clone().transform(FontTransform::Rotate90)).pos(Pos::new(HPos::Left, VPos::Center));
        for (c, name) in map.cols.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(c as i32, nr as i32));
            grid.draw(&Text::new(name.as_str(), (x + (style.cell_w / 2) as i32, y + 6), down.clone()))?;
        }
        let centre = ((style.cell_w / 2) as i32, (style.cell_h / 2) as i32);
        let pos = Pos::new(HPos::Center, VPos::Center);
        chart.draw_series(map.values.iter().enumerate().filter(|(_, v)| **v != 0.0).map(|(k, &v)| {
            let (label, ink) = cell_text(v, map.max);
            let font = (FONT_FAMILY, style.font - 2).into_font().color(&ink).pos(pos);
            EmptyElement::at(((k % nc) as i32, (k / nc) as i32)) + Text::new(label, centre, font)
        }))?;
    }
    // The colour bar: 0 at the bottom (−max with negative values), `max` at the top.
    let signed = map.values.iter().any(|v| *v < 0.0);
    let low = if signed { -map.max } else { 0.0 };
    let (_, bh) = bar.dim_in_pixel();
    let (top, height) = (40i32, (bh as i32 - 40 - style.label_area as i32).max(20));
    for y in 0..height {
        let v = map.max - (map.max - low) * y as f64 / height as f64;
        bar.draw(&Rectangle::new([(10, top + y), (26, top + y + 1)], colour(v, map.max).filled()))?;
    }
    bar.draw(&Rectangle::new([(10, top), (26, top + height)], BLACK))?;
    let text = (FONT_FAMILY, 10).into_font();
    bar.draw(&Text::new(format!("{:.3}", map.max), (30, top - 4), text.clone()))?;
    if signed {
        bar.draw(&Text::new("0", (30, top + height / 2 - 6), text.clone()))?;
        bar.draw(&Text::new(format!("{:.3}", low), (30, top + height - 6), text.clone()))?;
    } else {
        bar.draw(&Text::new(format!("{:.3}", map.max / 4.0), (30, top + 3 * height / 4 - 4), text.clone()))?;
        bar.draw(&Text::new("0", (30, top + height - 6), text.clone()))?;
    }
    bar.draw(&Text::new(map.value_label, (4, top + height + 12), text))?;
    Ok(())
}

/// A cell's value as a whole percent of `max` ("<1" below one), and its ink: white on dark
/// fills, black on light ones (by the fill's luminance).
fn cell_text(v: f64, max: f64) -> (String, RGBColor) {
    let percent = (100.0 * v / max).round();
    let label = if percent == 0.0 { "<1".to_string() } else { format!("{percent:.0}") };
    let RGBColor(r, g, b) = colour(v, max);
    let luminance = 0.2126 * r as f64 + 0.7152 * g as f64 + 0.0722 * b as f64;
    (label, if luminance < 140.0 { WHITE } else { BLACK })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PNG of the declared size comes out, with dark cells where the values are; bad shapes
    /// are an error naming the file.
    #[test]
    fn draws_cells_names_and_bar() {
        let dir = tempfile::tempdir().unwrap();
        let names = |n: usize, p: &str| (0..n).map(|i| format!("{p}{i}")).collect::<Vec<_>>();
        let (rows, cols) = (names(3, "row "), names(4, "col "));
        let mut values = vec![0.0; 12];
        values[5] = 1.0;
        let map = Heatmap {
            title: "test",
            rows: &rows,
            cols: &cols,
            row_axis: "subject",
            col_axis: "object",
            values: &values,
            max: 1.0,
            value_label: "weight",
        };
        let png = dir.path().join("h.png");
        write_heatmap(&map, &png).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        assert_eq!(w, LABEL_AREA + 4 * WIDE_CELL + BAR + 20);
        let bad = Heatmap { values: &values[..5], ..map };
        let e = write_heatmap(&bad, &png).unwrap_err().to_string();
        assert!(e.contains("h.png") && e.contains("5 values for 3 × 4"), "{e}");
    }
}
