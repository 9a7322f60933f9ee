//! Pictures of a scene graph: Graphviz DOT, and the built-in layout ([`crate::layout`]) as SVG
//! and PNG, or the SVG through `dot -Tsvg` when asked and available.

use crate::error::{io_err, PredictError, Result};
use crate::graph::SceneGraph;
use crate::layout::GraphLayout;
use crate::ply_io::class_color;
use ksgn_plumbing::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// The shade of a layer's band behind its boxes.
const BAND_FILL: [u8; 3] = [240, 241, 245];

/// Whether to render the SVG through Graphviz.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DotBinary {
    /// Use `dot -Tsvg` when `dot` is on PATH, else the built-in renderer.
    #[default]
    Auto,
    /// Always use the built-in renderer.
    Never,
}

impl std::str::FromStr for DotBinary {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(DotBinary::Auto),
            "never" => Ok(DotBinary::Never),
            _ => Err(format!("'{s}': expected auto or never")),
        }
    }
}

/// Which renderer produced an SVG.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SvgRenderer {
    BuiltIn,
    Graphviz,
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Escapes a string for a double-quoted DOT id.
pub fn dot_escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

/// Escapes text for XML content and attribute values.
pub fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// The graph as Graphviz DOT: node `o<id>` per object (filled with its class colour), one edge
/// per relationship labelled `predicate (score)`.
pub fn to_dot(g: &SceneGraph) -> String {
    let mut s = format!("digraph \"{}\" {{\n  rankdir=LR;\n  node [shape=box, style=\"rounded,filled\", fontname=\"Helvetica\"];\n  edge [fontname=\"Helvetica\", fontsize=10];\n", dot_escape(&g.scan_id));
    for o in &g.objects {
        s.push_str(&format!(
            "  o{} [label=\"{}\", fillcolor=\"{}\"];\n",
            o.id,
            dot_escape(&format!("{}:{} ({:.2})", o.id, o.class, o.probability)),
            hex(class_color(o.class_index, &o.class))
        ));
    }
    for r in &g.relationships {
        s.push_str(&format!(
            "  o{} -> o{} [label=\"{}\"];\n",
            r.subject,
            r.object,
            dot_escape(&format!("{} ({:.2})", r.predicate, r.score))
        ));
    }
    s.push_str("}\n");
    s
}

/// The built-in SVG drawing of [`GraphLayout::of`]: support layers with coloured arrows, the other
/// relationships listed beside the graph, labels escaped.
pub fn to_svg(g: &SceneGraph) -> String {
    let l = GraphLayout::of(g);
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n\
         <title>{}</title>\n<defs><marker id=\"arrow\" viewBox=\"0 0 10 10\" refX=\"10\" refY=\"5\" markerWidth=\"7\" markerHeight=\"7\" orient=\"auto-start-reverse\"><path d=\"M 0 0 L 10 5 L 0 10 z\" fill=\"context-stroke\"/></marker></defs>\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        xml_escape(&format!("scene graph of {}", g.scan_id)),
        w = l.width,
        h = l.height,
    );
    s.push_str("<g class=\"layers\">\n");
    for b in &l.bands {
        s.push_str(&format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>\n",
            b.x,
            b.y,
            b.w,
            b.h,
            hex(BAND_FILL)
        ));
    }
    s.push_str("</g>\n<g class=\"support\">\n");
    for a in &l.arrows {
        s.push_str(&format!(
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"1.4\" marker-end=\"url(#arrow)\"/>\n",
            a.from.0,
            a.from.1,
            a.to.0,
            a.to.1,
            hex(a.color)
        ));
    }
    s.push_str("</g>\n<g class=\"objects\">\n");
    let rect = |r: crate::layout::Rect, fill: [u8; 3], extra: &str| {
        format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"{extra}/>\n",
            r.x,
            r.y,
            r.w,
            r.h,
            hex(fill)
        )
    };
    for n in &l.nodes {
        s.push_str(&rect(n.rect, n.fill, " rx=\"4\" stroke=\"#222\""));
    }
    for w in &l.swatches {
        s.push_str(&rect(w.rect, w.color, ""));
    }
    s.push_str("</g>\n<g class=\"labels\">\n");
    for t in &l.labels {
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{}\" fill=\"{}\"{}>{}</text>\n",
            t.rect.x,
            t.rect.y + t.rect.h * 0.78,
            t.size,
            hex(t.color),
            if t.bold { " font-weight=\"bold\"" } else { "" },
            xml_escape(&t.text)
        ));
    }
    s.push_str("</g>\n</svg>\n");
    s
}

/// Which parts of the layout [`draw_layout`] paints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parts {
    pub shapes: bool,
    pub text: bool,
}

/// Paints `l` on `area` (white background) with the embedded font; the PNG of the scene graph.
pub fn draw_layout(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    l: &GraphLayout,
    parts: Parts,
) -> std::result::Result<(), String> {
    let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| e.to_string();
    area.fill(&WHITE).map_err(e)?;
    let rgb = |c: [u8; 3]| RGBColor(c[0], c[1], c[2]);
    let px = |x: f64| x.round() as i32;
    if parts.shapes {
        for b in &l.bands {
            let corners = [(px(b.x), px(b.y)), (px(b.x + b.w), px(b.y + b.h))];
            area.draw(&Rectangle::new(corners, rgb(BAND_FILL).filled())).map_err(e)?;
        }
        for a in &l.arrows {
            let c = rgb(a.color);
            area.draw(&PathElement::new(
                vec![(px(a.from.0), px(a.from.1)), (px(a.to.0), px(a.to.1))],
                c.stroke_width(1),
            ))
            .map_err(e)?;
            // The head: a small triangle at `to`, pointing along the arrow.
            let (dx, dy) = (a.to.0 - a.from.0, a.to.1 - a.from.1);
            let len = (dx * dx + dy * dy).sqrt().max(1e-6);
            let (ux, uy) = (dx / len, dy / len);
            let back = (a.to.0 - 7.0 * ux, a.to.1 - 7.0 * uy);
            let head = vec![
                (px(a.to.0), px(a.to.1)),
                (px(back.0 - 3.5 * uy), px(back.1 + 3.5 * ux)),
                (px(back.0 + 3.5 * uy), px(back.1 - 3.5 * ux)),
            ];
            area.draw(&Polygon::new(head, c.filled())).map_err(e)?;
        }
        for n in &l.nodes {
            let r = n.rect;
            let corners = [(px(r.x), px(r.y)), (px(r.x + r.w), px(r.y + r.h))];
            area.draw(&Rectangle::new(corners, rgb(n.fill).filled())).map_err(e)?;
            area.draw(&Rectangle::new(corners, RGBColor(34, 34, 34))).map_err(e)?;
        }
        for w in &l.swatches {
            let r = w.rect;
            area.draw(&Rectangle::new([(px(r.x), px(r.y)), (px(r.x + r.w), px(r.y + r.h))], rgb(w.color).filled()))
                .map_err(e)?;
        }
    }
    if parts.text {
        for t in &l.labels {
            // One embedded face (regular): the PNG draws bold labels regular, the SVG bold.
            let font = (ksgn_eval::plot::FONT_FAMILY, t.size).into_font().color(&rgb(t.color));
            let pos = Pos::new(HPos::Left, VPos::Center);
            area.draw(&Text::new(t.text.clone(), (px(t.rect.x), px(t.rect.y + t.rect.h / 2.0)), font.pos(pos)))
                .map_err(e)?;
        }
    }
    Ok(())
}

/// Writes the built-in picture of `g` as a PNG (the layout of [`to_svg`]).
pub fn write_png(g: &SceneGraph, path: &Path) -> Result<()> {
    let l = GraphLayout::of(g);
    ksgn_eval::plot::register_font().map_err(|msg| PredictError::Plot { path: path.to_path_buf(), msg })?;
    ksgn_eval::plot::write_png(path, (l.width as u32, l.height as u32), |area| {
        draw_layout(&area, &l, Parts { shapes: true, text: true })
    })
    .map_err(|e| PredictError::Plot { path: path.to_path_buf(), msg: e.to_string() })
}

/// Is an executable named `dot` on PATH?
pub fn dot_on_path() -> bool {
    std::env::var_os("PATH").is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join("dot").is_file()))
}

/// Writes `<stem>.dot` and `<stem>.svg` into `dir`; returns the renderer used for the SVG.
pub fn write_dot_and_svg(g: &SceneGraph, dir: &Path, stem: &str, dot_binary: DotBinary) -> Result<SvgRenderer> {
    let dot_path = dir.join(format!("{stem}.dot"));
    let svg_path = dir.join(format!("{stem}.svg"));
    write_atomic(&dot_path, to_dot(g).as_bytes())?;
    if dot_binary == DotBinary::Auto && dot_on_path() {
        let out = std::process::Command::new("dot").arg("-Tsvg").arg(&dot_path).output().map_err(io_err(&dot_path))?;
        if !out.status.success() {
            return Err(PredictError::Dot { path: dot_path, msg: String::from_utf8_lossy(&out.stderr).into_owned() });
        }
        write_atomic(&svg_path, &out.stdout)?;
        return Ok(SvgRenderer::Graphviz);
    }
    write_atomic(&svg_path, to_svg(g).as_bytes())?;
    Ok(SvgRenderer::BuiltIn)
}

/// Checks that `text` is well-formed XML (balanced tags, quoted attributes, known entities);
/// returns the element names in document order. Used to parse our SVGs back in tests and to
/// check `dot`'s output.
pub fn check_xml(text: &str) -> std::result::Result<Vec<String>, String> {
    let b = text.as_bytes();
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut i = 0;
    let check_entities = |t: &str, at: usize| -> std::result::Result<(), String> {
        let mut rest = t;
        while let Some(p) = rest.find('&') {
            let tail = &rest[p + 1..];
            let end = tail.find(';').ok_or(format!("byte {at}: unterminated entity"))?;
            let ent = &tail[..end];
            let ok = matches!(ent, "amp" | "lt" | "gt" | "quot" | "apos")
                || ent
                    .strip_prefix('#')
                    .is_some_and(|n| n.trim_start_matches('x').chars().all(|c| c.is_ascii_hexdigit()));
            if !ok {
                return Err(format!("byte {at}: unknown entity &{ent};"));
            }
            rest = &tail[end + 1..];
        }
        Ok(())
    };
    while i < b.len() {
        if b[i] != b'<' {
            let next = text[i..].find('<').map_or(b.len(), |p| i + p);
            check_entities(&text[i..next], i)?;
            if text[i..next].contains('>') {
                return Err(format!("byte {i}: stray '>' in text"));
            }
            i = next;
            continue;
        }
        let rest = &text[i..];
        if rest.starts_with("<?") {
            i += rest.find("?>").ok_or(format!("byte {i}: unterminated <?"))? + 2;
        } else if rest.starts_with("<!--") {
            i += rest.find("-->").ok_or(format!("byte {i}: unterminated comment"))? + 3;
        } else if rest.starts_with("<!") {
            i += rest.find('>').ok_or(format!("byte {i}: unterminated <!"))? + 1;
        } else {
            // Find the tag end, honouring quotes.
            let mut j = 1;
            let mut quote = None;
            let rb = rest.as_bytes();
            while j < rb.len() {
                match (quote, rb[j]) {
                    (None, b'"' | b'\'') => quote = Some(rb[j]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    (None, b'<') => return Err(format!("byte {}: '<' inside a tag", i + j)),
                    _ => {}
                }
                j += 1;
            }
            if j >= rb.len() {
                return Err(format!("byte {i}: unterminated tag"));
            }
            let inner = &rest[1..j];
            if let Some(name) = inner.strip_prefix('/') {
                let name = name.trim();
                match stack.pop() {
                    Some(open) if open == name => {}
                    other => return Err(format!("byte {i}: </{name}> closes {other:?}")),
                }
            } else {
                let self_closing = inner.ends_with('/');
                let body = inner.trim_end_matches('/');
                let name: String = body.chars().take_while(|c| !c.is_whitespace()).collect();
                if name.is_empty() || !name.chars().all(|c| c.is_alphanumeric() || "-_:.".contains(c)) {
                    return Err(format!("byte {i}: bad element name '{name}'"));
                }
                check_attributes(&body[name.len()..], i)?;
                check_entities(&body[name.len()..], i)?;
                names.push(name.clone());
                if !self_closing {
                    stack.push(name);
                }
            }
            i += j + 1;
        }
    }
    match stack.last() {
        Some(open) => Err(format!("<{open}> is never closed")),
        None if names.is_empty() => Err("no element".into()),
        None => Ok(names),
    }
}

fn check_attributes(s: &str, at: usize) -> std::result::Result<(), String> {
    let mut rest = s.trim();
    while !rest.is_empty() {
        let eq = rest.find('=').ok_or(format!("byte {at}: attribute without value in '{rest}'"))?;
        let name = rest[..eq].trim();
        if name.is_empty() || name.contains(char::is_whitespace) {
            return Err(format!("byte {at}: bad attribute name '{name}'"));
        }
        let v = rest[eq + 1..].trim_start();
        let q = v
            .chars()
            .next()
            .filter(|c| *c == '"' || *c == '\'')
            .ok_or(format!("byte {at}: unquoted attribute {name}"))?;
        let end = v[1..].find(q).ok_or(format!("byte {at}: unterminated attribute {name}"))?;
        if v[1..1 + end].contains('<') {
            return Err(format!("byte {at}: '<' in attribute {name}"));
        }
        rest = v[end + 2..].trim_start();
    }
    Ok(())
}

/// One statement of our DOT subset parsed back.
#[derive(Debug, Clone, PartialEq)]
pub enum DotStatement {
    Node { id: String, label: String },
    Edge { from: String, to: String, label: String },
}

/// Parses the DOT that [`to_dot`] writes (a `digraph` with node and edge statements whose
/// attribute lists hold quoted strings); errors name the line.
pub fn parse_dot(text: &str) -> std::result::Result<Vec<DotStatement>, String> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate();
    let (_, first) = lines.next().ok_or("empty DOT")?;
    if !(first.starts_with("digraph ") && first.trim_end().ends_with('{')) {
        return Err("line 1: expected 'digraph <name> {'".into());
    }
    let mut closed = false;
    for (i, line) in lines {
        let l = line.trim();
        let no = i + 1;
        if closed {
            if !l.is_empty() {
                return Err(format!("line {no}: text after the closing brace"));
            }
            continue;
        }
        if l == "}" {
            closed = true;
            continue;
        }
        let body = l.strip_suffix(';').ok_or(format!("line {no}: statement without ';'"))?;
        let (head, attrs) = match body.find('[') {
            Some(p) => (body[..p].trim(), body[p..].trim()),
            None => (body.trim(), ""),
        };
        let attrs = parse_dot_attrs(attrs).map_err(|e| format!("line {no}: {e}"))?;
        let label = attrs.iter().find(|(k, _)| k == "label").map(|(_, v)| v.clone()).unwrap_or_default();
        if let Some((a, b)) = head.split_once("->") {
            out.push(DotStatement::Edge { from: a.trim().into(), to: b.trim().into(), label });
        } else if head.contains('=') || matches!(head, "node" | "edge" | "graph") {
            continue; // graph attribute / defaults
        } else if head.chars().all(|c| c.is_alphanumeric() || c == '_') && !head.is_empty() {
            out.push(DotStatement::Node { id: head.into(), label });
        } else {
            return Err(format!("line {no}: unrecognised statement '{l}'"));
        }
    }
    if !closed {
        return Err("missing closing '}'".into());
    }
    Ok(out)
}

fn parse_dot_attrs(s: &str) -> std::result::Result<Vec<(String, String)>, String> {
    if s.is_empty() {
        return Ok(vec![]);
    }
    let inner = s.strip_prefix('[').and_then(|s| s.strip_suffix(']')).ok_or("unbalanced [ ]")?;
    let mut out = Vec::new();
    let mut chars = inner.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace() || *c == ',') {
            chars.next();
        }
        if chars.peek().is_none() {
            break;
        }
        let key: String = std::iter::from_fn(|| chars.next_if(|c| *c != '=')).collect();
        chars.next().ok_or(format!("attribute '{key}' has no value"))?;
        let mut value = String::new();
        if chars.peek() == Some(&'"') {
            chars.next();
            loop {
                match chars.next().ok_or("unterminated string")? {
                    '\\' => match chars.next().ok_or("dangling escape")? {
                        'n' => value.push('\n'),
                        c => value.push(c),
                    },
                    '"' => break,
                    c => value.push(c),
                }
            }
        } else {
            value = std::iter::from_fn(|| chars.next_if(|c| *c != ',' && !c.is_whitespace())).collect();
        }
        out.push((key.trim().to_string(), value));
    }
    Ok(out)
}
