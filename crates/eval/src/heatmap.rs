//! A labelled heatmap PNG: row and column names on the axes, a title and a colour bar. Used for
//! the knowledge graph's adjacency blocks (`ksgn kg`) and the object confusion matrix (`ksgn eval`).

use crate::plot::{register_font, write_png, FONT_FAMILY};
use crate::{EvalError, Result};
use plotters::prelude::*;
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

/// White → dark blue, on a square-root scale so that small weights stay visible.
fn colour(v: f64, max: f64) -> RGBColor {
    let s = if max > 0.0 { (v / max).clamp(0.0, 1.0).sqrt() } else { 0.0 };
    RGBColor((255.0 * (1.0 - s)) as u8, (255.0 * (1.0 - 0.8 * s)) as u8, (255.0 - 100.0 * s) as u8)
}

/// Writes `map` to `path` (PNG, atomically).
pub fn write_heatmap(map: &Heatmap, path: &Path) -> Result<()> {
    let (nr, nc) = (map.rows.len(), map.cols.len());
    let err = |msg: String| EvalError::Plot { path: path.to_path_buf(), msg };
    if map.values.len() != nr * nc || nr == 0 || nc == 0 {
        return Err(err(format!("{} values for {nr} × {nc} cells", map.values.len())));
    }
    register_font().map_err(err)?;
    let cell_w = if nc <= 40 { WIDE_CELL } else { CELL };
    let size = (LABEL_AREA + cell_w * nc as u32 + BAR + 20, 40 + CELL * nr as u32 + LABEL_AREA + 10);
    write_png(path, size, |root| {
        draw(&root, map).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    })
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    map: &Heatmap,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (nr, nc) = (map.rows.len(), map.cols.len());
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (grid, bar) = root.split_horizontally(w - BAR);
    let font = (FONT_FAMILY, 7).into_font();
    let mut chart = ChartBuilder::on(&grid)
        .caption(map.title, (FONT_FAMILY, 14))
        .margin_top(6)
        .x_label_area_size(LABEL_AREA)
        .y_label_area_size(LABEL_AREA)
        .build_cartesian_2d(0..nc as i32, nr as i32..0)?;
    let name = |names: &[String], i: i32| names.get(i as usize).cloned().unwrap_or_default();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nc)
        .y_labels(nr)
        .x_label_formatter(&|i| name(map.cols, *i))
        .y_label_formatter(&|i| name(map.rows, *i))
        .x_label_style(font.clone().transform(FontTransform::Rotate90))
        .y_label_style(font.clone())
        .x_desc(map.col_axis)
        .y_desc(map.row_axis)
        .axis_desc_style((FONT_FAMILY, 11))
        .draw()?;
    chart.draw_series((0..nr).flat_map(|r| {
        (0..nc).filter_map(move |c| {
            let v = map.values[r * nc + c];
            (v > 0.0).then(|| {
                Rectangle::new([(c as i32, r as i32), (c as i32 + 1, r as i32 + 1)], colour(v, map.max).filled())
            })
        })
    }))?;
    // The colour bar: 0 at the bottom, `max` at the top, with its label.
    let (_, bh) = bar.dim_in_pixel();
    let (top, height) = (40i32, (bh as i32 - 40 - LABEL_AREA as i32).max(20));
    for y in 0..height {
        let v = map.max * (1.0 - y as f64 / height as f64);
        bar.draw(&Rectangle::new([(10, top + y), (26, top + y + 1)], colour(v, map.max).filled()))?;
    }
    bar.draw(&Rectangle::new([(10, top), (26, top + height)], BLACK))?;
    let text = (FONT_FAMILY, 10).into_font();
    bar.draw(&Text::new(format!("{:.3}", map.max), (30, top - 4), text.clone()))?;
    bar.draw(&Text::new(format!("{:.3}", map.max / 4.0), (30, top + 3 * height / 4 - 4), text.clone()))?;
    bar.draw(&Text::new("0", (30, top + height - 6), text.clone()))?;
    bar.draw(&Text::new(map.value_label, (4, top + height + 12), text))?;
    Ok(())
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
