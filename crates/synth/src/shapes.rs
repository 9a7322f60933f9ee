//! The per-class size/shape table (`data/class_shapes.tsv`, all 160 3DSSG classes) and the
//! composite templates (boxes, vertical cylinders, ellipsoids) each shape is built from.
//!
//! Object frame: x ∈ [−w/2, w/2], y ∈ [−d/2, d/2] (local −y = front, +y = back), z ∈ [0, h];
//! objects are rotated about z by multiples of 90° only, so every part stays axis-aligned.

use crate::SynthError;
use std::collections::HashMap;
use std::path::Path;
use std::sync::OnceLock;

/// The committed table.
pub const CLASS_SHAPES_TSV: &str = include_str!("../data/class_shapes.tsv");

/// Shape templates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShapeKind {
    Floor,
    Wall,
    Ceiling,
    Box,
    Table,
    Chair,
    Sofa,
    Bed,
    Shelf,
    Cylinder,
    Panel,
    Lamp,
    Plant,
    Ellipsoid,
    Basin,
    Toilet,
    Stool,
}

impl ShapeKind {
    fn parse(s: &str) -> Option<Self> {
        use ShapeKind::*;
        Some(match s {
            "floor" => Floor,
            "wall" => Wall,
            "ceiling" => Ceiling,
            "box" => Box,
            "table" => Table,
            "chair" => Chair,
            "sofa" => Sofa,
            "bed" => Bed,
            "shelf" => Shelf,
            "cylinder" => Cylinder,
            "panel" => Panel,
            "lamp" => Lamp,
            "plant" => Plant,
            "ellipsoid" => Ellipsoid,
            "basin" => Basin,
            "toilet" => Toilet,
            "stool" => Stool,
            _ => return None,
        })
    }

    /// Rotationally symmetric about the vertical axis (the rule of `same symmetry as`).
    pub fn is_rotationally_symmetric(self) -> bool {
        matches!(self, ShapeKind::Cylinder | ShapeKind::Stool | ShapeKind::Lamp | ShapeKind::Plant)
    }

    /// The room's own surfaces.
    pub fn is_structural(self) -> bool {
        matches!(self, ShapeKind::Floor | ShapeKind::Wall | ShapeKind::Ceiling)
    }

    /// Shapes that can hold objects inside (standing in, lying in, inside, hanging in).
    pub fn is_container(self) -> bool {
        matches!(self, ShapeKind::Shelf | ShapeKind::Box | ShapeKind::Basin)
    }
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassShape {
    pub label: String,
    pub shape: ShapeKind,
    /// Typical `[width x, depth y, height z]` in metres.
    pub size: [f64; 3],
    /// Typical bottom height above the floor when wall-mounted.
    pub wall_z: Option<f64>,
    pub color: [u8; 3],
}

/// The parsed table, by label.
#[derive(Debug, Clone)]
pub struct ShapeTable {
    rows: Vec<ClassShape>,
    by_label: HashMap<String, usize>,
}

impl ShapeTable {
    /// Parses the TSV; `file` names the source in errors (line numbers are 1-based).
    pub fn parse(text: &str, file: &Path) -> Result<Self, SynthError> {
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            let err = |msg: String| SynthError::ShapeTable { file: file.display().to_string(), line: i + 1, msg };
            let f: Vec<&str> = line.split('\t').map(str::trim).collect();
            if f.len() != 7 {
                return Err(err(format!("expected 7 tab-separated fields, found {}", f.len())));
            }
            let label = f[0].to_string();
            if ksgn_vocab::class160_index(&label).is_none() {
                return Err(err(format!("unknown class name '{label}' (not one of the 160 3DSSG classes)")));
            }
            let shape = ShapeKind::parse(f[1]).ok_or_else(|| err(format!("unknown shape '{}' for '{label}'", f[1])))?;
            let mut size = [0.0; 3];
            for k in 0..3 {
                let v: f64 = f[2 + k]
                    .parse()
                    .map_err(|_| err(format!("size field {} ('{}') of '{label}' is not a number", k + 1, f[2 + k])))?;
                if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                    return Err(err(format!("impossible size {v} m for '{label}' (must be in (0, 10])")));
                }
                size[k] = v;
            }
            let wall_z = match f[5] {
                "-" => None,
                s => {
                    let v: f64 = s.parse().map_err(|_| err(format!("wall_z '{s}' of '{label}' is not a number")))?;
                    if !(v.is_finite() && v >= 0.0 && v + size[2] <= 3.2) {
                        return Err(err(format!(
                            "impossible wall height {v} m for '{label}' (bottom + height must fit a 3.2 m room)"
                        )));
                    }
                    Some(v)
                }
            };
            let hex = f[6]
                .strip_prefix('#')
                .filter(|h| h.len() == 6)
                .ok_or_else(|| err(format!("colour '{}' is not #rrggbb", f[6])))?;
            let mut color = [0u8; 3];
            for k in 0..3 {
                color[k] = u8::from_str_radix(&hex[2 * k..2 * k + 2], 16)
                    .map_err(|_| err(format!("colour '{}' is not #rrggbb", f[6])))?;
            }
            rows.push(ClassShape { label, shape, size, wall_z, color });
        }
        let by_label: HashMap<String, usize> = rows.iter().enumerate().map(|(i, r)| (r.label.clone(), i)).collect();
        if by_label.len() != rows.len() {
            return Err(SynthError::ShapeTable {
                file: file.display().to_string(),
                line: 0,
                msg: "duplicate class rows".into(),
            });
        }
        Ok(Self { rows, by_label })
    }

    pub fn get(&self, label: &str) -> Option<&ClassShape> {
        self.by_label.get(label).map(|&i| &self.rows[i])
    }

    pub fn rows(&self) -> &[ClassShape] {
        &self.rows
    }
}

/// The embedded table (checked to cover exactly the 160 classes by a test).
pub fn shape_table() -> &'static ShapeTable {
    static T: OnceLock<ShapeTable> = OnceLock::new();
    T.get_or_init(|| {
        ShapeTable::parse(CLASS_SHAPES_TSV, Path::new("crates/synth/data/class_shapes.tsv"))
            .expect("committed shape table parses")
    })
}

/// A solid part of an object, in world coordinates (axis-aligned).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// `[min, max]`.
    Cuboid { min: [f64; 3], max: [f64; 3] },
    /// Vertical elliptic cylinder: centre (x, y), radii (rx, ry), z range.
    Cylinder { c: [f64; 2], r: [f64; 2], z: [f64; 2] },
    /// Ellipsoid: centre and radii.
    Ellipsoid { c: [f64; 3], r: [f64; 3] },
}

impl Primitive {
    /// Axis-aligned bounds `[min, max]`.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        match *self {
            Primitive::Cuboid { min, max } => (min, max),
            Primitive::Cylinder { c, r, z } => ([c[0] - r[0], c[1] - r[1], z[0]], [c[0] + r[0], c[1] + r[1], z[1]]),
            Primitive::Ellipsoid { c, r } => {
                ([c[0] - r[0], c[1] - r[1], c[2] - r[2]], [c[0] + r[0], c[1] + r[1], c[2] + r[2]])
            }
        }
    }

    /// Whether `p` lies inside the solid grown by `eps` (metres).
    pub fn contains(&self, p: [f64; 3], eps: f64) -> bool {
        match *self {
            Primitive::Cuboid { min, max } => (0..3).all(|k| p[k] >= min[k] - eps && p[k] <= max[k] + eps),
            Primitive::Cylinder { c, r, z } => {
                if p[2] < z[0] - eps || p[2] > z[1] + eps {
                    return false;
                }
                let dx = (p[0] - c[0]) / (r[0] + eps);
                let dy = (p[1] - c[1]) / (r[1] + eps);
                dx * dx + dy * dy <= 1.0
            }
            Primitive::Ellipsoid { c, r } => (0..3).map(|k| ((p[k] - c[k]) / (r[k] + eps)).powi(2)).sum::<f64>() <= 1.0,
        }
    }

    /// Surface area (ellipsoid: Thomsen's approximation).
    pub fn area(&self) -> f64 {
        match *self {
            Primitive::Cuboid { min, max } => {
                let (a, b, c) = (max[0] - min[0], max[1] - min[1], max[2] - min[2]);
                2.0 * (a * b + b * c + a * c)
            }
            Primitive::Cylinder { r, z, .. } => {
                let h = z[1] - z[0];
                let perim =
                    std::f64::consts::PI * (3.0 * (r[0] + r[1]) - ((3.0 * r[0] + r[1]) * (r[0] + 3.0 * r[1])).sqrt());
                perim * h + 2.0 * std::f64::consts::PI * r[0] * r[1]
            }
            Primitive::Ellipsoid { r, .. } => {
                let p = 1.6075;
                let (a, b, c) = (r[0].powf(p), r[1].powf(p), r[2].powf(p));
                4.0 * std::f64::consts::PI * ((a * b + a * c + b * c) / 3.0).powf(1.0 / p)
            }
        }
    }
}

/// Rotation about z by `quarter` × 90°: the local offset `(x, y)` in world axes.
pub fn rotate_xy(quarter: u8, x: f64, y: f64) -> (f64, f64) {
    match quarter % 4 {
        0 => (x, y),
        1 => (-y, x),
        2 => (-x, -y),
        _ => (y, -x),
    }
}

/// World-axis extents of a local size rotated by `quarter`.
pub fn rotated_extent(size: [f64; 3], quarter: u8) -> [f64; 3] {
    if quarter % 2 == 1 {
        [size[1], size[0], size[2]]
    } else {
        size
    }
}

/// A local box `[x0, x1] × [y0, y1] × [z0, z1]` given as fractions of the size (x, y in [−0.5, 0.5],
/// z in [0, 1]) placed at `base` (bottom centre) with rotation `quarter`.
fn frac_box(base: [f64; 3], size: [f64; 3], q: u8, x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> Primitive {
    let (ax, ay) = rotate_xy(q, x[0] * size[0], y[0] * size[1]);
    let (bx, by) = rotate_xy(q, x[1] * size[0], y[1] * size[1]);
    Primitive::Cuboid {
        min: [base[0] + ax.min(bx), base[1] + ay.min(by), base[2] + z[0] * size[2]],
        max: [base[0] + ax.max(bx), base[1] + ay.max(by), base[2] + z[1] * size[2]],
    }
}

fn frac_cyl(base: [f64; 3], size: [f64; 3], q: u8, c: [f64; 2], r: [f64; 2], z: [f64; 2]) -> Primitive {
    let (cx, cy) = rotate_xy(q, c[0] * size[0], c[1] * size[1]);
    let ext = rotated_extent([r[0] * size[0], r[1] * size[1], 0.0], q);
    Primitive::Cylinder {
        c: [base[0] + cx, base[1] + cy],
        r: [ext[0], ext[1]],
        z: [base[2] + z[0] * size[2], base[2] + z[1] * size[2]],
    }
}

/// The parts of an object of `shape` with local `size`, bottom centre `base`, rotation `quarter`.
pub fn primitives(shape: ShapeKind, size: [f64; 3], base: [f64; 3], q: u8) -> Vec<Primitive> {
    use ShapeKind::*;
    let full = [-0.5, 0.5];
    let b = |x: [f64; 2], y: [f64; 2], z: [f64; 2]| frac_box(base, size, q, x, y, z);
    // Legs are ~5 cm whatever the object size.
    let lx = (0.05 / size[0]).min(0.2);
    let ly = (0.05 / size[1]).min(0.2);
    let legs = |top: f64| -> Vec<Primitive> {
        let mut v = Vec::new();
        for sx in [[-0.5, -0.5 + lx], [0.5 - lx, 0.5]] {
            for sy in [[-0.5, -0.5 + ly], [0.5 - ly, 0.5]] {
                v.push(b(sx, sy, [0.0, top]));
            }
        }
        v
    };
    match shape {
        Floor | Wall | Ceiling | Box | Panel => vec![b(full, full, [0.0, 1.0])],
        Table => {
            let t = 1.0 - (0.04 / size[2]).min(0.3);
            let mut v = legs(t);
            v.push(b(full, full, [t, 1.0]));
            v
        }
        Chair => {
            let mut v = legs(0.45);
            v.push(b(full, full, [0.45, 0.52]));
            v.push(b(full, [0.5 - (0.06 / size[1]).min(0.3), 0.5], [0.52, 1.0]));
            v
        }
        Sofa => vec![
            b(full, full, [0.0, 0.5]),
            b(full, [0.3, 0.5], [0.5, 1.0]),
            b([-0.5, -0.38], [-0.5, 0.3], [0.5, 0.7]),
            b([0.38, 0.5], [-0.5, 0.3], [0.5, 0.7]),
        ],
        Bed => vec![b(full, full, [0.0, 0.55]), b(full, [0.45, 0.5], [0.55, 1.0])],
        Shelf => {
            let t = (0.02 / size[0]).min(0.1);
            let mut v = vec![
                b([-0.5, -0.5 + t], full, [0.0, 1.0]),
                b([0.5 - t, 0.5], full, [0.0, 1.0]),
                b([-0.5 + t, 0.5 - t], [0.46, 0.5], [0.0, 1.0]),
            ];
            let bt = (0.02 / size[2]).min(0.05);
            for &z in &SHELF_BOARDS {
                v.push(b([-0.5 + t, 0.5 - t], [-0.5, 0.46], [z, z + bt]));
            }
            v
        }
        Cylinder => vec![frac_cyl(base, size, q, [0.0, 0.0], [0.5, 0.5], [0.0, 1.0])],
        Lamp => vec![
            frac_cyl(base, size, q, [0.0, 0.0], [0.35, 0.35], [0.0, 0.04]),
            frac_cyl(base, size, q, [0.0, 0.0], [0.06, 0.06], [0.04, 0.7]),
            frac_cyl(base, size, q, [0.0, 0.0], [0.5, 0.5], [0.7, 1.0]),
        ],
        Plant => vec![
            frac_cyl(base, size, q, [0.0, 0.0], [0.32, 0.32], [0.0, 0.35]),
            Primitive::Ellipsoid {
                c: [base[0], base[1], base[2] + 0.675 * size[2]],
                r: rotated_extent([0.5 * size[0], 0.5 * size[1], 0.325 * size[2]], q),
            },
        ],
        Ellipsoid => vec![Primitive::Ellipsoid {
            c: [base[0], base[1], base[2] + 0.5 * size[2]],
            r: rotated_extent([0.5 * size[0], 0.5 * size[1], 0.5 * size[2]], q),
        }],
        Basin => {
            let tx = (0.03 / size[0]).min(0.15);
            let ty = (0.03 / size[1]).min(0.15);
            vec![
                b(full, full, [0.0, BASIN_BOTTOM]),
                b([-0.5, -0.5 + tx], full, [0.0, 1.0]),
                b([0.5 - tx, 0.5], full, [0.0, 1.0]),
                b([-0.5 + tx, 0.5 - tx], [-0.5, -0.5 + ty], [0.0, 1.0]),
                b([-0.5 + tx, 0.5 - tx], [0.5 - ty, 0.5], [0.0, 1.0]),
            ]
        }
        Toilet => {
            vec![frac_cyl(base, size, q, [0.0, -0.15], [0.5, 0.35], [0.0, 0.55]), b(full, [0.3, 0.5], [0.0, 1.0])]
        }
        Stool => {
            let mut v = legs(0.92);
            v.push(frac_cyl(base, size, q, [0.0, 0.0], [0.5, 0.5], [0.92, 1.0]));
            v
        }
    }
}

/// Heights (fractions) of the shelf boards; objects inside a shelf rest on one of them.
pub const SHELF_BOARDS: [f64; 4] = [0.0, 0.33, 0.66, 0.97];
/// Height fraction of a basin's bottom plate.
pub const BASIN_BOTTOM: f64 = 0.08;

/// Where objects can rest on top of a shape: local footprint fractions `(x range, y range)` and
/// height fraction of the surface.
pub fn top_surface(shape: ShapeKind) -> ([f64; 2], [f64; 2], f64) {
    use ShapeKind::*;
    match shape {
        Chair => ([-0.5, 0.5], [-0.5, 0.38], 0.52),
        Sofa => ([-0.38, 0.38], [-0.5, 0.3], 0.5),
        Bed => ([-0.5, 0.5], [-0.5, 0.45], 0.55),
        _ => ([-0.5, 0.5], [-0.5, 0.5], 1.0),
    }
}

/// The spaces inside a container as local fractions `(x range, y range, z range)`: one per
/// shelf level, the hollow of a basin, the inner box of a closed box.
pub fn interiors(shape: ShapeKind, size: [f64; 3]) -> Vec<([f64; 2], [f64; 2], [f64; 2])> {
    use ShapeKind::*;
    match shape {
        Shelf => {
            let t = (0.02 / size[0]).min(0.1) + 0.005;
            let bt = (0.02 / size[2]).min(0.05);
            (0..3)
                .map(|i| ([-0.5 + t, 0.5 - t], [-0.5, 0.45], [SHELF_BOARDS[i] + bt, SHELF_BOARDS[i + 1] - 0.005]))
                .collect()
        }
        Basin => {
            let tx = (0.03 / size[0]).min(0.15) + 0.005;
            let ty = (0.03 / size[1]).min(0.15) + 0.005;
            vec![([-0.5 + tx, 0.5 - tx], [-0.5 + ty, 0.5 - ty], [BASIN_BOTTOM, 1.0])]
        }
        Box => vec![([-0.45, 0.45], [-0.45, 0.45], [0.05, 0.95])],
        _ => Vec::new(),
    }
}
