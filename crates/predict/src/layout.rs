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
const ROW_GAP: f64 = 56.0;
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

/// One piece of text, drawn left-aligned inside `rect` (vertically centred).
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub text: String,
    pub rect: Rect,
    pub size: f64,
    pub bold: bool,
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
        let mut y = margin + 30.0; // below the title
        let mut rects: Vec<Option<Rect>> = vec![None; n];
        let mut graph_w: f64 = 0.0;
        for d in 0..=depth.iter().copied().max().unwrap_or(0) {
            let mut layer: Vec<usize> = (0..n).filter(|&i| depth[i] == d).collect();
            let carrier_x = |i: usize| carrier[i].and_then(|(c, _)| rects[c]).map_or(0.0, |r| r.x);
            layer.sort_by(|&a, &b| carrier_x(a).total_cmp(&carrier_x(b)).then(g.objects[a].id.cmp(&g.objects[b].id)));
            let mut x = margin;
            for i in layer {
                let w = text_width(&node_text(i), FONT) + 2.0 * PAD;
                if x > margin && x + w > margin + MAX_ROW_W {
                    x = margin;
                    y += NODE_H + ROW_GAP;
                }
                rects[i] = Some(Rect { x, y, w, h: NODE_H });
                x += w + NODE_GAP;
                graph_w = graph_w.max(x);
            }
            y += NODE_H + ROW_GAP;
        }
        let title = format!("scene graph of {}: {n} objects, {} relationships", g.scan_id, g.relationships.len());
        let title_rect = Rect { x: margin, y: margin, w: text_width(&title, 14.0), h: 18.0 };
        let mut labels = vec![Label { text: title, rect: title_rect, size: 14.0, bold: true }];
        let mut nodes = Vec::with_capacity(n);
        for (i, o) in g.objects.iter().enumerate() {
            let rect = rects[i].expect("every object is in a layer");
            nodes.push(NodeBox { id: o.id, rect, fill: class_color(o.class_index) });
            let text = node_text(i);
            let text_rect =
                Rect { x: rect.x + PAD, y: rect.y + (NODE_H - TEXT_H) / 2.0, w: text_width(&text, FONT), h: TEXT_H };
            labels.push(Label { text, rect: text_rect, size: FONT, bold: false });
        }
        let mut arrows = Vec::new();
        let mut used_support: Vec<&str> = Vec::new();
        let mut others = Vec::new();
        for r in &g.relationships {
            let (Some(&s), Some(&o)) = (index.get(&r.subject), index.get(&r.object)) else { continue };
            if is_support(&r.predicate) {
                let (a, b) = (rects[s].expect("laid out"), rects[o].expect("laid out"));
                // From the carried object's top to the carrier's bottom (or side by side in a row).
                let (from, to) = if a.y > b.y {
                    ((a.x + a.w / 2.0, a.y), (b.x + b.w / 2.0, b.y + b.h))
                } else {
                    ((a.x + a.w / 2.0, a.y + a.h), (b.x + b.w / 2.0, b.y))
                };
                arrows.push(Arrow { from, to, color: support_color(&r.predicate) });
                if !used_support.contains(&r.predicate.as_str()) {
                    used_support.push(&r.predicate);
                }
            } else {
                others.push(r);
            }
        }
        // The column beside the graph: the arrow legend, then the other relationships by score.
        let list_x = graph_w.max(400.0) + 30.0;
        let mut ly = margin + 30.0;
        let mut list_w: f64 = 0.0;
        let mut line = |labels: &mut Vec<Label>, text: String, indent: f64, bold: bool, ly: &mut f64| {
            let w = text_width(&text, FONT);
            list_w = list_w.max(indent + w);
            labels.push(Label { text, rect: Rect { x: list_x + indent, y: *ly, w, h: TEXT_H }, size: FONT, bold });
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
