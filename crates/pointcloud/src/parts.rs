//! The pieces a [`SceneSample`] is assembled from: one part per object, one per candidate edge,
//! and the candidate-edge test between two objects. [`crate::prep::SampleBuilder`] builds every
//! sample (training, one-shot and online prediction) from these functions.
//!
//! **Seeding.** Every random choice of an object part comes from a generator seeded by
//! `(seed, object id)`, every choice of an edge part from `(seed, subject id, object id)`, and the
//! points are drawn from lists in a canonical order ([`CanonicalCloud`]: by x, y, z, colour and
//! instance id). A part therefore depends only on the point *sets* involved: not on the other
//! objects of the scan, not on the order in which a file or scanner delivered the points. So a
//! cached part is bit-identical to a fresh one, an online sweep ends with exactly the sample of a
//! one-shot run, and a prediction on a dataset scan sees the very sample the model was evaluated
//! on.

use crate::config::{EdgeRule, PrepConfig};
use crate::geometry::{context_vector, edge_descriptor, Aabb, PointGrid};
use crate::PointCloud;
use ksgn_vocab::{SceneSample, CONTEXT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::borrow::Borrow;
use std::collections::BTreeMap;

fn position(cloud: &PointCloud, v: u32) -> [f32; 3] {
    cloud.positions[v as usize]
}

/// Canonical sort key of a vertex: coordinates in `f32::total_cmp` order (so the order is by x
/// first, which the union-box queries use), colour, instance id.
fn canonical_key(cloud: &PointCloud, v: u32) -> ([u32; 3], [u8; 3], u32) {
    let ordered = |f: f32| {
        let b = f.to_bits();
        if b >> 31 == 1 {
            !b
        } else {
            b | 0x8000_0000
        }
    };
    let p = position(cloud, v);
    (p.map(ordered), cloud.colors.as_ref().map_or([0; 3], |c| c[v as usize]), cloud.instances[v as usize])
}

/// Writes channels 3..6 (rgb in [−1, 1]) of point `j` of a `[_, k]` channel-major block.
fn write_rgb(cloud: &PointCloud, v: u32, out: &mut [f32], k: usize, j: usize) {
    let c = cloud.colors.as_ref().expect("rgb channels only with colours (checked by the caller)")[v as usize];
    for a in 0..3 {
        out[(3 + a) * k + j] = c[a] as f32 / 255.0 * 2.0 - 1.0;
    }
}

/// A scan's vertices in canonical order (see the module docs), for per-object vertex lists and
/// union-box queries that come out in that order without sorting again.
pub struct CanonicalCloud<'a> {
    pub cloud: &'a PointCloud,
    /// `[V]` vertex indices in canonical order (ties are identical vertices).
    order: Vec<u32>,
    /// `[V]` x of `order[k]`, ascending.
    xs: Vec<f32>,
}

impl<'a> CanonicalCloud<'a> {
    pub fn new(cloud: &'a PointCloud) -> CanonicalCloud<'a> {
        let mut keyed: Vec<_> = (0..cloud.len() as u32).map(|v| (canonical_key(cloud, v), v)).collect();
        keyed.sort_unstable_by_key(|&(k, _)| k);
        let order: Vec<u32> = keyed.into_iter().map(|(_, v)| v).collect();
        let xs = order.iter().map(|&v| position(cloud, v)[0]).collect();
        CanonicalCloud { cloud, order, xs }
    }

    /// The vertices of every instance id (0 included), each list in canonical order.
    pub fn groups(&self) -> BTreeMap<u32, Vec<u32>> {
        let mut groups: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for &v in &self.order {
            groups.entry(self.cloud.instances[v as usize]).or_default().push(v);
        }
        groups
    }

    /// Every vertex inside `b` (inclusive, as [`Aabb::contains`]), in canonical order.
    pub fn inside(&self, b: &Aabb) -> Vec<u32> {
        // IEEE comparisons against a fixed bound are monotone along the total order of `xs`.
        let lo = self.xs.partition_point(|&x| x < b.min[0]);
        let hi = self.xs.partition_point(|&x| x <= b.max[0]);
        self.order[lo..hi].iter().copied().filter(|&v| b.contains(position(self.cloud, v))).collect()
    }
}

/// SplitMix64 over `parts`: well-spread generator seeds for neighbouring ids.
pub(crate) fn mix_seed(parts: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &p in parts {
        let mut z = h ^ p.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h = z ^ (z >> 31);
    }
    h
}

/// Indices of `k` samples of `0..n`: without replacement when `n ≥ k`, else with replacement
/// (docs/reference-implementations.md §2.4).
fn sample_indices(rng: &mut ChaCha8Rng, n: usize, k: usize) -> Vec<usize> {
    if n >= k {
        rand::seq::index::sample(rng, n, k).into_vec()
    } else {
        (0..k).map(|_| rng.gen_range(0..n)).collect()
    }
}

/// Geometry of one object, from all of its vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectGeometry {
    pub id: u32,
    pub n_points: usize,
    pub centroid: [f32; 3],
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl ObjectGeometry {
    pub fn aabb(&self) -> Aabb {
        Aabb { min: self.min, max: self.max }
    }
}

/// The sample part of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPart {
    pub geometry: ObjectGeometry,
    /// `[C, P]` sampled points, centred on their mean and scaled to the unit sphere; rgb in [−1, 1].
    pub points: Vec<f32>,
    /// `[11]` context of the sampled raw points (docs/reference-implementations.md §2.5).
    pub context: [f32; CONTEXT_DIM],
}

/// The sample part of one directed candidate edge.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgePart {
    /// `[C + 1, Pu]` union cloud: xyz zero-mean (not scaled), rgb, then the mask (1 subject,
    /// 2 object, 0 other).
    pub union_points: Vec<f32>,
    /// `[11]` context of the sampled raw union points.
    pub union_context: [f32; CONTEXT_DIM],
}

/// Object `id` made of `vertices` (non-empty, in canonical order: a list of
/// [`CanonicalCloud::groups`]): P points uniformly without replacement (with replacement only
/// below P), their context, then centred and scaled (docs/reference-implementations.md §2.4–2.5).
pub fn object_part(cloud: &PointCloud, id: u32, vertices: &[u32], cfg: &PrepConfig) -> ObjectPart {
    let n = vertices.len();
    let (mut sum, mut lo, mut hi) = ([0f64; 3], [f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for &v in vertices {
        let q = position(cloud, v);
        for k in 0..3 {
            sum[k] += q[k] as f64;
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let centroid = sum.map(|s| (s / n as f64) as f32);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[cfg.seed, 1, id as u64]));
    let p = cfg.points_per_object;
    let chosen: Vec<u32> = sample_indices(&mut rng, n, p).into_iter().map(|j| vertices[j]).collect();
    let context = context_vector(chosen.iter().map(|&v| position(cloud, v)));
    let mean = [context[0], context[1], context[2]];
    let radius = chosen
        .iter()
        .map(|&v| {
            let q = position(cloud, v);
            ((q[0] - mean[0]).powi(2) + (q[1] - mean[1]).powi(2) + (q[2] - mean[2]).powi(2)).sqrt()
        })
        .fold(0f32, f32::max);
    let scale = if radius > 0.0 { 1.0 / radius } else { 1.0 };
    let mut points = vec![0f32; cfg.channels() * p];
    for (j, &v) in chosen.iter().enumerate() {
        let q = position(cloud, v);
        for k in 0..3 {
            points[k * p + j] = (q[k] - mean[k]) * scale;
        }
        if cfg.use_rgb {
            write_rgb(cloud, v, &mut points, p, j);
        }
    }
    ObjectPart { geometry: ObjectGeometry { id, n_points: n, centroid, min: lo, max: hi }, points, context }
}

/// Edge (s, o): `inside` must hold every scan vertex inside [`Aabb::union`] of the two objects'
/// boxes (inclusive, no padding, as the reference's [M]) in canonical order
/// ([`CanonicalCloud::inside`]); Pu of them are drawn with replacement
/// (docs/reference-implementations.md §2.7). `inside` always holds the objects' own vertices, so it
/// is never empty.
pub fn edge_part(
    cloud: &PointCloud,
    s: &ObjectGeometry,
    o: &ObjectGeometry,
    inside: &[u32],
    cfg: &PrepConfig,
) -> EdgePart {
    let mask = |v: u32| match cloud.instances[v as usize] {
        id if id == s.id => 1u8,
        id if id == o.id => 2,
        _ => 0,
    };
    let pu = cfg.points_per_union;
    let c = cfg.channels();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[cfg.seed, 2, s.id as u64, o.id as u64]));
    let chosen: Vec<(u32, u8)> = (0..pu)
        .map(|_| {
            let v = inside[rng.gen_range(0..inside.len())];
            (v, mask(v))
        })
        .collect();
    let union_context = context_vector(chosen.iter().map(|&(v, _)| position(cloud, v)));
    let mut union_points = vec![0f32; (c + 1) * pu];
    for (j, &(v, m)) in chosen.iter().enumerate() {
        let q = position(cloud, v);
        for k in 0..3 {
            union_points[k * pu + j] = q[k] - union_context[k];
        }
        if cfg.use_rgb {
            write_rgb(cloud, v, &mut union_points, pu, j);
        }
        union_points[c * pu + j] = m as f32;
    }
    EdgePart { union_points, union_context }
}

/// The candidate-edge test between objects of one scan, with each object's neighbour grid built
/// once, when first needed.
pub struct PairTest<'a> {
    rule: EdgeRule,
    cloud: &'a PointCloud,
    /// Per object: its box and vertices.
    objects: Vec<(Aabb, &'a [u32])>,
    grids: Vec<Option<PointGrid>>,
    points: Vec<Option<Vec<[f32; 3]>>>,
}

impl<'a> PairTest<'a> {
    pub fn new(rule: EdgeRule, cloud: &'a PointCloud, objects: Vec<(Aabb, &'a [u32])>) -> PairTest<'a> {
        let n = objects.len();
        PairTest { rule, cloud, objects, grids: (0..n).map(|_| None).collect(), points: (0..n).map(|_| None).collect() }
    }

    /// Whether objects `a` and `b` (indices into the list given to [`PairTest::new`]) are a
    /// candidate pair: closest points within `max_m` (the paper) or grown boxes overlapping (3DSSG).
    pub fn is_candidate(&mut self, a: usize, b: usize) -> bool {
        let (ba, bb) = (self.objects[a].0, self.objects[b].0);
        match self.rule {
            EdgeRule::BBoxOverlap { margin_m } => ba.grown_overlap(&bb, margin_m),
            EdgeRule::Distance { max_m } => {
                // The largest per-axis gap is a lower bound of the point distance.
                if ba.gap(&bb) >= max_m {
                    return false;
                }
                let (small, big) = if self.objects[a].1.len() <= self.objects[b].1.len() { (a, b) } else { (b, a) };
                let (cloud, objects) = (self.cloud, &self.objects);
                let grid = self.grids[big]
                    .get_or_insert_with(|| PointGrid::new(objects[big].1.iter().map(|&v| position(cloud, v)), max_m));
                let q = self.points[small]
                    .get_or_insert_with(|| objects[small].1.iter().map(|&v| position(cloud, v)).collect());
                grid.any_closer_than_cell(q)
            }
        }
    }
}

/// Assembles a sample from its parts: `objects` in node order, `edges[k]` = (subject node, object
/// node) with part `edge_parts[k]`; `predicate_targets` is `[E, n_predicates]`.
#[allow(clippy::too_many_arguments)]
pub fn assemble(
    scan_id: &str,
    cfg: &PrepConfig,
    objects: &[impl Borrow<ObjectPart>],
    edges: Vec<[u32; 2]>,
    edge_parts: &[impl Borrow<EdgePart>],
    object_labels: Vec<i64>,
    predicate_targets: Vec<f32>,
    n_predicates: usize,
    gt_triplets: Vec<[u32; 3]>,
) -> Result<SceneSample, String> {
    let context = |a: u32| &objects[a as usize].borrow().context;
    let sample = SceneSample {
        scan_id: scan_id.to_string(),
        object_ids: objects.iter().map(|p| p.borrow().geometry.id).collect(),
        channels: cfg.channels(),
        points_per_object: cfg.points_per_object,
        points_per_union: cfg.points_per_union,
        object_points: objects.iter().flat_map(|p| p.borrow().points.iter().copied()).collect(),
        object_context: objects.iter().flat_map(|p| p.borrow().context).collect(),
        union_points: edge_parts.iter().flat_map(|e| e.borrow().union_points.iter().copied()).collect(),
        union_context: edge_parts.iter().flat_map(|e| e.borrow().union_context).collect(),
        edge_descriptor: edges.iter().flat_map(|&[s, o]| edge_descriptor(context(s), context(o))).collect(),
        edges,
        object_labels,
        predicate_targets,
        n_predicates,
        gt_triplets,
    };
    sample.check_shapes()?;
    Ok(sample)
}
