//! A simulated handheld RGB-D scan of a room: the observation model of the default generator.
//!
//! **Trajectory.** The operator walks once around a loop centred in the room (an ellipse with
//! radii 0.3 × the room's width and depth, at least [`WALL_CLEARANCE`] from the walls, random
//! start and direction, ±5 cm jitter), holding the camera at 1.2–1.7 m ([`EYE_HEIGHT`], varying
//! along the walk) and looking around: the view turns up to ±135° from the outward direction
//! (so walls, furniture along them and, at times, the middle of the room come into view) and
//! pitches between −40° and +11°. [`FRAMES`] frames; a frame whose camera would be inside an
//! object is skipped (nobody stands in a wardrobe).
//!
//! **Camera.** A pinhole depth camera of [`DEPTH_WIDTH`] × [`DEPTH_HEIGHT`] px with focal length
//! [`FOCAL_PX`] (horizontal field of view 64.6°, vertical 51.8°). 224 × 172 is the depth
//! resolution of the pmd time-of-flight camera of Tango phones such as the Lenovo Phab 2 Pro with
//! which 3RScan was recorded (Wald et al., ICCV 2019; not checked against 3RScan's own sequence
//! files, which are not available here); the focal length is this model's choice for a typical
//! ~65° ToF field of view. For speed every frame casts rays
//! through a jittered subset of its pixels ([`RAYS_PER_VERTEX`] × `target_vertices` rays per
//! scan in all). A pixel's point is the **nearest hit** of its ray against every part of every
//! object and the room's shell (walls, floor, ceiling, whether annotated or not), so surfaces
//! hidden by other objects or walls, undersides resting on a support and backs against a wall are
//! never measured.
//!
//! **Depth measurement.** Valid depth only in [`RANGE`] (0.4–4 m). Axial noise along the optical
//! axis σ_z(z, θ) = 0.0012 + 0.0019 (z − 0.4)² + 0.0001/√z · θ² / (π/2 − θ)² m and lateral noise
//! σ_L(θ) = 0.8 + 0.035 θ / (π/2 − θ) px (× z / f in metres), z the depth and θ the angle of
//! incidence: the Kinect noise model of Nguyen, Izadi & Lovell, "Modeling Kinect sensor noise for
//! improved 3D reconstruction and tracking", 3DIMPVT 2012 (eqs. for σ_z and σ_L). Beyond
//! [`DROPOUT_ANGLE`] the return gets weak: a pixel is dropped with a probability rising linearly
//! from 0 at 60° to 1 at 85° (Nguyen et al. report the noise diverging past ~70°), and
//! [`PIXEL_DROPOUT`] of all pixels are invalid at random. Holes: every object has a few
//! spherical patches (0–2 on objects, 2–5 on room surfaces) that return nothing, as dark,
//! shiny or transparent surfaces do ([`crate::sample::holes`]).
//!
//! **Fusion.** The measurements of all frames are merged like a reconstructed mesh: a voxel grid
//! of edge v keeps one vertex per (object, occupied voxel), the inverse-variance (1/σ_z²)
//! weighted mean of its measurements, so a surface seen often and near is smooth and one seen once
//! from afar stays noisy. v is chosen per scan so that the cloud has about `target_vertices`
//! vertices (3RScan v2 meshes have ~80k): three passes, each v ← v √(n / target); 2.4–4.4 cm on
//! the first eight scans of the default preset. Each vertex keeps the first frame that measured
//! it (the online sweep). Objects with fewer than [`MIN_ANNOTATED_VERTICES`] vertices are not
//! annotated (see [`crate::add_points`]).

use crate::sample::{gauss, holes, label_ids, shade};
use crate::scene::SynthObject;
use crate::shapes::{dot, normalized};
use ksgn_pointcloud::ply::LabeledVertex;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Frames of the walk.
pub const FRAMES: usize = 90;
/// Depth image width and height (pixels) and focal length (pixels).
pub const DEPTH_WIDTH: usize = 224;
pub const DEPTH_HEIGHT: usize = 172;
pub const FOCAL_PX: f64 = 177.0;
/// Rays cast per scan, per requested vertex.
pub const RAYS_PER_VERTEX: f64 = 5.0;
/// Valid depth range (metres along the optical axis).
pub const RANGE: [f64; 2] = [0.4, 4.0];
/// Camera height range of the walk (metres).
pub const EYE_HEIGHT: [f64; 2] = [1.2, 1.7];
/// Least distance of the walk from the walls (metres).
pub const WALL_CLEARANCE: f64 = 0.5;
/// Incidence angles (degrees) where dropout starts and where nothing returns.
pub const DROPOUT_ANGLE: [f64; 2] = [60.0, 85.0];
/// Fraction of invalid pixels.
pub const PIXEL_DROPOUT: f64 = 0.02;
/// Least vertices of an annotated instance: the minimum segment size of the ScanNet mesh
/// segmenter (`segMinVerts` = 20) that made 3RScan's `mesh.refined.0.010000.segs.v2.json`
/// (kThresh = 0.01 in its name), from whose segments the instances were annotated.
pub const MIN_ANNOTATED_VERTICES: usize = 20;

/// Axial (depth) noise σ_z in metres at depth `z` and incidence `theta` (radians), Nguyen et al. 2012.
pub fn axial_sigma(z: f64, theta: f64) -> f64 {
    let t = theta.min(1.5);
    0.0012 + 0.0019 * (z - 0.4).powi(2) + 0.0001 / z.sqrt() * t * t / (std::f64::consts::FRAC_PI_2 - t).powi(2)
}

/// Lateral noise σ_L in pixels at incidence `theta` (radians), Nguyen et al. 2012.
pub fn lateral_sigma_px(theta: f64) -> f64 {
    let t = theta.min(1.5);
    0.8 + 0.035 * t / (std::f64::consts::FRAC_PI_2 - t)
}

/// One camera pose: eye position, heading (radians about z, 0 = +x) and pitch (radians, up > 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub eye: [f64; 3],
    pub yaw: f64,
    pub pitch: f64,
}

impl Pose {
    /// Forward, right and up unit vectors.
    fn axes(&self) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let f = [cp * cy, cp * sy, sp];
        let r = [sy, -cy, 0.0];
        let u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
        (f, r, u)
    }
}

/// The walk of one scan (module doc); frames with the eye inside an object are left out.
pub fn trajectory(rng: &mut ChaCha8Rng, room: [f64; 3], objects: &[SynthObject]) -> Vec<Pose> {
    use std::f64::consts::TAU;
    let [w, d, _] = room;
    let (a, b) = ((0.3 * w).min(0.5 * w - WALL_CLEARANCE).max(0.0), (0.3 * d).min(0.5 * d - WALL_CLEARANCE).max(0.0));
    let (phi0, dir) = (rng.gen_range(0.0..TAU), if rng.gen::<bool>() { 1.0 } else { -1.0 });
    let (ph, ps, pp) = (rng.gen_range(0.0..TAU), rng.gen_range(0.0..TAU), rng.gen_range(0.0..TAU));
    let mid = 0.5 * (EYE_HEIGHT[0] + EYE_HEIGHT[1]);
    let amp = 0.5 * (EYE_HEIGHT[1] - EYE_HEIGHT[0]);
    let mut poses = Vec::with_capacity(FRAMES);
    for t in 0..FRAMES {
        let s = t as f64 / FRAMES as f64;
        let phi = phi0 + dir * TAU * s;
        let eye = [
            (0.5 * w + a * phi.cos() + 0.05 * gauss(rng)).clamp(0.1, w - 0.1),
            (0.5 * d + b * phi.sin() + 0.05 * gauss(rng)).clamp(0.1, d - 0.1),
            mid + amp * (TAU * 2.0 * s + ph).sin(),
        ];
        let yaw = phi + 2.36 * (TAU * 3.0 * s + ps).sin() + 0.1 * gauss(rng);
        let pitch = -0.26 + 0.45 * (TAU * 2.3 * s + pp).sin();
        if objects.iter().any(|o| o.parts.iter().any(|p| p.contains(eye, 0.1))) {
            continue;
        }
        poses.push(Pose { eye, yaw, pitch });
    }
    poses
}

/// One depth measurement: noisy point, true surface normal, object index, frame, σ_z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub object: usize,
    pub frame: u16,
    pub sigma: f64,
}

/// What rays are cast against: the objects (with the bounds of their parts) and the room shell.
pub struct RayScene<'a> {
    objects: &'a [SynthObject],
    bounds: Vec<([f64; 3], [f64; 3])>,
    room: [f64; 3],
    holes: Vec<Vec<([f64; 3], f64)>>,
}

impl<'a> RayScene<'a> {
    /// `holes` draws each object's hole patches from `rng` (none when `rng` is `None`).
    pub fn new(objects: &'a [SynthObject], room: [f64; 3], rng: Option<&mut ChaCha8Rng>) -> Self {
        let bounds = objects
            .iter()
            .map(|o| {
                o.parts
                    .iter()
                    .map(|p| p.bounds())
                    .fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(a, b), (pa, pb)| {
                        ([0, 1, 2].map(|k| a[k].min(pa[k])), [0, 1, 2].map(|k| b[k].max(pb[k])))
                    })
            })
            .collect();
        let holes = match rng {
            Some(rng) => objects.iter().map(|o| holes(rng, o)).collect(),
            None => vec![Vec::new(); objects.len()],
        };
        Self { objects, bounds, room, holes }
    }

    /// Nearest hit of the ray `o + t d` (`d` unit): `(t, normal, object index)`; `None` when the
    /// first surface is the unannotated room shell or nothing.
    pub fn cast(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, [f64; 3], usize)> {
        let inv = d.map(|v| if v.abs() > 1e-15 { 1.0 / v } else { f64::INFINITY.copysign(v) });
        // The room shell [0, w] × [0, d] × [0, h] (seen from inside): its exit bounds every hit.
        let mut shell = f64::INFINITY;
        for k in 0..3 {
            if d[k].abs() > 1e-15 {
                let t = (if d[k] > 0.0 { self.room[k] } else { 0.0 } - o[k]) * inv[k];
                if t > 0.0 {
                    shell = shell.min(t);
                }
            }
        }
        let mut best_t = shell + 1e-6;
        let mut best: Option<([f64; 3], usize)> = None;
        for (i, (lo, hi)) in self.bounds.iter().enumerate() {
            let (mut t0, mut t1) = (0.0f64, best_t);
            let mut miss = false;
            for k in 0..3 {
                let (a, b) = ((lo[k] - o[k]) * inv[k], (hi[k] - o[k]) * inv[k]);
                let (a, b) = if a.is_nan() || b.is_nan() {
                    if o[k] < lo[k] || o[k] > hi[k] {
                        miss = true;
                        break;
                    }
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else if a < b {
                    (a, b)
                } else {
                    (b, a)
                };
                t0 = t0.max(a);
                t1 = t1.min(b);
                if t0 > t1 {
                    miss = true;
                    break;
                }
            }
            if miss {
                continue;
            }
            for p in &self.objects[i].parts {
                if let Some((t, n)) = p.ray_hit(o, d) {
                    if t < best_t {
                        best_t = t;
                        best = Some((n, i));
                    }
                }
            }
        }
        best.map(|(n, i)| (best_t, n, i))
    }

    /// The measurements of one frame from `rays` jittered pixels (module doc).
    pub fn scan_frame(&self, rng: &mut ChaCha8Rng, pose: &Pose, frame: u16, rays: usize) -> Vec<Measurement> {
        let (f, r, u) = pose.axes();
        let (wpx, hpx) = (DEPTH_WIDTH as f64, DEPTH_HEIGHT as f64);
        let stride = (wpx * hpx / rays.max(1) as f64).sqrt().max(1.0);
        let (nx, ny) = ((wpx / stride).floor() as usize, (hpx / stride).floor() as usize);
        let (cx, cy) = (0.5 * wpx, 0.5 * hpx);
        let (lo, hi) = (DROPOUT_ANGLE[0].to_radians(), DROPOUT_ANGLE[1].to_radians());
        let mut out = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let px = (i as f64 + rng.gen::<f64>()) * stride;
                let py = (j as f64 + rng.gen::<f64>()) * stride;
                if rng.gen::<f64>() < PIXEL_DROPOUT {
                    continue;
                }
                let (a, b) = ((px - cx) / FOCAL_PX, (cy - py) / FOCAL_PX);
                let d = normalized([0, 1, 2].map(|k| f[k] + a * r[k] + b * u[k]));
                let Some((t, n, obj)) = self.cast(pose.eye, d) else { continue };
                let z = t * dot(d, f);
                if !(RANGE[0]..=RANGE[1]).contains(&z) {
                    continue;
                }
                let theta = (-dot(d, n)).clamp(-1.0, 1.0).acos();
                if theta >= hi || (theta > lo && rng.gen::<f64>() < (theta - lo) / (hi - lo)) {
                    continue;
                }
                let p = [0, 1, 2].map(|k| pose.eye[k] + t * d[k]);
                if self.holes[obj].iter().any(|(c, rad)| (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>() < rad * rad)
                {
                    continue;
                }
                let sigma = axial_sigma(z, theta);
                let lat = lateral_sigma_px(theta) * z / FOCAL_PX;
                // Depth error moves the point along its ray by δz / cos(ray, optical axis).
                let along = sigma * gauss(rng) / dot(d, f);
                let (gr, gu) = (lat * gauss(rng), lat * gauss(rng));
                let point = [0, 1, 2].map(|k| p[k] + along * d[k] + gr * r[k] + gu * u[k]);
                out.push(Measurement { point, normal: n, object: obj, frame, sigma });
            }
        }
        out
    }
}

/// Fused vertices of one scan, grouped by object in object order, with the first frame that
/// measured each.
pub struct Observation {
    pub vertices: Vec<LabeledVertex>,
    pub first_seen: Vec<u16>,
    /// Edge of the fusion voxels (metres).
    pub voxel: f64,
}

/// Scans `objects` in `room` from the walk and fuses about `target` vertices (module doc).
pub fn observe(rng: &mut ChaCha8Rng, objects: &[SynthObject], room: [f64; 3], target: usize) -> Observation {
    let poses = trajectory(rng, room, objects);
    observe_from(rng, objects, room, &poses, target)
}

/// [`observe`] from given poses.
pub fn observe_from(
    rng: &mut ChaCha8Rng,
    objects: &[SynthObject],
    room: [f64; 3],
    poses: &[Pose],
    target: usize,
) -> Observation {
    let scene = RayScene::new(objects, room, Some(rng));
    let rays = (RAYS_PER_VERTEX * target as f64 / poses.len().max(1) as f64).ceil() as usize;
    let mut m: Vec<Measurement> = Vec::new();
    for (t, pose) in poses.iter().enumerate() {
        m.extend(scene.scan_frame(rng, pose, t as u16, rays));
    }
    fuse(rng, objects, room, &m, target)
}

type VoxelKey = (u32, i32, i32, i32);

fn voxel_key(m: &Measurement, v: f64) -> VoxelKey {
    let q = m.point.map(|c| (c / v).floor() as i32);
    (m.object as u32, q[0], q[1], q[2])
}

fn count_voxels(m: &[Measurement], v: f64) -> usize {
    let mut keys: Vec<VoxelKey> = m.iter().map(|x| voxel_key(x, v)).collect();
    keys.sort_unstable();
    keys.dedup();
    keys.len()
}

/// Voxel fusion of the measurements to about `target` vertices (module doc).
pub fn fuse(
    rng: &mut ChaCha8Rng,
    objects: &[SynthObject],
    room: [f64; 3],
    m: &[Measurement],
    target: usize,
) -> Observation {
    if m.is_empty() {
        return Observation { vertices: Vec::new(), first_seen: Vec::new(), voxel: 0.0 };
    }
    // First guess: about 60 % of the room shell and the objects' surfaces seen.
    let [w, d, h] = room;
    let area =
        2.0 * (w * d + w * h + d * h) + 0.5 * objects.iter().flat_map(|o| &o.parts).map(|p| p.area()).sum::<f64>();
    let mut v = (0.6 * area / target.max(1) as f64).sqrt().clamp(0.005, 0.5);
    for _ in 0..2 {
        let n = count_voxels(m, v);
        v = (v * (n as f64 / target as f64).sqrt()).clamp(0.005, 0.5);
    }
    let mut order: Vec<(VoxelKey, usize)> = m.iter().enumerate().map(|(i, x)| (voxel_key(x, v), i)).collect();
    order.sort_unstable();
    let mut vertices = Vec::new();
    let mut first_seen = Vec::new();
    let mut g = 0;
    while g < order.len() {
        let key = order[g].0;
        let mut e = g;
        let (mut sw, mut p, mut n, mut first) = (0.0, [0.0; 3], [0.0; 3], u16::MAX);
        while e < order.len() && order[e].0 == key {
            let x = &m[order[e].1];
            let wgt = 1.0 / (x.sigma * x.sigma);
            sw += wgt;
            for k in 0..3 {
                p[k] += wgt * x.point[k];
                n[k] += x.normal[k];
            }
            first = first.min(x.frame);
            e += 1;
        }
        let o = &objects[key.0 as usize];
        let (gid, nyu, eig, rio) = label_ids(&o.label);
        vertices.push(LabeledVertex {
            // Rounded to 0.1 mm: far below the noise, and keeps ascii files compact.
            position: p.map(|c| ((c / sw * 1e4).round() / 1e4) as f32),
            color: shade(rng, o.color, normalized(n)),
            object_id: o.id as u16,
            global_id: gid,
            nyu40: nyu,
            eigen13: eig,
            rio27: rio,
        });
        first_seen.push(first);
        g = e;
    }
    Observation { vertices, first_seen, voxel: v }
}
