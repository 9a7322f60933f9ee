//! The per-class shape table (`data/class_shapes.tsv`, all 160 3DSSG classes: one or more
//! templates per class, each a shape and a per-axis log-normal size distribution; the
//! [`CONFUSABLE_PAIRS`] whose distributions overlap) and the composite templates (boxes,
//! vertical cylinders, ellipsoids) each shape is built from.
//!
//! Object frame: x ∈ [−w/2, w/2], y ∈ [−d/2, d/2] (local −y = front, +y = back), z ∈ [0, h];
//! objects turn freely about z (`yaw`), and every part carries the object's yaw
//! ([`Primitive`]), so placement, collision, ray casting and the rules see the turned geometry.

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

/// One shape template of a class: a shape and a per-axis log-normal size distribution.
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    pub shape: ShapeKind,
    /// Median `[width x, depth y, height z]` in metres.
    pub size: [f64; 3],
    /// Per-axis log-normal spread: an instance's size is `size · exp(spread · z)`, z standard
    /// normal clamped to `[−SIZE_Z_CLAMP, SIZE_Z_CLAMP]`.
    pub spread: [f64; 3],
    /// Typical bottom height above the floor when wall-mounted.
    pub wall_z: Option<f64>,
    pub color: [u8; 3],
    /// Relative frequency within the class.
    pub weight: f64,
}

impl Template {
    /// The largest size the distribution gives (at `+SIZE_Z_CLAMP` on every axis).
    pub fn max_size(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| self.size[k] * (self.spread[k] * SIZE_Z_CLAMP).exp())
    }
}

/// Size draws are clamped to ±2 standard deviations: no absurd furniture from the tails.
pub const SIZE_Z_CLAMP: f64 = 2.0;

/// What one object instance is made of: its template's shape, a drawn size, the template's
/// wall height and colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Instance {
    pub shape: ShapeKind,
    pub size: [f64; 3],
    pub wall_z: Option<f64>,
    pub color: [u8; 3],
}

/// The rows of one class. `shape`, `size`, `wall_z` and `color` are those of the primary (first)
/// template: what needs one figure per class (the knowledge probe's twins, `objects.json`'s
/// colour, container and symmetry tests, which all templates of a class agree on).
#[derive(Debug, Clone, PartialEq)]
pub struct ClassShape {
    pub label: String,
    pub shape: ShapeKind,
    /// Median `[width x, depth y, height z]` of the primary template, in metres.
    pub size: [f64; 3],
    /// Typical bottom height above the floor when wall-mounted.
    pub wall_z: Option<f64>,
    pub color: [u8; 3],
    /// At least one; the first is the primary.
    pub templates: Vec<Template>,
}

impl ClassShape {
    /// Draws an instance: a template by weight, then each axis from its log-normal.
    pub fn sample_instance<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> Instance {
        let total: f64 = self.templates.iter().map(|t| t.weight).sum();
        let mut x = rng.gen::<f64>() * total;
        let mut t = &self.templates[self.templates.len() - 1];
        for c in &self.templates {
            if x < c.weight {
                t = c;
                break;
            }
            x -= c.weight;
        }
        let size = [0, 1, 2]
            .map(|k| t.size[k] * (t.spread[k] * standard_normal(rng).clamp(-SIZE_Z_CLAMP, SIZE_Z_CLAMP)).exp());
        Instance { shape: t.shape, size, wall_z: t.wall_z, color: t.color }
    }
}

/// A standard normal draw (Box–Muller).
fn standard_normal<R: rand::Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Classes that real scans confuse (the paper's error analysis: pillow/cushion; also
/// chair/stool/side table, cabinet/wardrobe/shelf, curtain/blinds, box/basket) and other
/// neighbours of one furniture family, whose size distributions are declared to overlap (a test
/// checks it). Not here: the paper's chair/side table (real chairs are 0.2–0.4 m taller than
/// side tables, so only a chair seen without its back looks like one), wall/curtain,
/// wall/wardrobe and wall/blinds (they depend on how much of a wall a scan sees): both are the
/// observation model's, not the size table's.
pub const CONFUSABLE_PAIRS: [(&str, &str); 13] = [
    ("pillow", "cushion"),
    ("chair", "stool"),
    ("stool", "side table"),
    ("cabinet", "wardrobe"),
    ("cabinet", "shelf"),
    ("curtain", "blinds"),
    ("box", "basket"),
    ("table", "desk"),
    ("side table", "nightstand"),
    ("nightstand", "bedside table"),
    ("sofa", "couch"),
    ("trash can", "bin"),
    ("cabinet", "commode"),
];

/// The parsed table, by label.
#[derive(Debug, Clone)]
pub struct ShapeTable {
    rows: Vec<ClassShape>,
    by_label: HashMap<String, usize>,
}

/// Number of tab-separated fields of a row.
const FIELDS: usize = 11;

impl ShapeTable {
    /// Parses the TSV (one row per template, the rows of a class consecutive); `file` names the
    /// source in errors (line numbers are 1-based).
    pub fn parse(text: &str, file: &Path) -> Result<Self, SynthError> {
        let mut rows: Vec<ClassShape> = Vec::new();
        let mut by_label: HashMap<String, usize> = HashMap::new();
        for (i, line) in text.lines().enumerate() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            let err = |msg: String| SynthError::ShapeTable { file: file.display().to_string(), line: i + 1, msg };
            let f: Vec<&str> = line.split('\t').map(str::trim).collect();
            if f.len() != FIELDS {
                return Err(err(format!("expected {FIELDS} tab-separated fields, found {}", f.len())));
            }
            let label = f[0].to_string();
            if ksgn_vocab::class160_index(&label).is_none() {
                return Err(err(format!("unknown class name '{label}' (not one of the 160 3DSSG classes)")));
            }
            let shape = ShapeKind::parse(f[1]).ok_or_else(|| err(format!("unknown shape '{}' for '{label}'", f[1])))?;
            let number = |k: usize, what: &str| -> Result<f64, SynthError> {
                f[k].parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| err(format!("{what} ('{}') of '{label}' is not a number", f[k])))
            };
            let mut size = [0.0; 3];
            let mut spread = [0.0; 3];
            for k in 0..3 {
                size[k] = number(2 + k, &format!("size field {}", k + 1))?;
                spread[k] = number(5 + k, &format!("spread field {}", k + 1))?;
                if !(0.0..=0.5).contains(&spread[k]) {
                    return Err(err(format!("spread {} of '{label}' outside [0, 0.5]", spread[k])));
                }
                if shape.is_structural() && spread[k] != 0.0 {
                    return Err(err(format!(
                        "room surface '{label}' has spread {} (its size is the room's)",
                        spread[k]
                    )));
                }
            }
            let wall_z = match f[8] {
                "-" => None,
                s => Some(
                    s.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| err(format!("wall_z '{s}' of '{label}' is not a number")))?,
                ),
            };
            let hex = f[9]
                .strip_prefix('#')
                .filter(|h| h.len() == 6)
                .ok_or_else(|| err(format!("colour '{}' is not #rrggbb", f[9])))?;
            let mut color = [0u8; 3];
            for k in 0..3 {
                color[k] = u8::from_str_radix(&hex[2 * k..2 * k + 2], 16)
                    .map_err(|_| err(format!("colour '{}' is not #rrggbb", f[9])))?;
            }
            let weight = number(10, "weight")?;
            if weight <= 0.0 {
                return Err(err(format!("weight {weight} of '{label}' is not positive")));
            }
            let t = Template { shape, size, spread, wall_z, color, weight };
            let max = t.max_size();
            for k in 0..3 {
                if !(size[k] > 0.0 && max[k] <= 10.0) {
                    return Err(err(format!(
                        "impossible size {} m for '{label}' (median and median·exp(2·spread) must be in (0, 10])",
                        size[k]
                    )));
                }
            }
            if let Some(z) = wall_z {
                if !(z >= 0.0 && z + max[2] <= 3.2) {
                    return Err(err(format!(
                        "impossible wall height {z} m for '{label}' (bottom + largest height {:.2} m must fit a 3.2 m room)",
                        max[2]
                    )));
                }
            }
            match by_label.get(&label) {
                Some(&j) if j + 1 == rows.len() => {
                    let primary = &rows[j].templates[0];
                    let agree = |a: ShapeKind, b: ShapeKind| {
                        a.is_structural() == b.is_structural()
                            && a.is_container() == b.is_container()
                            && a.is_rotationally_symmetric() == b.is_rotationally_symmetric()
                    };
                    if !agree(primary.shape, shape) {
                        return Err(err(format!(
                            "template shape '{}' of '{label}' disagrees with its first template's {:?} on being a room \
                             surface, a container or rotationally symmetric",
                            f[1], primary.shape
                        )));
                    }
                    rows[j].templates.push(t);
                }
                Some(_) => {
                    return Err(err(format!("rows of '{label}' are not consecutive (it already has rows above)")));
                }
                None => {
                    by_label.insert(label.clone(), rows.len());
                    rows.push(ClassShape { label, shape, size, wall_z, color, templates: vec![t] });
                }
            }
        }
        Ok(Self { rows, by_label })
    }

    pub fn get(&self, label: &str) -> Option<&ClassShape> {
        self.by_label.get(label).map(|&i| &self.rows[i])
    }

    /// One entry per class, in file order.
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

/// A solid part of an object in world coordinates, turned about the vertical axis through its
/// centre by `yaw` (radians, counter-clockwise seen from above; every part of an object has the
/// object's yaw). Sizes are along the part's own axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// Box: centre `c`, half sizes `h`.
    Cuboid { c: [f64; 3], h: [f64; 3], yaw: f64 },
    /// Vertical elliptic cylinder: centre (x, y), radii (rx, ry), z range.
    Cylinder { c: [f64; 2], r: [f64; 2], z: [f64; 2], yaw: f64 },
    /// Ellipsoid: centre and radii.
    Ellipsoid { c: [f64; 3], r: [f64; 3], yaw: f64 },
}

/// `(cos, sin)` of a yaw, with values within 1e-12 of 0 or ±1 snapped, so that quarter turns
/// (walls, objects against walls) stay exactly axis-aligned.
pub fn yaw_cos_sin(yaw: f64) -> (f64, f64) {
    let snap = |v: f64| {
        if v.abs() < 1e-12 {
            0.0
        } else if (v.abs() - 1.0).abs() < 1e-12 {
            v.signum()
        } else {
            v
        }
    };
    let (s, c) = yaw.sin_cos();
    (snap(c), snap(s))
}

/// Nearest ray parameter above this counts as a hit (metres along a unit ray).
const RAY_EPS: f64 = 1e-9;

impl Primitive {
    fn yaw(&self) -> f64 {
        match *self {
            Primitive::Cuboid { yaw, .. } | Primitive::Cylinder { yaw, .. } | Primitive::Ellipsoid { yaw, .. } => yaw,
        }
    }

    /// Centre of the part (cylinder: of its axis, z = bottom).
    fn origin(&self) -> [f64; 3] {
        match *self {
            Primitive::Cuboid { c, .. } | Primitive::Ellipsoid { c, .. } => c,
            Primitive::Cylinder { c, z, .. } => [c[0], c[1], z[0]],
        }
    }

    /// World point → part frame (origin at [`Self::origin`], axes of the part).
    fn world_to_local(&self, p: [f64; 3]) -> [f64; 3] {
        let o = self.origin();
        let (c, s) = yaw_cos_sin(self.yaw());
        let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
        [c * dx + s * dy, -s * dx + c * dy, p[2] - o[2]]
    }

    fn dir_to_local(&self, d: [f64; 3]) -> [f64; 3] {
        let (c, s) = yaw_cos_sin(self.yaw());
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
    }

    fn dir_to_world(&self, d: [f64; 3]) -> [f64; 3] {
        let (c, s) = yaw_cos_sin(self.yaw());
        [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]
    }

    /// Part frame → world.
    pub fn local_to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let o = self.origin();
        let d = self.dir_to_world(p);
        [o[0] + d[0], o[1] + d[1], o[2] + d[2]]
    }

    /// The part's bounding box in its own frame: `(half sizes x, y; z range)` about its origin.
    pub fn local_box(&self) -> ([f64; 2], [f64; 2]) {
        match *self {
            Primitive::Cuboid { h, .. } => ([h[0], h[1]], [-h[2], h[2]]),
            Primitive::Cylinder { r, z, .. } => (r, [0.0, z[1] - z[0]]),
            Primitive::Ellipsoid { r, .. } => ([r[0], r[1]], [-r[2], r[2]]),
        }
    }

    /// The part's oriented footprint: centre (x, y), half sizes along its axes, yaw, z range.
    pub fn footprint(&self) -> Footprint {
        let o = self.origin();
        let (h, z) = self.local_box();
        Footprint { c: [o[0], o[1]], h, yaw: self.yaw(), z: [o[2] + z[0], o[2] + z[1]] }
    }

    /// World axis-aligned bounds `[min, max]`.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let (c, s) = yaw_cos_sin(self.yaw());
        let o = self.origin();
        let (ex, ey) = match *self {
            // An ellipse's extent along a world axis: sqrt((rx cos)^2 + (ry sin)^2).
            Primitive::Cylinder { r: [rx, ry], .. } | Primitive::Ellipsoid { r: [rx, ry, _], .. } => {
                ((rx * c).hypot(ry * s), (rx * s).hypot(ry * c))
            }
            Primitive::Cuboid { h, .. } => (c.abs() * h[0] + s.abs() * h[1], s.abs() * h[0] + c.abs() * h[1]),
        };
        let (_, z) = self.local_box();
        ([o[0] - ex, o[1] - ey, o[2] + z[0]], [o[0] + ex, o[1] + ey, o[2] + z[1]])
    }

    /// Whether `p` lies inside the solid grown by `eps` (metres; negative shrinks).
    pub fn contains(&self, p: [f64; 3], eps: f64) -> bool {
        let q = self.world_to_local(p);
        match *self {
            Primitive::Cuboid { h, .. } => (0..3).all(|k| q[k].abs() <= h[k] + eps),
            Primitive::Cylinder { r, z, .. } => {
                if q[2] < -eps || q[2] > z[1] - z[0] + eps {
                    return false;
                }
                let dx = q[0] / (r[0] + eps);
                let dy = q[1] / (r[1] + eps);
                dx * dx + dy * dy <= 1.0
            }
            Primitive::Ellipsoid { r, .. } => (0..3).map(|k| (q[k] / (r[k] + eps)).powi(2)).sum::<f64>() <= 1.0,
        }
    }

    /// Surface area (ellipsoid: Thomsen's approximation).
    pub fn area(&self) -> f64 {
        match *self {
            Primitive::Cuboid { h, .. } => {
                let (a, b, c) = (2.0 * h[0], 2.0 * h[1], 2.0 * h[2]);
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

    /// Nearest entry of the ray `o + t d` (t > 0, `d` any length) into the solid: `(t, outward
    /// unit normal in world axes)`. A ray starting inside the solid does not hit it.
    pub fn ray_hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, [f64; 3])> {
        let lo = self.world_to_local(o);
        let ld = self.dir_to_local(d);
        let (t, n) = match *self {
            Primitive::Cuboid { h, .. } => {
                let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, 0);
                for k in 0..3 {
                    if ld[k].abs() < 1e-15 {
                        if lo[k].abs() > h[k] {
                            return None;
                        }
                        continue;
                    }
                    let (a, b) = ((-h[k] - lo[k]) / ld[k], (h[k] - lo[k]) / ld[k]);
                    let (a, b) = if a < b { (a, b) } else { (b, a) };
                    if a > t0 {
                        t0 = a;
                        axis = k;
                    }
                    t1 = t1.min(b);
                }
                if t0 > t1 || t0 <= RAY_EPS {
                    return None;
                }
                let mut n = [0.0; 3];
                n[axis] = -ld[axis].signum();
                (t0, n)
            }
            Primitive::Cylinder { r, z, .. } => {
                let hz = z[1] - z[0];
                let (ox, oy, dx, dy) = (lo[0] / r[0], lo[1] / r[1], ld[0] / r[0], ld[1] / r[1]);
                let mut best: Option<(f64, [f64; 3])> = None;
                let a = dx * dx + dy * dy;
                if a > 1e-18 {
                    let b = ox * dx + oy * dy;
                    let c = ox * ox + oy * oy - 1.0;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let zt = lo[2] + t * ld[2];
                        if t > RAY_EPS && (0.0..=hz).contains(&zt) {
                            let (px, py) = (ox + t * dx, oy + t * dy);
                            best = Some((t, normalized([px / r[0], py / r[1], 0.0])));
                        }
                    }
                }
                if ld[2].abs() > 1e-15 {
                    for (zc, nz) in [(0.0, -1.0), (hz, 1.0)] {
                        let t = (zc - lo[2]) / ld[2];
                        let (px, py) = (ox + t * dx, oy + t * dy);
                        if t > RAY_EPS && px * px + py * py <= 1.0 && best.is_none_or(|b| t < b.0) {
                            best = Some((t, [0.0, 0.0, nz]));
                        }
                    }
                }
                best?
            }
            Primitive::Ellipsoid { r, .. } => {
                let so = [lo[0] / r[0], lo[1] / r[1], lo[2] / r[2]];
                let sd = [ld[0] / r[0], ld[1] / r[1], ld[2] / r[2]];
                let a = dot(sd, sd);
                let b = dot(so, sd);
                let c = dot(so, so) - 1.0;
                let disc = b * b - a * c;
                if disc < 0.0 || a <= 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / a;
                if t <= RAY_EPS {
                    return None;
                }
                let p = [0, 1, 2].map(|k| (so[k] + t * sd[k]) / r[k]);
                (t, normalized(p))
            }
        };
        Some((t, self.dir_to_world(n)))
    }
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn normalized(v: [f64; 3]) -> [f64; 3] {
    let l = dot(v, v).sqrt().max(1e-300);
    v.map(|x| x / l)
}

/// An oriented rectangle in the horizontal plane with a z range: the footprint of a box turned
/// about the vertical axis (parts, and objects' construction boxes in [`crate::rules`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Centre (x, y).
    pub c: [f64; 2],
    /// Half sizes along the rectangle's own axes.
    pub h: [f64; 2],
    pub yaw: f64,
    pub z: [f64; 2],
}

impl Footprint {
    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (c, s) = yaw_cos_sin(self.yaw);
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(sx, sy)| {
            let (x, y) = (sx * self.h[0], sy * self.h[1]);
            [self.c[0] + c * x - s * y, self.c[1] + s * x + c * y]
        })
    }

    /// Unit axes of the rectangle.
    fn axes(&self) -> [[f64; 2]; 2] {
        let (c, s) = yaw_cos_sin(self.yaw);
        [[c, s], [-s, c]]
    }

    /// Separating-axis overlap of the two rectangles in the plane: the smallest overlap of their
    /// projections over the four edge normals (positive = interpenetrating by that much,
    /// negative = separated).
    pub fn plane_overlap(&self, other: &Footprint) -> f64 {
        let (ca, cb) = (self.corners(), other.corners());
        let mut m = f64::INFINITY;
        for ax in self.axes().into_iter().chain(other.axes()) {
            let proj = |cs: &[[f64; 2]; 4]| {
                cs.iter()
                    .map(|p| p[0] * ax[0] + p[1] * ax[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
            };
            let ((a0, a1), (b0, b1)) = (proj(&ca), proj(&cb));
            m = m.min(a1.min(b1) - a0.max(b0));
        }
        m
    }

    /// Distance between the two rectangles in the plane (0 when they touch or overlap).
    pub fn plane_gap(&self, other: &Footprint) -> f64 {
        if self.plane_overlap(other) >= 0.0 {
            return 0.0;
        }
        let (ca, cb) = (self.corners(), other.corners());
        let mut g = f64::INFINITY;
        for (p, q) in [(&ca, &cb), (&cb, &ca)] {
            for v in p.iter() {
                for i in 0..4 {
                    g = g.min(point_segment_distance(*v, q[i], q[(i + 1) % 4]));
                }
            }
        }
        g
    }

    /// Whether `p` (x, y) lies in the rectangle grown by `tol`.
    pub fn contains_xy(&self, p: [f64; 2], tol: f64) -> bool {
        let (c, s) = yaw_cos_sin(self.yaw);
        let (dx, dy) = (p[0] - self.c[0], p[1] - self.c[1]);
        (c * dx + s * dy).abs() <= self.h[0] + tol && (-s * dx + c * dy).abs() <= self.h[1] + tol
    }
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (ap[0] - t * ab[0]).hypot(ap[1] - t * ab[1])
}

/// Rotation about z by `yaw`: the local offset `(x, y)` in world axes.
pub fn rotate_xy(yaw: f64, x: f64, y: f64) -> (f64, f64) {
    let (c, s) = yaw_cos_sin(yaw);
    (c * x - s * y, s * x + c * y)
}

/// World-axis extents of a local box `size` turned by `yaw`.
pub fn rotated_extent(size: [f64; 3], yaw: f64) -> [f64; 3] {
    let (c, s) = yaw_cos_sin(yaw);
    let (c, s) = (c.abs(), s.abs());
    [c * size[0] + s * size[1], s * size[0] + c * size[1], size[2]]
}

/// The yaw of `quarter` quarter turns.
pub fn quarter_yaw(quarter: u8) -> f64 {
    quarter as f64 * std::f64::consts::FRAC_PI_2
}

/// A local box `[x0, x1] × [y0, y1] × [z0, z1]` given as fractions of the size (x, y in [−0.5, 0.5],
/// z in [0, 1]) placed at `base` (bottom centre) with rotation `q` (yaw, radians).
fn frac_box(base: [f64; 3], size: [f64; 3], q: f64, x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> Primitive {
    let (cx, cy) = rotate_xy(q, 0.5 * (x[0] + x[1]) * size[0], 0.5 * (y[0] + y[1]) * size[1]);
    Primitive::Cuboid {
        c: [base[0] + cx, base[1] + cy, base[2] + 0.5 * (z[0] + z[1]) * size[2]],
        h: [0.5 * (x[1] - x[0]) * size[0], 0.5 * (y[1] - y[0]) * size[1], 0.5 * (z[1] - z[0]) * size[2]],
        yaw: q,
    }
}

fn frac_cyl(base: [f64; 3], size: [f64; 3], q: f64, c: [f64; 2], r: [f64; 2], z: [f64; 2]) -> Primitive {
    let (cx, cy) = rotate_xy(q, c[0] * size[0], c[1] * size[1]);
    Primitive::Cylinder {
        c: [base[0] + cx, base[1] + cy],
        r: [r[0] * size[0], r[1] * size[1]],
        z: [base[2] + z[0] * size[2], base[2] + z[1] * size[2]],
        yaw: q,
    }
}

/// An ellipsoid centred on the object's axis at height fraction `cz`, radii as fractions of the size.
fn frac_ellipsoid(base: [f64; 3], size: [f64; 3], q: f64, cz: f64, r: [f64; 3]) -> Primitive {
    Primitive::Ellipsoid {
        c: [base[0], base[1], base[2] + cz * size[2]],
        r: [r[0] * size[0], r[1] * size[1], r[2] * size[2]],
        yaw: q,
    }
}

/// The parts of an object of `shape` with local `size`, bottom centre `base`, yaw `q` (radians).
pub fn primitives(shape: ShapeKind, size: [f64; 3], base: [f64; 3], q: f64) -> Vec<Primitive> {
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
            frac_ellipsoid(base, size, q, 0.675, [0.5, 0.5, 0.325]),
        ],
        Ellipsoid => vec![frac_ellipsoid(base, size, q, 0.5, [0.5, 0.5, 0.5])],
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::NearestNeighbour;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn parse_err(text: &str) -> String {
        ShapeTable::parse(text, Path::new("t.tsv")).unwrap_err().to_string()
    }

    const CHAIR: &str = "chair\tchair\t0.5\t0.5\t0.9\t0.1\t0.1\t0.1\t-\t#000000\t1\n";

    #[test]
    fn the_loader_rejects_a_bad_row_naming_its_line() {
        let cases = [
            ("# c\nchair\tchair\t0.5\t0.5\t0.9\t-\t#000000\n", "t.tsv:2:", "expected 11"),
            ("chair\tchair\t0.5\t-1\t0.9\t0.1\t0.1\t0.1\t-\t#000000\t1\n", "t.tsv:1:", "impossible size"),
            ("chair\tchair\t0.5\t0.5\t0.9\t0.1\t0.7\t0.1\t-\t#000000\t1\n", "t.tsv:1:", "spread 0.7"),
            ("chair\tchair\t0.5\t0.5\t0.9\t0.1\t0.1\t0.1\t-\t#000000\t0\n", "t.tsv:1:", "weight 0"),
            ("picture\tpanel\t0.5\t0.03\t0.9\t0.1\t0.1\t0.3\t2.0\t#000000\t1\n", "t.tsv:1:", "wall height"),
            ("wall\twall\t1\t0.1\t2.6\t0.1\t0\t0\t-\t#000000\t1\n", "t.tsv:1:", "room surface"),
            // a second template that is a container where the first is not
            (&format!("{CHAIR}chair\tbox\t0.5\t0.5\t0.9\t0.1\t0.1\t0.1\t-\t#000000\t1\n"), "t.tsv:2:", "disagrees"),
            (
                &format!("{CHAIR}table\ttable\t1\t1\t0.7\t0.1\t0.1\t0.1\t-\t#000000\t1\n{CHAIR}"),
                "t.tsv:3:",
                "consecutive",
            ),
            ("unicorn\tbox\t1\t1\t1\t0.1\t0.1\t0.1\t-\t#000000\t1\n", "t.tsv:1:", "unicorn"),
        ];
        for (text, at, what) in cases {
            let e = parse_err(text);
            assert!(e.starts_with(at) && e.contains(what), "{text:?}: {e}");
        }
        let t = ShapeTable::parse(
            &format!("{CHAIR}chair\tstool\t0.4\t0.4\t0.7\t0.1\t0.1\t0.1\t-\t#000000\t2\n"),
            Path::new("t"),
        );
        // stool is rotationally symmetric, chair is not: refused as well
        assert!(t.unwrap_err().to_string().contains("disagrees"));
    }

    #[test]
    fn every_class_has_a_template_and_the_common_ones_several() {
        let t = shape_table();
        let stats = crate::SceneStatistics::embedded();
        let mut by_count: Vec<_> =
            stats.classes.iter().filter(|c| !t.get(&c.label).unwrap().shape.is_structural()).collect();
        by_count.sort_by_key(|c| std::cmp::Reverse(c.n_objects));
        for (rank, c) in by_count.iter().enumerate() {
            let n = t.get(&c.label).unwrap().templates.len();
            assert!(n >= 1);
            // The 40 most frequent non-structural classes of real 3DSSG: 2–4 templates each.
            if rank < 40 {
                assert!((2..=4).contains(&n), "{} (rank {}) has {n} templates", c.label, rank + 1);
            }
        }
        for r in t.rows() {
            assert_eq!((r.shape, r.size, r.wall_z, r.color), {
                let p = &r.templates[0];
                (p.shape, p.size, p.wall_z, p.color)
            });
        }
    }

    #[test]
    fn instances_follow_their_templates() {
        let row = shape_table().get("chair").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 6000;
        let mut counts = vec![0usize; row.templates.len()];
        for _ in 0..n {
            let inst = row.sample_instance(&mut rng);
            let k = row
                .templates
                .iter()
                .position(|t| {
                    t.color == inst.color
                        && (0..3).all(|a| inst.size[a] >= t.size[a] / (t.spread[a] * SIZE_Z_CLAMP).exp() - 1e-12)
                        && (0..3).all(|a| inst.size[a] <= t.max_size()[a] + 1e-12)
                })
                .expect("an instance comes from one of its class's templates, within the clamp");
            counts[k] += 1;
        }
        let total: f64 = row.templates.iter().map(|t| t.weight).sum();
        for (t, &c) in row.templates.iter().zip(&counts) {
            // 4.5 binomial standard deviations: a fair draw fails this once in ~10^5 runs.
            let p = t.weight / total;
            let sd = (n as f64 * p * (1.0 - p)).sqrt();
            assert!((c as f64 - n as f64 * p).abs() < 4.5 * sd, "{counts:?}");
        }
    }

    /// Two-class 1-NN error on size alone (sorted ln extents, as the box-size baseline) between
    /// `a` and `b`: both trained and tested on `n` fresh instances each.
    fn size_only_confusion(a: &str, b: &str, n: usize, seed: u64) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |label: &str, class: usize| -> Vec<([f64; 3], usize)> {
            let row = shape_table().get(label).unwrap();
            (0..n)
                .map(|_| {
                    let mut x = row.sample_instance(&mut rng).size.map(f64::ln);
                    x.sort_by(f64::total_cmp);
                    (x, class)
                })
                .collect()
        };
        let mut train = draw(a, 0);
        train.extend(draw(b, 1));
        let mut test = draw(a, 0);
        test.extend(draw(b, 1));
        let nn = NearestNeighbour::new(train);
        let wrong = test.iter().filter(|(x, c)| nn.ranked_classes(x)[0] != *c).count();
        wrong as f64 / test.len() as f64
    }

    /// Declared confusable pairs really overlap. For two equally frequent classes the 1-NN
    /// error R bounds the Bayes error R* (the error of the best possible size-only classifier):
    /// R ≤ 2R*(1 − R*) (Cover & Hart 1967), so R ≥ 0.2 means R* ≥ (1 − √0.6)/2 ≈ 11 %: at least
    /// one instance in nine cannot be told from its neighbour class by its size at all.
    /// (Identical distributions give R = 50 %; separable ones R → 0.)
    #[test]
    fn confusable_pairs_overlap_in_size() {
        let mut worst = (1.0, "", "");
        for (i, &(a, b)) in CONFUSABLE_PAIRS.iter().enumerate() {
            let r = size_only_confusion(a, b, 1500, 100 + i as u64);
            eprintln!("size-only 1-NN error {a} / {b}: {:.1} %", 100.0 * r);
            if r < worst.0 {
                worst = (r, a, b);
            }
        }
        assert!(worst.0 >= 0.2, "{} / {}: 1-NN error {:.3} < 0.2", worst.1, worst.2, worst.0);
        // The measure can fail: two classes of different sizes are told apart.
        assert!(size_only_confusion("pillow", "wardrobe", 300, 1) < 0.01);
    }
}
