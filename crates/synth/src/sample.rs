//! Points on the visible surfaces: area-proportional sampling of every part, removal of points
//! hidden inside other parts (surfaces that touch: the floor under a cabinet, the back of a
//! picture, the bottom of a box on a table), sensor noise, holes, shading and colour variation.

use crate::scene::SynthObject;
use crate::shapes::Primitive;
use ksgn_pointcloud::ply::LabeledVertex;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Gaussian sensor noise (metres).
pub const NOISE_SIGMA: f64 = 0.003;
/// Every object gets at least this many points (sparse, but present, as in real scans).
pub const MIN_POINTS: usize = 12;

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Point and outward normal on a part (for room surfaces only the face along `inner`).
fn surface_point(rng: &mut ChaCha8Rng, p: &Primitive, inner: Option<[f64; 3]>) -> ([f64; 3], [f64; 3]) {
    match *p {
        Primitive::Cuboid { min, max } => {
            let e = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
            let (axis, positive) = if let Some(n) = inner {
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
                q[k] = min[k] + rng.gen::<f64>() * e[k];
            }
            q[axis] = if positive { max[axis] } else { min[axis] };
            let mut n = [0.0; 3];
            n[axis] = if positive { 1.0 } else { -1.0 };
            (q, n)
        }
        Primitive::Cylinder { c, r, z } => {
            let side = std::f64::consts::PI * (r[0] + r[1]) * (z[1] - z[0]);
            let cap = std::f64::consts::PI * r[0] * r[1];
            let t = rng.gen::<f64>() * (side + 2.0 * cap);
            if t < side {
                let a = rng.gen::<f64>() * std::f64::consts::TAU;
                let (s, co) = a.sin_cos();
                let n = [co / r[0], s / r[1], 0.0];
                let l = (n[0] * n[0] + n[1] * n[1]).sqrt();
                ([c[0] + r[0] * co, c[1] + r[1] * s, rng.gen_range(z[0]..=z[1])], [n[0] / l, n[1] / l, 0.0])
            } else {
                let top = t < side + cap;
                let a = rng.gen::<f64>() * std::f64::consts::TAU;
                let rr = rng.gen::<f64>().sqrt();
                (
                    [c[0] + rr * r[0] * a.cos(), c[1] + rr * r[1] * a.sin(), if top { z[1] } else { z[0] }],
                    [0.0, 0.0, if top { 1.0 } else { -1.0 }],
                )
            }
        }
        Primitive::Ellipsoid { c, r } => {
            let mut u = [gauss(rng), gauss(rng), gauss(rng)];
            let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt().max(1e-9);
            u = u.map(|v| v / l);
            let mut n = [u[0] / r[0], u[1] / r[1], u[2] / r[2]];
            let nl = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n = n.map(|v| v / nl);
            ([c[0] + r[0] * u[0], c[1] + r[1] * u[1], c[2] + r[2] * u[2]], n)
        }
    }
}

fn part_area(p: &Primitive, inner: Option<[f64; 3]>) -> f64 {
    match (p, inner) {
        (Primitive::Cuboid { min, max }, Some(n)) => {
            let a = (0..3).find(|&k| n[k] != 0.0).unwrap_or(2);
            let e = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
            e.iter().enumerate().filter(|&(k, _)| k != a).map(|(_, v)| v).product()
        }
        _ => p.area(),
    }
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
    let light = [0.3f64, -0.4, 0.87];
    let mut out = Vec::with_capacity(target + target / 8);
    for o in objects {
        // Objects whose boxes come near this one: the only ones that can hide its points.
        let near: Vec<&SynthObject> = objects
            .iter()
            .filter(|b| b.id != o.id && !o.containers.contains(&b.id))
            .filter(|b| (0..3).all(|k| b.min[k] <= o.max[k] + 0.01 && o.min[k] <= b.max[k] + 0.01))
            .collect();
        let scale = o.size.iter().cloned().fold(0.0, f64::max);
        let n_holes = if o.shape.is_structural() { rng.gen_range(2..6) } else { rng.gen_range(0..3) };
        let holes: Vec<([f64; 3], f64)> = (0..n_holes)
            .map(|_| {
                let part = &o.parts[rng.gen_range(0..o.parts.len())];
                let (c, _) = surface_point(rng, part, o.inner_normal);
                let r =
                    if o.shape.is_structural() { rng.gen_range(0.1..0.5) } else { rng.gen_range(0.05..0.2) * scale };
                (c, r)
            })
            .collect();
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
                    let shade = 0.65 + 0.35 * (nrm[0] * light[0] + nrm[1] * light[1] + nrm[2] * light[2]).max(0.0);
                    let color = o.color.map(|c| (c as f64 * shade + rng.gen_range(-6.0..6.0)).clamp(0.0, 255.0) as u8);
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
