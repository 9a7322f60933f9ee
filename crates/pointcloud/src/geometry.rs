//! Geometry of objects: the 11-d context vector, the SGFN edge descriptor, axis-aligned boxes and
//! the two candidate-edge rules (docs/reference-implementations.md §2.5, §2.6, §2.2; and the
//! paper's distance rule).

use ksgn_vocab::CONTEXT_DIM;
use std::collections::HashMap;

/// The 11-d context vector of a point set (docs/reference-implementations.md §2.5), computed in f64
/// and returned as f32: `[mean x y z, std x y z (unbiased, N − 1), size x y z (max − min), volume =
/// size x·y·z, length = max size]` → indices 0–2, 3–5, 6–8, 9, 10. A single point has std 0.
pub fn context_vector(points: impl Iterator<Item = [f32; 3]> + Clone) -> [f32; CONTEXT_DIM] {
    let mut n = 0usize;
    let mut sum = [0f64; 3];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points.clone() {
        n += 1;
        for a in 0..3 {
            let v = p[a] as f64;
            sum[a] += v;
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v);
        }
    }
    let mut d = [0f32; CONTEXT_DIM];
    if n == 0 {
        return d;
    }
    let mean = sum.map(|s| s / n as f64);
    let mut ss = [0f64; 3];
    for p in points {
        for a in 0..3 {
            let dv = p[a] as f64 - mean[a];
            ss[a] += dv * dv;
        }
    }
    let size = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    for a in 0..3 {
        d[a] = mean[a] as f32;
        d[3 + a] = if n > 1 { (ss[a] / (n - 1) as f64).sqrt() as f32 } else { 0.0 };
        d[6 + a] = size[a] as f32;
    }
    d[9] = (size[0] * size[1] * size[2]) as f32;
    d[10] = size[0].max(size[1]).max(size[2]) as f32;
    d
}

/// Floor applied to sizes, volume and length before the log ratios of [`edge_descriptor`]:
/// a flat or single-point object (zero extent) would otherwise give ±inf / NaN
/// (docs/reference-implementations.md §2.6).
pub const LOG_FLOOR: f32 = 1e-6;

/// SGFN edge descriptor for the edge subject → object, **subject − object** convention
/// (docs/reference-implementations.md §2.6, [C] and [SGF]): `[ds[0:3] − do[0:3], ds[3:6] − do[3:6],
/// ln(ds[6:9] / do[6:9]), ln(ds[9] / do[9]), ln(ds[10] / do[10])]`, sizes floored at [`LOG_FLOOR`].
pub fn edge_descriptor(subject: &[f32], object: &[f32]) -> [f32; CONTEXT_DIM] {
    let mut e = [0f32; CONTEXT_DIM];
    for k in 0..6 {
        e[k] = subject[k] - object[k];
    }
    for k in 6..CONTEXT_DIM {
        e[k] = (subject[k].max(LOG_FLOOR) / object[k].max(LOG_FLOOR)).ln();
    }
    e
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    pub fn of(points: impl Iterator<Item = [f32; 3]>) -> Aabb {
        let mut b = Aabb { min: [f32::INFINITY; 3], max: [f32::NEG_INFINITY; 3] };
        for p in points {
            for a in 0..3 {
                b.min[a] = b.min[a].min(p[a]);
                b.max[a] = b.max[a].max(p[a]);
            }
        }
        b
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: [0, 1, 2].map(|a| self.min[a].min(o.min[a])), max: [0, 1, 2].map(|a| self.max[a].max(o.max[a])) }
    }

    /// Inclusive containment (an object's own extreme points are inside its box).
    #[inline]
    pub fn contains(&self, p: [f32; 3]) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] && p[a] <= self.max[a])
    }

    /// Largest per-axis gap between two boxes (≤ 0 when they overlap on every axis).
    pub fn gap(&self, o: &Aabb) -> f32 {
        (0..3).map(|a| (o.min[a] - self.max[a]).max(self.min[a] - o.max[a])).fold(f32::NEG_INFINITY, f32::max)
    }

    /// 3DSSG neighbour test (docs/reference-implementations.md §2.2): both boxes grown by `margin`
    /// on every side overlap on all axes, i.e. every per-axis gap between the raw boxes is at most
    /// 2·margin.
    pub fn grown_overlap(&self, o: &Aabb, margin: f32) -> bool {
        self.gap(o) <= 2.0 * margin
    }
}

/// Points of one object bucketed on a grid of cell size `cell`, for the minimum-distance test.
pub struct PointGrid {
    cell: f32,
    cells: HashMap<[i32; 3], Vec<[f32; 3]>>,
}

impl PointGrid {
    pub fn new(points: impl Iterator<Item = [f32; 3]>, cell: f32) -> PointGrid {
        let mut cells: HashMap<[i32; 3], Vec<[f32; 3]>> = HashMap::new();
        for p in points {
            cells.entry(Self::key(p, cell)).or_default().push(p);
        }
        PointGrid { cell, cells }
    }

    fn key(p: [f32; 3], cell: f32) -> [i32; 3] {
        p.map(|c| (c / cell).floor() as i32)
    }

    /// True iff some point of `points` lies closer than the grid's cell size to a point of the grid.
    /// Only the 27 cells around each query can hold such a point, so this is exact.
    pub fn any_closer_than_cell(&self, points: &[[f32; 3]]) -> bool {
        let r2 = self.cell * self.cell;
        for &q in points {
            let k = Self::key(q, self.cell);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(ps) = self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                            for p in ps {
                                let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                                if d2 < r2 {
                                    return true;
                                }
                            }
                        }
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed: the 4 points (0,0,0), (2,0,0), (0,1,0), (0,0,4).
    #[test]
    fn context_vector_hand_computed() {
        let pts = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 4.0f32]];
        let d = context_vector(pts.iter().copied());
        // mean = (0.5, 0.25, 1.0)
        // x: deviations -0.5, 1.5, -0.5, -0.5 → ss = 0.25+2.25+0.25+0.25 = 3 → var = 1 → std 1
        // y: -0.25, -0.25, 0.75, -0.25 → ss = 0.75 → var 0.25 → std 0.5
        // z: -1, -1, -1, 3 → ss = 12 → var 4 → std 2
        // size (2, 1, 4), volume 8, length 4
        let want = [0.5, 0.25, 1.0, 1.0, 0.5, 2.0, 2.0, 1.0, 4.0, 8.0, 4.0];
        for k in 0..11 {
            assert!((d[k] - want[k]).abs() < 1e-6, "index {k}: {} vs {}", d[k], want[k]);
        }
        assert_eq!(context_vector([[1.0, 2.0, 3.0f32]].into_iter())[3..], [0.0; 8]);
    }

    #[test]
    fn edge_descriptor_is_subject_minus_object() {
        let s = [1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 2.0, 2.0, 2.0, 8.0, 2.0];
        let o = [0.0, 0.0, 0.0, 0.25, 0.5, 1.0, 1.0, 2.0, 4.0, 8.0, 4.0];
        let e = edge_descriptor(&s, &o);
        let want = [1.0, 2.0, 3.0, 0.25, 0.0, -0.5, 2f32.ln(), 0.0, 0.5f32.ln(), 0.0, 0.5f32.ln()];
        for k in 0..11 {
            assert!((e[k] - want[k]).abs() < 1e-6, "{k}");
        }
        let flat = [0.0; 11];
        assert!(edge_descriptor(&flat, &o).iter().all(|v| v.is_finite()));
    }

    #[test]
    fn boxes_and_grid() {
        let a = Aabb { min: [0.0; 3], max: [1.0; 3] };
        let b = Aabb { min: [1.9, 0.0, 0.0], max: [2.5, 1.0, 1.0] };
        assert!((a.gap(&b) - 0.9).abs() < 1e-6);
        assert!(a.grown_overlap(&b, 0.5));
        assert!(!a.grown_overlap(&b, 0.4));
        let g = PointGrid::new([[0.0, 0.0, 0.0f32], [1.0, 1.0, 1.0]].into_iter(), 0.5);
        assert!(g.any_closer_than_cell(&[[1.3, 1.2, 1.1]]));
        assert!(!g.any_closer_than_cell(&[[1.5, 1.0, 1.0], [-0.5, 0.0, 0.0]]));
    }
}
