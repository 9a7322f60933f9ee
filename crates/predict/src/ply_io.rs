//! A small PLY reader for segmented point clouds (ascii and binary, any property order, the
//! instance-id property named by the caller) and the writer of the class-coloured PLY.
//!
//! Only the `vertex` element is decoded; other elements (faces, …) before it are skipped and
//! after it are ignored.

use crate::error::Result;
#[cfg(test)]
use crate::error::{io_err, PredictError};
use ksgn_plumbing::write_atomic;
use ksgn_pointcloud::PointCloud;
use std::path::Path;

#[cfg(test)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

#[cfg(test)]
impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8], le: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap();
                (if le { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

#[cfg(test)]
#[derive(Debug, Clone)]
struct Property {
    name: String,
    /// `Some(count type)` for list properties.
    list: Option<Scalar>,
    ty: Scalar,
}

#[cfg(test)]
#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[cfg(test)]
/// Reads a segmented cloud from a PLY file; `instance_property` names the per-vertex instance id
/// (`None`: every point gets instance 0, e.g. to read back the class-coloured PLY).
///
/// Scan input goes through `ksgn_pointcloud::ply` (the workspace's reader); this independent
/// reader checks our own PLY output, so it is compiled for tests only.
pub fn read_segmented_ply(path: &Path, instance_property: Option<&str>) -> Result<PointCloud> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    parse_segmented_ply(&bytes, path, instance_property)
}

#[cfg(test)]
/// [`read_segmented_ply`] on bytes in memory (`path` only names the source in errors).
pub fn parse_segmented_ply(bytes: &[u8], path: &Path, instance_property: Option<&str>) -> Result<PointCloud> {
    let ply_err =
        |offset: usize, msg: String| PredictError::Ply { path: path.to_path_buf(), offset: offset as u64, msg };
    let line_err = |line: usize, msg: String| PredictError::PlyLine { path: path.to_path_buf(), line, msg };
    // Header.
    let end = find(bytes, b"end_header").ok_or_else(|| ply_err(0, "no end_header line".into()))?;
    let mut body = end + b"end_header".len();
    while body < bytes.len() && bytes[body] != b'\n' {
        body += 1;
    }
    body = (body + 1).min(bytes.len()); // past '\n' (a header may end the file)
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| ply_err(0, "header is not UTF-8".into()))?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(line_err(1, "not a PLY file (first line is not 'ply')".into()));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines.enumerate() {
        let lineno = i + 2;
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _] => format = Some(f.to_string()),
            ["element", name, n] => {
                let count = n.parse().map_err(|_| line_err(lineno, format!("bad element count '{n}'")))?;
                elements.push(Element { name: name.to_string(), count, properties: vec![] });
            }
            ["property", "list", ct, ty, name] => {
                let (Some(ct), Some(ty)) = (Scalar::parse(ct), Scalar::parse(ty)) else {
                    return Err(line_err(lineno, format!("unknown list property types in '{line}'")));
                };
                let el = elements.last_mut().ok_or_else(|| line_err(lineno, "property before any element".into()))?;
                el.properties.push(Property { name: name.to_string(), list: Some(ct), ty });
            }
            ["property", ty, name] => {
                let ty = Scalar::parse(ty).ok_or_else(|| line_err(lineno, format!("unknown property type '{ty}'")))?;
                let el = elements.last_mut().ok_or_else(|| line_err(lineno, "property before any element".into()))?;
                el.properties.push(Property { name: name.to_string(), list: None, ty });
            }
            _ => return Err(line_err(lineno, format!("unrecognised header line '{line}'"))),
        }
    }
    let ascii = match format.as_deref() {
        Some("ascii") => None,
        Some("binary_little_endian") => Some(true),
        Some("binary_big_endian") => Some(false),
        other => return Err(ply_err(0, format!("unsupported or missing format {other:?}"))),
    };
    let vi = elements.iter().position(|e| e.name == "vertex").ok_or_else(|| ply_err(0, "no vertex element".into()))?;
    let vertex = &elements[vi];
    let find_prop = |name: &str| vertex.properties.iter().position(|p| p.name == name && p.list.is_none());
    let mut xyz = [0usize; 3];
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        xyz[k] = find_prop(name)
            .ok_or_else(|| PredictError::MissingProperty { path: path.to_path_buf(), property: name.to_string() })?;
    }
    let inst = match instance_property {
        None => None,
        Some(name) => Some(find_prop(name).ok_or_else(|| PredictError::MissingInstanceProperty {
            path: path.to_path_buf(),
            property: name.to_string(),
            available: vertex.properties.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", "),
        })?),
    };
    let rgb = match (find_prop("red"), find_prop("green"), find_prop("blue")) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    // A record takes at least one byte: reserve no more than the body can hold, whatever the
    // header's count says (the body loops report the shortfall).
    let n = vertex.count.min(bytes.len() - body);
    let mut cloud = PointCloud::new(Vec::with_capacity(n), rgb.map(|_| Vec::with_capacity(n)), Vec::with_capacity(n));
    let mut values = vec![0f64; vertex.properties.len()];
    let push = |values: &[f64], cloud: &mut PointCloud| {
        cloud.positions.push(xyz.map(|k| values[k] as f32));
        if let (Some(c), Some(rgb)) = (cloud.colors.as_mut(), rgb) {
            c.push(rgb.map(|k| values[k].clamp(0.0, 255.0) as u8));
        }
        cloud.instances.push(inst.map_or(0, |k| values[k].max(0.0) as u32));
    };
    match ascii {
        None => {
            let text =
                std::str::from_utf8(&bytes[body..]).map_err(|_| ply_err(body, "ascii body is not UTF-8".into()))?;
            let header_lines = header.lines().count() + 1;
            let mut body_lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
            for el in &elements[..=vi] {
                for _ in 0..el.count {
                    let (i, line) = body_lines
                        .next()
                        .ok_or_else(|| ply_err(bytes.len(), format!("file ends inside element '{}'", el.name)))?;
                    if el.name != "vertex" {
                        continue;
                    }
                    let toks: Vec<&str> = line.split_whitespace().collect();
                    if toks.len() < values.len() {
                        return Err(line_err(
                            header_lines + i + 1,
                            format!("{} values, expected {}", toks.len(), values.len()),
                        ));
                    }
                    for (k, v) in values.iter_mut().enumerate() {
                        *v = toks[k]
                            .parse()
                            .map_err(|_| line_err(header_lines + i + 1, format!("'{}' is not a number", toks[k])))?;
                    }
                    push(&values, &mut cloud);
                }
            }
        }
        Some(le) => {
            let mut pos = body;
            let need = |pos: usize, k: usize, what: &str| {
                if pos + k > bytes.len() {
                    Err(ply_err(pos, format!("file ends inside {what}")))
                } else {
                    Ok(())
                }
            };
            for el in &elements[..=vi] {
                for _ in 0..el.count {
                    for (k, p) in el.properties.iter().enumerate() {
                        if let Some(ct) = p.list {
                            need(pos, ct.size(), &el.name)?;
                            let len = ct.read(&bytes[pos..], le) as usize;
                            pos += ct.size() + len * p.ty.size();
                        } else {
                            need(pos, p.ty.size(), &el.name)?;
                            if el.name == "vertex" {
                                values[k] = p.ty.read(&bytes[pos..], le);
                            }
                            pos += p.ty.size();
                        }
                    }
                    if el.name == "vertex" {
                        push(&values, &mut cloud);
                    }
                }
            }
        }
    }
    Ok(cloud)
}

#[cfg(test)]
fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Colour of class index `c`: a fixed palette (golden-ratio hue steps, two saturation/value
/// levels), distinct for every class of the 160-class setting. Unpredicted points are grey.
pub fn class_color(c: usize) -> [u8; 3] {
    let h = (c as f64 * 0.618_033_988_749_895).fract();
    let (s, v) = if (c / 40).is_multiple_of(2) { (0.75, 0.95) } else { (0.55, 0.7) };
    hsv_to_rgb(h, s - 0.1 * ((c / 80) as f64), v)
}

/// Colour of points that belong to no predicted object.
pub const UNPREDICTED_COLOR: [u8; 3] = [128, 128, 128];

fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i32 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|x| (x * 255.0).round() as u8)
}

/// The class-coloured PLY as ascii text: `x y z red green blue` per point.
pub fn colored_ply_text(positions: &[[f32; 3]], colors: &[[u8; 3]]) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment ksgn predict: points coloured by predicted class\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nend_header\n",
        positions.len()
    );
    for (p, c) in positions.iter().zip(colors) {
        s.push_str(&format!("{} {} {} {} {} {}\n", p[0], p[1], p[2], c[0], c[1], c[2]));
    }
    s
}

/// Writes the cloud coloured by `class_of_instance` (instance id → predicted class index); its
/// own colours are not used.
pub fn write_colored_ply(
    path: &Path,
    cloud: &PointCloud,
    class_of_instance: &std::collections::HashMap<u32, usize>,
) -> Result<()> {
    let colors: Vec<[u8; 3]> = cloud
        .instances
        .iter()
        .map(|i| class_of_instance.get(i).map_or(UNPREDICTED_COLOR, |&c| class_color(c)))
        .collect();
    Ok(write_atomic(path, colored_ply_text(&cloud.positions, &colors).as_bytes())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binary_ply(le: bool) -> Vec<u8> {
        let fmt = if le { "binary_little_endian" } else { "binary_big_endian" };
        let mut b = format!(
            "ply\nformat {fmt} 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 2\n\
             property float x\nproperty float y\nproperty float z\nproperty ushort segId\nend_header\n"
        )
        .into_bytes();
        let w32 = |b: &mut Vec<u8>, v: i32| b.extend(if le { v.to_le_bytes() } else { v.to_be_bytes() });
        b.push(3);
        for v in [0, 1, 1] {
            w32(&mut b, v);
        }
        for (p, id) in [([1.0f32, 2.0, 3.0], 7u16), ([-1.0, 0.5, 0.0], 9)] {
            for c in p {
                b.extend(if le { c.to_le_bytes() } else { c.to_be_bytes() });
            }
            b.extend(if le { id.to_le_bytes() } else { id.to_be_bytes() });
        }
        b
    }

    #[test]
    fn reads_binary_both_endians_skipping_a_face_element() {
        for le in [true, false] {
            let c = parse_segmented_ply(&binary_ply(le), Path::new("t.ply"), Some("segId")).unwrap();
            assert_eq!(c.positions, vec![[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0]]);
            assert_eq!(c.instances, vec![7, 9]);
            assert!(c.colors.is_none());
        }
    }

    #[test]
    fn missing_instance_property_and_truncation_are_named() {
        let e = parse_segmented_ply(&binary_ply(true), Path::new("t.ply"), Some("objectId")).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, PredictError::MissingInstanceProperty { .. }), "{msg}");
        assert!(msg.contains("objectId") && msg.contains("segId") && msg.contains("t.ply"), "{msg}");
        let b = binary_ply(true);
        let e = parse_segmented_ply(&b[..b.len() - 3], Path::new("t.ply"), Some("segId")).unwrap_err();
        assert!(matches!(e, PredictError::Ply { .. }), "{e}");
        let e = parse_segmented_ply(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty int objectId\nend_header\n1 2 zz 3\n", Path::new("a.ply"), Some("objectId")).unwrap_err();
        assert!(e.to_string().contains("line 9") && e.to_string().contains("zz"), "{e}");
        // An absurd vertex count reserves nothing it cannot hold and is an error, not an abort.
        let huge = b"ply\nformat ascii 1.0\nelement vertex 18446744073709551615\nproperty float x\nproperty float y\nproperty float z\nend_header";
        let e = parse_segmented_ply(huge, Path::new("h.ply"), None).unwrap_err();
        assert!(e.to_string().contains("h.ply"), "{e}");
    }

    #[test]
    fn colored_ply_round_trips_and_palette_is_distinct() {
        let pos = vec![[0.5f32, -1.25, 2.0], [3.0, 4.0, 5.0]];
        let col = vec![class_color(0), class_color(159)];
        let text = colored_ply_text(&pos, &col);
        let c = parse_segmented_ply(text.as_bytes(), Path::new("c.ply"), None).unwrap();
        assert_eq!(c.positions, pos);
        assert_eq!(c.colors.unwrap(), col);
        let palette: std::collections::HashSet<[u8; 3]> = (0..160).map(class_color).collect();
        assert_eq!(palette.len(), 160);
        assert!(!palette.contains(&UNPREDICTED_COLOR));
    }
}
