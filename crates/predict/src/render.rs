//! Pictures of a scene graph: Graphviz DOT, and SVG drawn by our own code (objects on a circle,
//! in id order, so the layout is deterministic) or through `dot -Tsvg` when asked and available.

use crate::error::{io_err, PredictError, Result};
use crate::graph::SceneGraph;
use crate::ply_io::class_color;
use ksgn_plumbing::write_atomic;
use std::path::Path;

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
            hex(class_color(o.class_index))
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

/// The built-in SVG drawing: objects evenly on a circle in node order, relationships as arrows
/// (a pair related both ways gets two arcs bent to opposite sides), labels escaped.
pub fn to_svg(g: &SceneGraph) -> String {
    let n = g.objects.len().max(1);
    let radius = (60.0 * n as f64 / std::f64::consts::TAU).max(160.0);
    let margin = 140.0;
    let size = 2.0 * (radius + margin);
    let c = size / 2.0;
    let pos: Vec<(f64, f64)> = (0..g.objects.len())
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64 - std::f64::consts::FRAC_PI_2;
            (c + radius * a.cos(), c + radius * a.sin())
        })
        .collect();
    let index: std::collections::HashMap<u32, usize> = g.objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{size:.0}\" height=\"{size:.0}\" viewBox=\"0 0 {size:.0} {size:.0}\" font-family=\"Helvetica, Arial, sans-serif\">\n\
         <title>{}</title>\n<defs><marker id=\"arrow\" viewBox=\"0 0 10 10\" refX=\"10\" refY=\"5\" markerWidth=\"7\" markerHeight=\"7\" orient=\"auto-start-reverse\"><path d=\"M 0 0 L 10 5 L 0 10 z\" fill=\"#444\"/></marker></defs>\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        xml_escape(&format!("scene graph of {}", g.scan_id))
    );
    let node_r = 22.0;
    s.push_str("<g class=\"relationships\">\n");
    for r in &g.relationships {
        let (Some(&a), Some(&b)) = (index.get(&r.subject), index.get(&r.object)) else {
            continue;
        };
        let ((x1, y1), (x2, y2)) = (pos[a], pos[b]);
        let (dx, dy) = (x2 - x1, y2 - y1);
        let len = (dx * dx + dy * dy).sqrt().max(1e-6);
        let (ux, uy) = (dx / len, dy / len);
        // Bend every arc to its left so the two directions of a pair do not overlap.
        let bend = 0.15 * len;
        let (mx, my) = ((x1 + x2) / 2.0 - uy * bend, (y1 + y2) / 2.0 + ux * bend);
        let (sx, sy) = (x1 + ux * node_r, y1 + uy * node_r);
        let (ex, ey) = (x2 - ux * node_r, y2 - uy * node_r);
        let (lx, ly) = ((sx + 2.0 * mx + ex) / 4.0, (sy + 2.0 * my + ey) / 4.0);
        s.push_str(&format!(
            "<path d=\"M {sx:.1} {sy:.1} Q {mx:.1} {my:.1} {ex:.1} {ey:.1}\" fill=\"none\" stroke=\"#444\" stroke-width=\"1.2\" marker-end=\"url(#arrow)\"/>\n\
             <text x=\"{lx:.1}\" y=\"{ly:.1}\" font-size=\"10\" text-anchor=\"middle\" fill=\"#222\">{}</text>\n",
            xml_escape(&format!("{} ({:.2})", r.predicate, r.score))
        ));
    }
    s.push_str("</g>\n<g class=\"objects\">\n");
    for (o, &(x, y)) in g.objects.iter().zip(&pos) {
        s.push_str(&format!(
            "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"{node_r}\" fill=\"{}\" stroke=\"#222\"/>\n\
             <text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"middle\">{}</text>\n\
             <text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>\n",
            hex(class_color(o.class_index)),
            y + 4.0,
            o.id,
            y + node_r + 14.0,
            xml_escape(&o.class)
        ));
    }
    s.push_str("</g>\n</svg>\n");
    s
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
