//! Complete surface sampling, the knowledge probe's observation (its twins must look the same
//! whatever their parent, so nothing may hide them): area-proportional sampling of every part,
//! removal of points hidden inside other parts (surfaces that touch: the floor under a cabinet,
//! the back of a picture, the bottom of a box on a table), Gaussian noise, holes, shading and
//! colour variation. The default generator observes its scans with [`crate::scanner`] instead.

use crate::scene::SynthObject;
use crate::shapes::{normalized, Primitive};
use ksgn_pointcloud::ply::LabeledVertex;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Gaussian sensor noise (metres).
pub const NOISE_SIGMA: f64 = 0.003;
/// Every object gets at least this many points (sparse, but present, as in real scans).
pub const MIN_POINTS: usize = 12;

pub(crate) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Point and outward normal on a part (for room surfaces only the face along `inner`), sampled
/// in the part's own frame and turned into the world.
pub(crate) fn surface_point(rng: &mut ChaCha8Rng, p: &Primitive, inner: Option<[f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let (q, n) = match *p {
        Primitive::Cuboid { h, .. } => {
            let e = h.map(|v| 2.0 * v);
            let (axis, positive) = if let Some(n) = inner {
                // Room surfaces are never turned: the inner normal is along a part axis.
                let a = (0..3).find(|&k| n[k] != 0.0).unwrap_or(2);
                (a, n[a] > 0.0)
            } else {
                let areas = [e[1] * e[2], e[0] * e[2], e[0] * e[1]];
                let t = rng.gen::<f64>() * (areas[0] + areas[1] + areas[2]);
                let a = if t < areas[0] {
                    0
                } else if t < areas[0] + areas[1] {
                    1
                } else {
                    2
                };
                (a, rng.gen::<bool>())
            };
            let mut q = [0.0; 3];
            for k in 0..3 {
                q[k] = -h[k] + rng.gen::<f64>() * e[k];
            }
            q[axis] = if positive { h[axis] } else { -h[axis] };
            let mut n = [0.0; 3];
            n[axis] = if positive { 1.0 } else { -1.0 };
            (q, n)
        }
        Primitive::Cylinder { r, z, .. } => {
            let hz = z[1] - z[0];
            let side = std::f64::consts::PI * (r[0] + r[1]) * hz;
            let cap = std::f64::consts::PI * r[0] * r[1];
            let t = rng.gen::<f64>() * (side + 2.0 * cap);
            if t < side {
                let a = rng.gen::<f64>() * std::f64::consts::TAU;
                let (s, co) = a.sin_cos();
                ([r[0] * co, r[1] * s, rng.gen_range(0.0..=hz)], normalized([co / r[0], s / r[1], 0.0]))
            } else {
                let top = t < side + cap;
                let a = rng.gen::<f64>() * std::f64::consts::TAU;
                let rr = rng.gen::<f64>().sqrt();
                (
                    [rr * r[0] * a.cos(), rr * r[1] * a.sin(), if top { hz } else { 0.0 }],
                    [0.0, 0.0, if top { 1.0 } else { -1.0 }],
                )
            }
        }
        Primitive::Ellipsoid { r, .. } => {
            let u = normalized([gauss(rng), gauss(rng), gauss(rng)]);
            ([r[0] * u[0], r[1] * u[1], r[2] * u[2]], normalized([u[0] / r[0], u[1] / r[1], u[2] / r[2]]))
        }
    };
    let o = p.local_to_world([0.0; 3]);
    let w = p.local_to_world(n);
    (p.local_to_world(q), [w[0] - o[0], w[1] - o[1], w[2] - o[2]])
}

fn part_area(p: &Primitive, inner: Option<[f64; 3]>) -> f64 {
    match (p, inner) {
        (Primitive::Cuboid { h, .. }, Some(n)) => {
            let a = (0..3).find(|&k| n[k] != 0.0).unwrap_or(2);
            (0..3).filter(|&k| k != a).map(|k| 2.0 * h[k]).product()
        }
        _ => p.area(),
    }
}

/// Hole patches of an object (spheres: centre on its surface, radius): 2–5 of 0.1–0.5 m on room
/// surfaces, 0–2 of 5–20 % of the object's largest size on objects.
pub(crate) fn holes(rng: &mut ChaCha8Rng, o: &SynthObject) -> Vec<([f64; 3], f64)> {
    let scale = o.size.iter().cloned().fold(0.0, f64::max);
    let n_holes = if o.shape.is_structural() { rng.gen_range(2..6) } else { rng.gen_range(0..3) };
    (0..n_holes)
        .map(|_| {
            let part = &o.parts[rng.gen_range(0..o.parts.len())];
            let (c, _) = surface_point(rng, part, o.inner_normal);
            let r = if o.shape.is_structural() { rng.gen_range(0.1..0.5) } else { rng.gen_range(0.05..0.2) * scale };
            (c, r)
        })
        .collect()
}

/// Vertex colour of an object's colour under a fixed light from the surface normal, with noise.
pub(crate) fn shade(rng: &mut ChaCha8Rng, color: [u8; 3], n: [f64; 3]) -> [u8; 3] {
    const LIGHT: [f64; 3] = [0.3, -0.4, 0.87];
    let s = 0.65 + 0.35 * (n[0] * LIGHT[0] + n[1] * LIGHT[1] + n[2] * LIGHT[2]).max(0.0);
    color.map(|c| (c as f64 * s + rng.gen_range(-6.0..6.0)).clamp(0.0, 255.0) as u8)
}

/// Labels of a 3RScan class from the mapping table: `(globalId, NYU40, Eigen13, RIO27)`.
pub fn label_ids(label: &str) -> (u16, u8, u8, u8) {
    ksgn_vocab::mapping_table()
        .by_label(label)
        .map_or((0, 0, 0, 0), |r| (r.global_id, r.nyu40_id, r.eigen13_id, r.rio27_id))
}

/// Samples about `target` vertices over all objects; vertices are grouped by object in object order.
pub fn sample_points(rng: &mut ChaCha8Rng, objects: &[SynthObject], target: usize) -> Vec<LabeledVertex> {
    let total: f64 = objects.iter().map(|o| o.parts.iter().map(|p| part_area(p, o.inner_normal)).sum::<f64>()).sum();
    // About a fifth of the sampled points are hidden or fall into holes.
    let density = target as f64 / (0.8 * total.max(1e-6));
    let mut out = Vec::with_capacity(target + target / 8);
    for o in objects {
        // Objects whose boxes come near this one: the only ones that can hide its points.
        let near: Vec<&SynthObject> = objects
            .iter()
            .filter(|b| b.id != o.id && !o.containers.contains(&b.id))
            .filter(|b| (0..3).all(|k| b.min[k] <= o.max[k] + 0.01 && o.min[k] <= b.max[k] + 0.01))
            .collect();
        let holes = holes(rng, o);
        let (gid, nyu, eig, rio) = label_ids(&o.label);
        let start = out.len();
        let mut boost = 1.0;
        for attempt in 0..4 {
            let filtered = attempt < 3;
            for (pi, part) in o.parts.iter().enumerate() {
                let expect = density * boost * part_area(part, o.inner_normal);
                let n = expect.floor() as usize + usize::from(rng.gen::<f64>() < expect.fract());
                for _ in 0..n {
                    let (p, nrm) = surface_point(rng, part, o.inner_normal);
                    if filtered {
                        if o.parts.iter().enumerate().any(|(j, q)| j != pi && q.contains(p, -0.002)) {
                            continue;
                        }
                        if near.iter().any(|b| b.parts.iter().any(|q| q.contains(p, 0.004))) {
                            continue;
                        }
                        if attempt == 0
                            && holes.iter().any(|(c, r)| (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>() < r * r)
                        {
                            continue;
                        }
                    }
                    let pos = [0, 1, 2].map(|k| p[k] + NOISE_SIGMA * gauss(rng));
                    let color = shade(rng, o.color, nrm);
                    out.push(LabeledVertex {
                        // Rounded to 0.1 mm: far below the noise, and keeps ascii files compact.
                        position: pos.map(|v| ((v * 1e4).round() / 1e4) as f32),
                        color,
                        object_id: o.id as u16,
                        global_id: gid,
                        nyu40: nyu,
                        eigen13: eig,
                        rio27: rio,
                    });
                }
            }
            if out.len() - start >= MIN_POINTS.min(if o.shape.is_structural() { 1 } else { MIN_POINTS }) {
                break;
            }
            // Too few visible points (a small or mostly hidden object): sample denser.
            boost *= 4.0;
        }
    }
    out
}
