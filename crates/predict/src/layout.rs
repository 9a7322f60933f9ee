//! The built-in picture of a scene graph, laid out once and drawn twice (SVG and PNG), readable
//! at 30–80 objects: objects in layers by their support chain (floor and walls on top, what
//! stands on them below, and so on), support relationships as coloured arrows from the object
//! to what carries it, every other relationship as one line of a list beside the graph. Text
//! appears only in boxes that are placed apart (node boxes in rows, list lines in a column), so
//! no two labels overlap ([`GraphLayout::overlapping_labels`] checks it; the render test draws
//! the PNG and checks that every label's pixels stay inside its box).

use crate::graph::SceneGraph;
use crate::ply_io::class_color;
use std::collections::HashMap;

/// Font size of node labels and of list lines (px).
const FONT: f64 = 12.0;
/// Width of one character as a share of the font size: DejaVu Sans (the PNG's font) averages
/// about 0.55 em on labels like these; 0.62 leaves room (checked by the render test).
const CHAR_EM: f64 = 0.62;
const PAD: f64 = 6.0;
const NODE_H: f64 = 22.0;
/// Between layers (room for the arrows), and between the rows of one wrapped layer.
const ROW_GAP: f64 = 56.0;
const WRAP_GAP: f64 = 10.0;
/// Margin of a layer's band around its boxes.
const BAND_PAD: f64 = 6.0;
const NODE_GAP: f64 = 14.0;
const MAX_ROW_W: f64 = 1300.0;
const LINE_H: f64 = 17.0;
/// Height of a line of text's box (ascender to descender of DejaVu Sans at [`FONT`]).
const TEXT_H: f64 = 15.0;
/// List lines beyond this are summarised (all relationships are in `triplets.txt`).
pub const MAX_LIST_LINES: usize = 60;

/// Approximate rendered width of `text` at `size` px.
pub fn text_width(text: &str, size: f64) -> f64 {
    text.chars().count() as f64 * size * CHAR_EM
}

/// An axis-aligned box, top-left corner and size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl Rect {
    fn intersects(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
}

/// One piece of text, drawn left-aligned inside `rect` (vertically centred), in `color`.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub text: String,
    pub rect: Rect,
    pub size: f64,
    pub bold: bool,
    pub color: [u8; 3],
}

/// WCAG 2 relative luminance of an sRGB colour (0 black, 1 white).
pub fn relative_luminance(c: [u8; 3]) -> f64 {
    let lin = |x: u8| {
        let x = x as f64 / 255.0;
        if x <= 0.039_28 {
            x / 12.92
        } else {
            ((x + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2])
}

/// WCAG 2 contrast ratio of two colours (1 to 21).
pub fn contrast_ratio(a: [u8; 3], b: [u8; 3]) -> f64 {
    let (la, lb) = (relative_luminance(a), relative_luminance(b));
    (la.max(lb) + 0.05) / (la.min(lb) + 0.05)
}

/// Black or white, whichever contrasts more with `fill`.
pub fn text_color_on(fill: [u8; 3]) -> [u8; 3] {
    const BLACK: [u8; 3] = [0, 0, 0];
    const WHITE: [u8; 3] = [255, 255, 255];
    if contrast_ratio(fill, BLACK) >= contrast_ratio(fill, WHITE) {
        BLACK
    } else {
        WHITE
    }
}

/// An object's box, filled with its class colour.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeBox {
    pub id: u32,
    pub rect: Rect,
    pub fill: [u8; 3],
}

/// A support relationship: from the top of the carried object to the bottom of its carrier.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrow {
    pub from: (f64, f64),
    pub to: (f64, f64),
    pub color: [u8; 3],
}

/// A colour swatch of the legend.
#[derive(Debug, Clone, PartialEq)]
pub struct Swatch {
    pub rect: Rect,
    pub color: [u8; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphLayout {
    pub width: f64,
    pub height: f64,
    pub nodes: Vec<NodeBox>,
    pub arrows: Vec<Arrow>,
    pub swatches: Vec<Swatch>,
    pub labels: Vec<Label>,
    /// One shaded band per layer, behind its boxes.
    pub bands: Vec<Rect>,
}

/// Is `predicate` one that carries its object (the support group of the study's tables)?
fn is_support(predicate: &str) -> bool {
    ksgn_eval::PredicateGroup::of(predicate) == Some(ksgn_eval::PredicateGroup::Support)
}

/// Arrow colour of a support predicate (a fixed, distinguishable palette).
fn support_color(predicate: &str) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 9] = [
        [31, 119, 180],
        [214, 39, 40],
        [44, 160, 44],
        [148, 103, 189],
        [255, 127, 14],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
        [127, 127, 127],
    ];
    let i = ksgn_eval::PredicateGroup::Support.predicates().iter().position(|p| *p == predicate).unwrap_or(8);
    PALETTE[i % PALETTE.len()]
}

/// The arrows of the support relationships `(carried, carrier, colour)` between laid-out boxes:
/// from the carried object's top to the carrier's bottom (or the other way round when the carrier
/// is lower), each end at its own port, the ports of an edge spread evenly along it in the order of
/// the boxes at the other ends (so arrows into one carrier neither meet nor cross each other).
fn support_arrows(support: &[(usize, usize, [u8; 3])], rects: &[Option<Rect>]) -> Vec<Arrow> {
    let rect = |i: usize| rects[i].expect("laid out");
    let center_x = |i: usize| rect(i).x + rect(i).w / 2.0;
    // Which edge of each box an arrow end uses: (box, bottom?) → arrow ends there.
    let mut ends: HashMap<(usize, bool), Vec<(usize, bool)>> = HashMap::new();
    for (k, &(s, o, _)) in support.iter().enumerate() {
        let carried_below = rect(s).y > rect(o).y;
        ends.entry((s, !carried_below)).or_default().push((k, true));
        ends.entry((o, carried_below)).or_default().push((k, false));
    }
    let mut points = vec![[(0.0, 0.0); 2]; support.len()];
    for ((b, bottom), mut list) in ends {
        let other = |&(k, is_from): &(usize, bool)| if is_from { support[k].1 } else { support[k].0 };
        list.sort_by(|a, c| center_x(other(a)).total_cmp(&center_x(other(c))).then(a.0.cmp(&c.0)));
        let r = rect(b);
        let m = list.len() as f64;
        for (j, end) in list.iter().enumerate() {
            let x = r.x + r.w * (j as f64 + 1.0) / (m + 1.0);
            let y = if bottom { r.y + r.h } else { r.y };
            points[end.0][usize::from(!end.1)] = (x, y);
        }
    }
    support.iter().zip(points).map(|(&(_, _, color), [from, to])| Arrow { from, to, color }).collect()
}

impl GraphLayout {
    /// Lays out `g` (deterministic: layers by support depth, within a layer by the position of
    /// the carrier, then by id).
    pub fn of(g: &SceneGraph) -> GraphLayout {
        let n = g.objects.len();
        let index: HashMap<u32, usize> = g.objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
        // The best-scored support relationship of each object is its carrier for the layering.
        let mut carrier: Vec<Option<(usize, f32)>> = vec![None; n];
        for r in g.relationships.iter().filter(|r| is_support(&r.predicate)) {
            if let (Some(&s), Some(&o)) = (index.get(&r.subject), index.get(&r.object)) {
                if s != o && carrier[s].is_none_or(|(_, best)| r.score > best) {
                    carrier[s] = Some((o, r.score));
                }
            }
        }
        // Depth along the carrier chain; a cycle stops at n steps.
        let depth: Vec<usize> = (0..n)
            .map(|mut i| {
                let mut d = 0;
                while let Some((c, _)) = carrier[i] {
                    d += 1;
                    i = c;
                    if d >= n {
                        break;
                    }
                }
                d
            })
            .collect();
        let node_text =
            |i: usize| format!("{} {} ({:.2})", g.objects[i].id, g.objects[i].class, g.objects[i].probability);
        let margin = 20.0;
        let mut y = margin + 30.0 + BAND_PAD; // below the title
        let mut rects: Vec<Option<Rect>> = vec![None; n];
        let mut graph_w: f64 = 0.0;
        let mut band_rows = Vec::new();
        for d in 0..=depth.iter().copied().max().unwrap_or(0) {
            let mut layer: Vec<usize> = (0..n).filter(|&i| depth[i] == d).collect();
            // Children in the order of their carriers (left to right, then row by row), so that
            // each object sits near what carries it.
            let carrier_key = |i: usize| carrier[i].and_then(|(c, _)| rects[c]).map_or((0.0, 0.0), |r| (r.y, r.x));
            layer.sort_by(|&a, &b| {
                let (ka, kb) = (carrier_key(a), carrier_key(b));
                ka.0.total_cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(g.objects[a].id.cmp(&g.objects[b].id))
            });
            let top = y;
            let mut x = margin;
            for i in layer {
                let w = text_width(&node_text(i), FONT) + 2.0 * PAD;
                if x > margin && x + w > margin + MAX_ROW_W {
                    x = margin;
                    y += NODE_H + WRAP_GAP;
                }
                rects[i] = Some(Rect { x, y, w, h: NODE_H });
                x += w + NODE_GAP;
                graph_w = graph_w.max(x);
            }
            band_rows.push((top, y + NODE_H));
            y += NODE_H + ROW_GAP;
        }
        let bands: Vec<Rect> = band_rows
            .into_iter()
            .map(|(top, bottom)| Rect {
                x: margin - BAND_PAD,
                y: top - BAND_PAD,
                w: graph_w - NODE_GAP - margin + 2.0 * BAND_PAD,
                h: bottom - top + 2.0 * BAND_PAD,
            })
            .collect();
        let title = format!("scene graph of {}: {n} objects, {} relationships", g.scan_id, g.relationships.len());
        let title_rect = Rect { x: margin, y: margin, w: text_width(&title, 14.0), h: 18.0 };
        let mut labels = vec![Label { text: title, rect: title_rect, size: 14.0, bold: true, color: [0, 0, 0] }];
        let mut nodes = Vec::with_capacity(n);
        for (i, o) in g.objects.iter().enumerate() {
            let rect = rects[i].expect("every object is in a layer");
            let fill = class_color(o.class_index, &o.class);
            nodes.push(NodeBox { id: o.id, rect, fill });
            let text = node_text(i);
            let text_rect =
                Rect { x: rect.x + PAD, y: rect.y + (NODE_H - TEXT_H) / 2.0, w: text_width(&text, FONT), h: TEXT_H };
            labels.push(Label { text, rect: text_rect, size: FONT, bold: false, color: text_color_on(fill) });
        }
        let mut support = Vec::new();
        let mut used_support: Vec<&str> = Vec::new();
        let mut others = Vec::new();
        for r in &g.relationships {
            let (Some(&s), Some(&o)) = (index.get(&r.subject), index.get(&r.object)) else { continue };
            if is_support(&r.predicate) {
                support.push((s, o, support_color(&r.predicate)));
                if !used_support.contains(&r.predicate.as_str()) {
                    used_support.push(&r.predicate);
                }
            } else {
                others.push(r);
            }
        }
        let arrows = support_arrows(&support, &rects);
        // The column beside the graph: the arrow legend, then the other relationships by score.
        let list_x = graph_w.max(400.0) + 30.0;
        let mut ly = margin + 30.0;
        let mut list_w: f64 = 0.0;
        let mut line = |labels: &mut Vec<Label>, text: String, indent: f64, bold: bool, ly: &mut f64| {
            let w = text_width(&text, FONT);
            list_w = list_w.max(indent + w);
            let rect = Rect { x: list_x + indent, y: *ly, w, h: TEXT_H };
            labels.push(Label { text, rect, size: FONT, bold, color: [0, 0, 0] });
            *ly += LINE_H;
        };
        let mut swatches = Vec::new();
        line(&mut labels, "support (arrow: object → what carries it)".into(), 0.0, true, &mut ly);
        used_support.sort_unstable();
        for p in &used_support {
            swatches.push(Swatch { rect: Rect { x: list_x, y: ly + 3.0, w: 16.0, h: 9.0 }, color: support_color(p) });
            line(&mut labels, p.to_string(), 22.0, false, &mut ly);
        }
        if used_support.is_empty() {
            line(&mut labels, "(none predicted)".into(), 22.0, false, &mut ly);
        }
        ly += LINE_H / 2.0;
        others.sort_by(|a, b| b.score.total_cmp(&a.score).then((a.subject, a.object).cmp(&(b.subject, b.object))));
        line(&mut labels, format!("other relationships ({}), by score", others.len()), 0.0, true, &mut ly);
        for r in others.iter().take(MAX_LIST_LINES) {
            let text = format!(
                "{} — {} — {} ({:.2})",
                g.object_label(r.subject),
                r.predicate,
                g.object_label(r.object),
                r.score
            );
            line(&mut labels, text, 0.0, false, &mut ly);
        }
        if others.len() > MAX_LIST_LINES {
            line(
                &mut labels,
                format!("… and {} more (triplets.txt lists all)", others.len() - MAX_LIST_LINES),
                0.0,
                false,
                &mut ly,
            );
        }
        let title_w = labels[0].rect.x + labels[0].rect.w;
        GraphLayout {
            width: (list_x + list_w + margin).max(title_w + margin).ceil(),
            height: y.max(ly + margin).ceil(),
            nodes,
            arrows,
            swatches,
            labels,
            bands,
        }
    }

    /// Pairs of labels (indices) whose boxes intersect; empty for every layout [`GraphLayout::of`] makes.
    pub fn overlapping_labels(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for i in 0..self.labels.len() {
            for j in i + 1..self.labels.len() {
                if self.labels[i].rect.intersects(&self.labels[j].rect) {
                    out.push((i, j));
                }
            }
        }
        out
    }
}
