//! Reader of labelled 3RScan PLYs: ascii and binary (little / big endian), any property order,
//! extra properties, every PLY scalar type, and other elements (faces) checked and skipped.
//!
//! Only the vertex element is kept. Per vertex: `x y z` (required), `red green blue` (optional),
//! the instance property (default `objectId`; `label` is the fallback, as the reference reads
//! `inseg.ply`), and optional `globalId`, `NYU40`, `Eigen13`, `RIO27`.
//!
//! **NaN / Inf coordinates** are a counted skip, not an error: the vertex is dropped and counted in
//! [`LabeledPly::nonfinite_skipped`] (scans carry ~10⁵ vertices; losing a handful must not lose
//! the scan, but the preprocessing summary reports them).
//!
//! The ascii path is hand-written over the byte buffer (no per-line `String`s): an exact fast path
//! for short decimal floats (Clinger: mantissa < 2²⁴ and |exp10| ≤ 10 are both exact in `f32`, so
//! one correctly rounded operation gives the same value as `str::parse`) and `str::parse` otherwise,
//! so ascii and binary files of the same cloud read to identical `f32`s.

use super::PlyFormat;
use crate::PointCloud;
use std::fmt;
use std::path::{Path, PathBuf};

/// A PLY scalar type (`char`/`int8`, `uchar`/`uint8`, …, `double`/`float64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    pub fn from_name(name: &str) -> Option<ScalarType> {
        Some(match name {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    /// Size in bytes in a binary body.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, ScalarType::F32 | ScalarType::F64)
    }

    fn int_range(self) -> (i64, i64) {
        match self {
            ScalarType::I8 => (i8::MIN as i64, i8::MAX as i64),
            ScalarType::U8 => (0, u8::MAX as i64),
            ScalarType::I16 => (i16::MIN as i64, i16::MAX as i64),
            ScalarType::U16 => (0, u16::MAX as i64),
            ScalarType::I32 => (i32::MIN as i64, i32::MAX as i64),
            ScalarType::U32 => (0, u32::MAX as i64),
            ScalarType::F32 | ScalarType::F64 => (i64::MIN, i64::MAX),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ScalarType::I8 => "char",
            ScalarType::U8 => "uchar",
            ScalarType::I16 => "short",
            ScalarType::U16 => "ushort",
            ScalarType::I32 => "int",
            ScalarType::U32 => "uint",
            ScalarType::F32 => "float",
            ScalarType::F64 => "double",
        }
    }
}

/// Where in a PLY an error is: a line (header, ascii body) or a byte offset (binary body).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlyPosition {
    Line(usize),
    Byte(usize),
}

impl fmt::Display for PlyPosition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlyPosition::Line(l) => write!(f, "line {l}"),
            PlyPosition::Byte(b) => write!(f, "byte offset {b}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{}", file.display())]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{}: {pos}: {msg}", file.display())]
    Format { file: PathBuf, pos: PlyPosition, msg: String },
}

/// Options of [`read_labeled_ply`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlyReadOptions {
    /// Vertex property holding the instance id; when absent, `label` is tried
    /// (docs/reference-implementations.md §1.1).
    pub instance_property: String,
    /// Refuse a file whose header declares more vertices (checked before the body is parsed).
    pub max_vertices: Option<usize>,
}

impl Default for PlyReadOptions {
    fn default() -> Self {
        PlyReadOptions { instance_property: "objectId".to_string(), max_vertices: None }
    }
}

/// A labelled PLY as read: its vertex cloud (one entry per kept vertex) and what the file said
/// about it.
#[derive(Debug, Clone, PartialEq)]
pub struct LabeledPly {
    /// Positions in the file's frame (metres for 3RScan), rgb when the file has `red green blue`,
    /// instance ids, and the class labels the file has.
    pub cloud: PointCloud,
    pub format: PlyFormat,
    /// The property the instance ids were read from (`objectId`, the configured name, or `label`).
    pub instance_property: String,
    /// Vertices dropped because a coordinate was NaN or infinite.
    pub nonfinite_skipped: usize,
    /// Each of them, in file order: so a report can name the vertex, not just count it.
    pub nonfinite_vertices: Vec<NonFiniteVertex>,
    /// 1-based header line of `element vertex` (where an empty cloud is reported).
    pub vertex_line: usize,
}

/// A vertex dropped for a NaN / infinite coordinate: its 0-based index among the file's vertices
/// and where it is in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFiniteVertex {
    pub index: usize,
    pub pos: PlyPosition,
}

/// Reads and parses a labelled PLY file.
pub fn read_labeled_ply(path: &Path, opts: &PlyReadOptions) -> Result<LabeledPly, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Io { file: path.to_path_buf(), source })?;
    parse_labeled_ply(&bytes, path, opts)
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
    /// 1-based header line of the `element` declaration.
    line: usize,
}

struct Header {
    format: PlyFormat,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_offset: usize,
    /// 1-based line number of the first body line.
    body_line: usize,
}

/// Which output a vertex property feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    X,
    Y,
    Z,
    R,
    G,
    B,
    Instance,
    Global,
    Nyu,
    Eigen,
    Rio,
    Ignore,
}

const N_SLOTS: usize = 11;

struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, pos: PlyPosition, msg: impl Into<String>) -> PlyError {
        PlyError::Format { file: self.file.to_path_buf(), pos, msg: msg.into() }
    }
}

fn parse_header(bytes: &[u8], ctx: &Ctx) -> Result<Header, PlyError> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        if pos >= bytes.len() {
            return Err(ctx.err(PlyPosition::Line(line_no.max(1)), "header ends without 'end_header'"));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map(|i| pos + i).unwrap_or(bytes.len());
        line_no += 1;
        let line_bytes = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let here = PlyPosition::Line(line_no);
        let line = std::str::from_utf8(line_bytes).map_err(|_| ctx.err(here, "header line is not UTF-8"))?.trim();
        let mut words = line.split_ascii_whitespace();
        let first = words.next().unwrap_or("");
        if line_no == 1 {
            if line != "ply" {
                return Err(ctx.err(here, format!("not a PLY file (first line '{}', expected 'ply')", shorten(line))));
            }
            continue;
        }
        match first {
            "" | "comment" | "obj_info" => {}
            "format" => {
                let f = match words.next() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyFormat::BinaryBigEndian,
                    other => return Err(ctx.err(here, format!("unknown PLY format {other:?}"))),
                };
                format = Some(f);
            }
            "element" => {
                let name = words.next().ok_or_else(|| ctx.err(here, "element without a name"))?;
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| ctx.err(here, format!("element '{name}' has no valid count")))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new(), line: line_no });
            }
            "property" => {
                let el = elements.last_mut().ok_or_else(|| ctx.err(here, "property before any element"))?;
                let ty = words.next().ok_or_else(|| ctx.err(here, "property without a type"))?;
                let scalar = |t: &str| {
                    ScalarType::from_name(t).ok_or_else(|| ctx.err(here, format!("unknown property type '{t}'")))
                };
                let kind = if ty == "list" {
                    let count = scalar(words.next().unwrap_or(""))?;
                    let item = scalar(words.next().unwrap_or(""))?;
                    if count.is_float() {
                        return Err(ctx.err(here, "list count type must be an integer type"));
                    }
                    PropKind::List { count, item }
                } else {
                    PropKind::Scalar(scalar(ty)?)
                };
                let name = words.next().ok_or_else(|| ctx.err(here, "property without a name"))?;
                el.props.push(Property { name: name.to_string(), kind });
            }
            "end_header" => break,
            other => return Err(ctx.err(here, format!("unknown header keyword '{}'", shorten(other)))),
        }
    }
    let format = format.ok_or_else(|| ctx.err(PlyPosition::Line(line_no), "header has no 'format' line"))?;
    Ok(Header { format, elements, body_offset: pos, body_line: line_no + 1 })
}

/// Smallest number of body bytes one record of `el` can take: binary, the scalar sizes plus the
/// list counts (lists may be empty); ascii, one byte per value plus its separator.
fn min_record_bytes(el: &Element, format: PlyFormat) -> usize {
    match format {
        PlyFormat::Ascii => 2 * el.props.len(),
        _ => el
            .props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(t) => t.size(),
                PropKind::List { count, .. } => count.size(),
            })
            .sum(),
    }
}

/// Rejects, at the `element` header line, counts that cannot fit in the body even at one byte
/// per record (an absurd count such as `element vertex 18446744073709551615`). Smaller lies are
/// left to the body parsers, which report the record where the data runs out.
fn check_counts_fit(bytes: &[u8], header: &Header, ctx: &Ctx) -> Result<(), PlyError> {
    let body_len = bytes.len().saturating_sub(header.body_offset);
    let mut need: usize = 0;
    for el in &header.elements {
        if min_record_bytes(el, header.format) == 0 {
            continue;
        }
        need = need.saturating_add(el.count);
        if need > body_len {
            let end = match header.format {
                PlyFormat::Ascii => PlyPosition::Line(
                    header.body_line + bytes[bytes.len() - body_len..].iter().filter(|&&b| b == b'\n').count(),
                ),
                _ => PlyPosition::Byte(bytes.len()),
            };
            return Err(ctx.err(
                PlyPosition::Line(el.line),
                format!(
                    "truncated body: element '{}' declares {} records, more than the {body_len} bytes of the body (it ends at {end}) can hold",
                    el.name, el.count
                ),
            ));
        }
    }
    Ok(())
}

fn shorten(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Parses a labelled PLY held in memory; `file` only names the source in errors.
pub fn parse_labeled_ply(bytes: &[u8], file: &Path, opts: &PlyReadOptions) -> Result<LabeledPly, PlyError> {
    let ctx = Ctx { file };
    let header = parse_header(bytes, &ctx)?;
    let vertex_idx = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| ctx.err(PlyPosition::Line(1), "header declares no 'vertex' element"))?;
    let vertex = &header.elements[vertex_idx];
    if let Some(cap) = opts.max_vertices.filter(|&cap| vertex.count > cap) {
        return Err(ctx.err(
            PlyPosition::Line(vertex.line),
            format!(
                "{} vertices exceed the cap of {cap} (raise it with --max-vertices if the machine has the memory)",
                vertex.count
            ),
        ));
    }
    let has = |n: &str| vertex.props.iter().any(|p| p.name == n);
    for axis in ["x", "y", "z"] {
        if !has(axis) {
            return Err(ctx.err(PlyPosition::Line(1), format!("vertex element has no '{axis}' property")));
        }
    }
    let instance_property = if has(&opts.instance_property) {
        opts.instance_property.clone()
    } else if has("label") {
        "label".to_string()
    } else {
        return Err(ctx.err(
            PlyPosition::Line(1),
            format!("vertex element has neither the instance property '{}' nor 'label'", opts.instance_property),
        ));
    };
    let slots: Vec<Slot> = vertex
        .props
        .iter()
        .map(|p| {
            let s = match p.name.as_str() {
                "x" => Slot::X,
                "y" => Slot::Y,
                "z" => Slot::Z,
                "red" => Slot::R,
                "green" => Slot::G,
                "blue" => Slot::B,
                n if n == instance_property => Slot::Instance,
                "globalId" => Slot::Global,
                "NYU40" => Slot::Nyu,
                "Eigen13" => Slot::Eigen,
                "RIO27" => Slot::Rio,
                _ => Slot::Ignore,
            };
            if matches!(p.kind, PropKind::List { .. }) {
                Slot::Ignore
            } else {
                s
            }
        })
        .collect();
    let has_slot = |s: Slot| slots.contains(&s);
    check_counts_fit(bytes, &header, &ctx)?;
    // Reserve no more records than the body can hold, whatever the header says.
    let body_len = bytes.len().saturating_sub(header.body_offset);
    let n = vertex.count.min(body_len / min_record_bytes(vertex, header.format).max(1));
    let mut out = Builder {
        positions: Vec::with_capacity(n),
        colors: (has_slot(Slot::R) && has_slot(Slot::G) && has_slot(Slot::B)).then(|| Vec::with_capacity(n)),
        instance: Vec::with_capacity(n),
        global_id: has_slot(Slot::Global).then(|| Vec::with_capacity(n)),
        nyu40: has_slot(Slot::Nyu).then(|| Vec::with_capacity(n)),
        eigen13: has_slot(Slot::Eigen).then(|| Vec::with_capacity(n)),
        rio27: has_slot(Slot::Rio).then(|| Vec::with_capacity(n)),
        color_float: vertex
            .props
            .iter()
            .any(|p| p.name == "red" && matches!(p.kind, PropKind::Scalar(t) if t.is_float())),
        nonfinite: Vec::new(),
    };
    match header.format {
        PlyFormat::Ascii => parse_ascii(bytes, &header, vertex_idx, &slots, &mut out, &ctx)?,
        _ => parse_binary(bytes, &header, vertex_idx, &slots, &mut out, &ctx)?,
    }
    Ok(LabeledPly {
        cloud: PointCloud {
            positions: out.positions,
            colors: out.colors,
            instances: out.instance,
            global_id: out.global_id,
            nyu40: out.nyu40,
            eigen13: out.eigen13,
            rio27: out.rio27,
        },
        format: header.format,
        instance_property,
        nonfinite_skipped: out.nonfinite.len(),
        nonfinite_vertices: out.nonfinite,
        vertex_line: vertex.line,
    })
}

struct Builder {
    positions: Vec<[f32; 3]>,
    colors: Option<Vec<[u8; 3]>>,
    instance: Vec<u32>,
    global_id: Option<Vec<u32>>,
    nyu40: Option<Vec<u8>>,
    eigen13: Option<Vec<u8>>,
    rio27: Option<Vec<u8>>,
    color_float: bool,
    nonfinite: Vec<NonFiniteVertex>,
}

impl Builder {
    /// Converts one vertex's slot values (read as f64; every PLY scalar fits exactly).
    fn push(&mut self, v: &[f64; N_SLOTS], ctx: &Ctx, pos: PlyPosition) -> Result<(), PlyError> {
        let p = [v[Slot::X as usize] as f32, v[Slot::Y as usize] as f32, v[Slot::Z as usize] as f32];
        if !p.iter().all(|c| c.is_finite()) {
            let index = self.positions.len() + self.nonfinite.len();
            self.nonfinite.push(NonFiniteVertex { index, pos });
            return Ok(());
        }
        let id = |s: Slot, max: f64| -> Result<f64, PlyError> {
            let x = v[s as usize];
            if x.fract() != 0.0 || !(0.0..=max).contains(&x) {
                return Err(ctx.err(pos, format!("{s:?} value {x} is not an integer in 0..={max}")));
            }
            Ok(x)
        };
        self.instance.push(id(Slot::Instance, u32::MAX as f64)? as u32);
        if let Some(g) = &mut self.global_id {
            g.push(id(Slot::Global, u32::MAX as f64)? as u32);
        }
        for (dst, s) in [(&mut self.nyu40, Slot::Nyu), (&mut self.eigen13, Slot::Eigen), (&mut self.rio27, Slot::Rio)] {
            if let Some(d) = dst {
                d.push(id(s, 255.0)? as u8);
            }
        }
        if let Some(c) = &mut self.colors {
            // Float colours are taken as [0, 1]; integer colours are clamped to 0..=255.
            let scale = if self.color_float { 255.0 } else { 1.0 };
            let ch = |s: Slot| (v[s as usize] * scale).round().clamp(0.0, 255.0) as u8;
            c.push([ch(Slot::R), ch(Slot::G), ch(Slot::B)]);
        }
        self.positions.push(p);
        Ok(())
    }
}

// ---------------------------------------------------------------- ascii

struct AsciiCursor<'a> {
    b: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> AsciiCursor<'a> {
    /// Skips blank lines; false at end of input.
    fn next_record(&mut self) -> bool {
        loop {
            while self.pos < self.b.len() && matches!(self.b[self.pos], b' ' | b'\t' | b'\r') {
                self.pos += 1;
            }
            if self.pos >= self.b.len() {
                return false;
            }
            if self.b[self.pos] == b'\n' {
                self.pos += 1;
                self.line += 1;
                continue;
            }
            return true;
        }
    }

    /// Next token on the current line, `None` at end of line / input.
    #[inline]
    fn token(&mut self) -> Option<&'a [u8]> {
        let b = self.b;
        let mut p = self.pos;
        while p < b.len() && (b[p] == b' ' || b[p] == b'\t' || b[p] == b'\r') {
            p += 1;
        }
        if p >= b.len() || b[p] == b'\n' {
            self.pos = p;
            return None;
        }
        let start = p;
        while p < b.len() && !matches!(b[p], b' ' | b'\t' | b'\r' | b'\n') {
            p += 1;
        }
        self.pos = p;
        Some(&b[start..p])
    }

    /// Consumes the end of the current line; false if more tokens remain.
    fn end_line(&mut self) -> bool {
        if self.token().is_some() {
            return false;
        }
        if self.pos < self.b.len() {
            self.pos += 1; // the '\n'
        }
        self.line += 1;
        true
    }
}

const P10_F32: [f32; 11] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10];
const P10_F64: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

/// Decimal mantissa and power of ten of a plain decimal token, `None` if it is not one (or too long).
#[inline]
fn decimal_parts(t: &[u8]) -> Option<(bool, u64, i32)> {
    let mut i = 0;
    let neg = match t.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut m: u64 = 0;
    let mut digits = 0;
    let mut e: i32 = 0;
    while i < t.len() && t[i].is_ascii_digit() {
        m = m * 10 + (t[i] - b'0') as u64;
        digits += 1;
        i += 1;
    }
    if i < t.len() && t[i] == b'.' {
        i += 1;
        while i < t.len() && t[i].is_ascii_digit() {
            m = m * 10 + (t[i] - b'0') as u64;
            digits += 1;
            e -= 1;
            i += 1;
        }
    }
    if digits == 0 || digits > 18 {
        return None;
    }
    if i < t.len() && (t[i] == b'e' || t[i] == b'E') {
        i += 1;
        let eneg = match t.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let mut x: i32 = 0;
        let start = i;
        while i < t.len() && t[i].is_ascii_digit() && x < 10_000 {
            x = x * 10 + (t[i] - b'0') as i32;
            i += 1;
        }
        if i == start {
            return None;
        }
        e += if eneg { -x } else { x };
    }
    if i != t.len() {
        return None;
    }
    Some((neg, m, e))
}

#[inline]
fn parse_f32(t: &[u8]) -> Option<f32> {
    if let Some((neg, m, e)) = decimal_parts(t) {
        if m < (1 << 24) && (-10..=10).contains(&e) {
            let f = m as f32;
            let f = if e < 0 { f / P10_F32[(-e) as usize] } else { f * P10_F32[e as usize] };
            return Some(if neg { -f } else { f });
        }
    }
    std::str::from_utf8(t).ok()?.parse::<f32>().ok()
}

#[inline]
fn parse_f64(t: &[u8]) -> Option<f64> {
    if let Some((neg, m, e)) = decimal_parts(t) {
        if m < (1 << 53) && (-22..=22).contains(&e) {
            let f = m as f64;
            let f = if e < 0 { f / P10_F64[(-e) as usize] } else { f * P10_F64[e as usize] };
            return Some(if neg { -f } else { f });
        }
    }
    std::str::from_utf8(t).ok()?.parse::<f64>().ok()
}

#[inline]
fn parse_int(t: &[u8]) -> Option<i64> {
    let (neg, digits) = match t.first()? {
        b'-' => (true, &t[1..]),
        b'+' => (false, &t[1..]),
        _ => (false, t),
    };
    if digits.is_empty() || digits.len() > 18 {
        return None;
    }
    let mut v: i64 = 0;
    for &d in digits {
        if !d.is_ascii_digit() {
            return None;
        }
        v = v * 10 + (d - b'0') as i64;
    }
    Some(if neg { -v } else { v })
}

fn ascii_value(tok: &[u8], ty: ScalarType, name: &str, ctx: &Ctx, line: usize) -> Result<f64, PlyError> {
    let here = PlyPosition::Line(line);
    let shown = || String::from_utf8_lossy(&tok[..tok.len().min(40)]).into_owned();
    match ty {
        ScalarType::F32 => parse_f32(tok)
            .map(|f| f as f64)
            .ok_or_else(|| ctx.err(here, format!("property '{name}': '{}' is not a number", shown()))),
        ScalarType::F64 => {
            parse_f64(tok).ok_or_else(|| ctx.err(here, format!("property '{name}': '{}' is not a number", shown())))
        }
        _ => {
            let v = parse_int(tok).ok_or_else(|| {
                ctx.err(here, format!("property '{name}' ({}): '{}' is not an integer", ty.name(), shown()))
            })?;
            let (lo, hi) = ty.int_range();
            if v < lo || v > hi {
                return Err(ctx.err(here, format!("property '{name}': {v} is out of range for {}", ty.name())));
            }
            Ok(v as f64)
        }
    }
}

fn parse_ascii(
    bytes: &[u8],
    header: &Header,
    vertex_idx: usize,
    slots: &[Slot],
    out: &mut Builder,
    ctx: &Ctx,
) -> Result<(), PlyError> {
    let mut cur = AsciiCursor { b: bytes, pos: header.body_offset, line: header.body_line };
    for (ei, el) in header.elements.iter().enumerate() {
        for k in 0..el.count {
            if !cur.next_record() {
                return Err(ctx.err(
                    PlyPosition::Line(cur.line),
                    format!("truncated body: element '{}' declares {} records, found {k}", el.name, el.count),
                ));
            }
            let line = cur.line;
            let mut vals = [0f64; N_SLOTS];
            for (pi, p) in el.props.iter().enumerate() {
                let missing = || {
                    ctx.err(
                        PlyPosition::Line(line),
                        format!("'{}' record has too few values (property '{}' missing)", el.name, p.name),
                    )
                };
                match p.kind {
                    PropKind::Scalar(ty) => {
                        let tok = cur.token().ok_or_else(missing)?;
                        let v = ascii_value(tok, ty, &p.name, ctx, line)?;
                        if ei == vertex_idx && slots[pi] != Slot::Ignore {
                            vals[slots[pi] as usize] = v;
                        }
                    }
                    PropKind::List { count, .. } => {
                        let tok = cur.token().ok_or_else(missing)?;
                        let c = ascii_value(tok, count, &p.name, ctx, line)?;
                        if c < 0.0 {
                            return Err(
                                ctx.err(PlyPosition::Line(line), format!("list '{}' has negative length", p.name))
                            );
                        }
                        for _ in 0..c as usize {
                            cur.token().ok_or_else(|| {
                                ctx.err(
                                    PlyPosition::Line(line),
                                    format!("list '{}' declares {c} items but the line ends early", p.name),
                                )
                            })?;
                        }
                    }
                }
            }
            if !cur.end_line() {
                return Err(ctx.err(
                    PlyPosition::Line(line),
                    format!(
                        "'{}' record has more values than its {} properties (does the header count lie?)",
                        el.name,
                        el.props.len()
                    ),
                ));
            }
            if ei == vertex_idx {
                out.push(&vals, ctx, PlyPosition::Line(line))?;
            }
        }
    }
    if cur.next_record() {
        return Err(ctx.err(
            PlyPosition::Line(cur.line),
            "data after the last declared element (the header counts are too small)",
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------- binary

#[inline]
fn read_scalar(b: &[u8], ty: ScalarType, le: bool) -> f64 {
    macro_rules! rd {
        ($t:ty, $n:expr) => {{
            let a: [u8; $n] = b[..$n].try_into().unwrap();
            (if le { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }) as f64
        }};
    }
    match ty {
        ScalarType::I8 => b[0] as i8 as f64,
        ScalarType::U8 => b[0] as f64,
        ScalarType::I16 => rd!(i16, 2),
        ScalarType::U16 => rd!(u16, 2),
        ScalarType::I32 => rd!(i32, 4),
        ScalarType::U32 => rd!(u32, 4),
        ScalarType::F32 => rd!(f32, 4),
        ScalarType::F64 => rd!(f64, 8),
    }
}

fn parse_binary(
    bytes: &[u8],
    header: &Header,
    vertex_idx: usize,
    slots: &[Slot],
    out: &mut Builder,
    ctx: &Ctx,
) -> Result<(), PlyError> {
    let le = header.format == PlyFormat::BinaryLittleEndian;
    let mut pos = header.body_offset;
    for (ei, el) in header.elements.iter().enumerate() {
        let fixed: Option<usize> = el
            .props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(t) => Some(t.size()),
                PropKind::List { .. } => None,
            })
            .sum();
        // Elements of fixed-size records that are not the vertices are skipped in one step.
        if ei != vertex_idx {
            if let Some(size) = fixed {
                let need = size.saturating_mul(el.count);
                if bytes.len() - pos < need {
                    return Err(ctx.err(
                        PlyPosition::Byte(bytes.len()),
                        format!("truncated body: element '{}' needs {need} bytes from offset {pos}", el.name),
                    ));
                }
                pos += need;
                continue;
            }
        }
        for k in 0..el.count {
            let rec_start = pos;
            let mut vals = [0f64; N_SLOTS];
            for (pi, p) in el.props.iter().enumerate() {
                let trunc = |at: usize| {
                    ctx.err(
                        PlyPosition::Byte(at),
                        format!(
                            "truncated body: record {k} of element '{}' (starting at byte {rec_start}) ends inside property '{}'",
                            el.name, p.name
                        ),
                    )
                };
                match p.kind {
                    PropKind::Scalar(ty) => {
                        if bytes.len() - pos < ty.size() {
                            return Err(trunc(bytes.len()));
                        }
                        if ei == vertex_idx && slots[pi] != Slot::Ignore {
                            vals[slots[pi] as usize] = read_scalar(&bytes[pos..], ty, le);
                        }
                        pos += ty.size();
                    }
                    PropKind::List { count, item } => {
                        if bytes.len() - pos < count.size() {
                            return Err(trunc(bytes.len()));
                        }
                        let c = read_scalar(&bytes[pos..], count, le);
                        if c < 0.0 {
                            return Err(
                                ctx.err(PlyPosition::Byte(pos), format!("list '{}' has negative length", p.name))
                            );
                        }
                        pos += count.size();
                        let need = c as usize * item.size();
                        if bytes.len() - pos < need {
                            return Err(trunc(bytes.len()));
                        }
                        pos += need;
                    }
                }
            }
            if ei == vertex_idx {
                out.push(&vals, ctx, PlyPosition::Byte(rec_start))?;
            }
        }
    }
    if pos != bytes.len() {
        return Err(ctx.err(
            PlyPosition::Byte(pos),
            format!("{} bytes after the last declared element (the header counts are too small)", bytes.len() - pos),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_float_parse_equals_std() {
        for s in
            ["0", "-0.5", "1.2345679", "0.000123", "123456.78", "1e-3", "-2.5E+2", "3.4028235e38", "0.1", "7.0000005"]
        {
            assert_eq!(parse_f32(s.as_bytes()), s.parse::<f32>().ok(), "{s}");
            assert_eq!(parse_f64(s.as_bytes()), s.parse::<f64>().ok(), "{s}");
        }
        // Exhaustive-ish: shortest representations of many f32 values round-trip.
        let mut x = 1.0e-4f32;
        while x < 1.0e4 {
            for v in [x, -x] {
                let s = v.to_string();
                assert_eq!(parse_f32(s.as_bytes()), Some(v), "{s}");
            }
            x *= 1.0001;
        }
        assert_eq!(parse_f32(b"abc"), None);
        assert_eq!(parse_f32(b"1.2.3"), None);
        assert!(parse_f32(b"nan").unwrap().is_nan());
        assert_eq!(parse_int(b"-12"), Some(-12));
        assert_eq!(parse_int(b"1.0"), None);
    }
}
