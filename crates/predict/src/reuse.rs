//! The online mode's reuse of model encodings between frames ([`ksgn_model::EncodedForward`]).
//!
//! An object's PointNet encoding depends only on its sampled points, an edge's only on its union
//! points (the encoders work set by set). So each encoding is kept under the exact bits of the
//! points that made it, and a row whose points are bit-identical in the next frame takes it
//! instead of being encoded again: the part cache of the sample builder makes the points of an
//! unchanged object (and of an edge whose objects and nearby points are unchanged)
//! bit-identical. Keying on the points themselves, not on ids, means no stale encoding can be
//! used (no hash collision is possible: the key is the data). The rest of the model (the
//! projections of the encodings, message passing, the knowledge graph, the readout) runs every
//! frame on every row ([`EncodedForward`] says why). Only the latest frame's encodings are kept.

use ksgn_model::{EncodedForward, SceneInputs, SceneOutput};
use ksgn_vocab::SceneSample;
use std::collections::HashMap;
use tch::{Device, Kind, Tensor};

/// How many encodings of a frame came from the previous frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncodingReuse {
    pub objects_total: usize,
    pub objects_reused: usize,
    pub edges_total: usize,
    pub edges_reused: usize,
}

/// The encodings of the latest frame, by the bits of their input rows.
#[derive(Debug, Default)]
pub struct EncodingCache {
    objects: HashMap<Box<[u32]>, Box<[f32]>>,
    edges: HashMap<Box<[u32]>, Box<[f32]>>,
}

/// Seconds of one forward through the cache.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForwardSeconds {
    /// Hashing the rows, encoding those not in the cache, assembling all rows.
    pub encode_s: f64,
    /// The rest of the model: projections, message passing, knowledge graph, readout.
    pub rest_s: f64,
}

fn bits(row: &[f32]) -> Box<[u32]> {
    row.iter().map(|v| v.to_bits()).collect()
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).to_device(Device::Cpu).contiguous().view(-1))
        .expect("float tensor converts")
}

/// Rows `idx` of a row-major `[rows, width]` slice, as a `[idx.len(), shape..]` tensor.
fn rows_of(data: &[f32], width: usize, idx: &[usize], shape: &[i64], device: Device) -> Tensor {
    let v: Vec<f32> = idx.iter().flat_map(|&i| data[i * width..(i + 1) * width].iter().copied()).collect();
    let mut full = vec![idx.len() as i64];
    full.extend_from_slice(shape);
    Tensor::from_slice(&v).reshape(full.as_slice()).to_device(device)
}

/// One side (objects or edges): the rows' keys, their cached encodings, the rows to encode.
struct Lookup {
    keys: Vec<Box<[u32]>>,
    found: Vec<Option<Box<[f32]>>>,
    missing: Vec<usize>,
}

fn lookup(map: &HashMap<Box<[u32]>, Box<[f32]>>, keys: Vec<Box<[u32]>>) -> Lookup {
    let found: Vec<Option<Box<[f32]>>> = keys.iter().map(|k| map.get(k).cloned()).collect();
    let missing = (0..keys.len()).filter(|&i| found[i].is_none()).collect();
    Lookup { keys, found, missing }
}

/// The `[rows, width]` encodings of every row in `kind` on `device`, from the cached rows and
/// `fresh` (the encodings of rows `look.missing`, in order), and the map of exactly these rows.
fn assemble(look: Lookup, fresh: &Tensor, kind: Kind, device: Device) -> (Tensor, HashMap<Box<[u32]>, Box<[f32]>>) {
    let rows = look.keys.len();
    let width = fresh.size().get(1).copied().unwrap_or(0) as usize;
    let mut fresh = to_vec(fresh).chunks(width.max(1)).map(Box::<[f32]>::from).collect::<Vec<_>>().into_iter();
    let mut map = HashMap::with_capacity(rows);
    let mut flat = Vec::with_capacity(rows * width);
    for (key, found) in look.keys.into_iter().zip(look.found) {
        // `missing` lists the rows without a cached encoding in order, as `fresh` holds them.
        let row = found.or_else(|| fresh.next()).unwrap_or_default();
        flat.extend_from_slice(&row);
        map.insert(key, row);
    }
    let t = Tensor::from_slice(&flat).reshape([rows as i64, width as i64]).to_kind(kind).to_device(device);
    (t, map)
}

impl EncodingCache {
    /// The eval-mode output of `model` on `sample` (no gradients), encoding only the sets whose
    /// points the previous call did not see; the same as `forward_t` of the whole sample.
    pub fn forward(
        &mut self,
        model: &dyn EncodedForward,
        sample: &SceneSample,
        device: Device,
    ) -> (SceneOutput, EncodingReuse, ForwardSeconds) {
        let t0 = std::time::Instant::now();
        let (c, p, pu) = (sample.channels, sample.points_per_object, sample.points_per_union);
        let (op, up) = (c * p, (c + 1) * pu);
        let s = sample;
        let obj = lookup(&self.objects, s.object_points.chunks(op.max(1)).take(s.n_objects()).map(bits).collect());
        let edge = lookup(&self.edges, s.union_points.chunks(up.max(1)).take(s.n_edges()).map(bits).collect());
        let reuse = EncodingReuse {
            objects_total: obj.keys.len(),
            objects_reused: obj.keys.len() - obj.missing.len(),
            edges_total: edge.keys.len(),
            edges_reused: edge.keys.len() - edge.missing.len(),
        };
        let (ci, pi, pui) = (c as i64, p as i64, pu as i64);
        let (objects, edges) = tch::no_grad(|| {
            let fresh_objects = model.encode_objects(&rows_of(&s.object_points, op, &obj.missing, &[ci, pi], device));
            let fresh_edges = model.encode_edges(&rows_of(&s.union_points, up, &edge.missing, &[ci + 1, pui], device));
            let (objects, object_map) = assemble(obj, &fresh_objects, fresh_objects.kind(), device);
            let (edges, edge_map) = assemble(edge, &fresh_edges, fresh_edges.kind(), device);
            (self.objects, self.edges) = (object_map, edge_map);
            (objects, edges)
        });
        let t1 = std::time::Instant::now();
        let (n, e, d) = (s.n_objects() as i64, s.n_edges() as i64, ksgn_vocab::CONTEXT_DIM as i64);
        let f = |v: &[f32], rows: i64| Tensor::from_slice(v).reshape([rows, d]).to_device(device);
        let (object_context, union_context, edge_descriptor) =
            (f(&s.object_context, n), f(&s.union_context, e), f(&s.edge_descriptor, e));
        let (subj, objs): (Vec<i64>, Vec<i64>) = s.edges.iter().map(|[a, b]| (*a as i64, *b as i64)).unzip();
        let edge_index =
            Tensor::stack(&[Tensor::from_slice(&subj), Tensor::from_slice(&objs)], 0).reshape([2, e]).to_device(device);
        let inputs = SceneInputs {
            object_context: &object_context,
            union_context: &union_context,
            edge_descriptor: &edge_descriptor,
            edge_index: &edge_index,
        };
        let out = tch::no_grad(|| model.forward_encoded(&objects, &edges, inputs, false));
        let secs = ForwardSeconds { encode_s: (t1 - t0).as_secs_f64(), rest_s: t1.elapsed().as_secs_f64() };
        (out, reuse, secs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::infer::{predict_prepared, PredictConfig};
    use crate::online::OnlinePredictor;
    use crate::tests::{small_synth_scan, tiny_model, tiny_prep};
    use ksgn_model::{AtPrecision, ModelKind, Precision, SceneBatch};
    use ksgn_pointcloud::config::PrepConfig;
    use ksgn_pointcloud::prep::{GroundTruth, SampleBuilder};
    use ksgn_pointcloud::PointCloud;
    use ksgn_vocab::Setting;

    /// Frames that grow one object at a time (frame t: every point of the first t + 1 objects),
    /// so that objects, and edges whose union box the new object misses, stay unchanged.
    fn frames(objects: usize) -> (String, Vec<PointCloud>) {
        let scan = small_synth_scan(4, 5000, objects);
        let mut ids: Vec<u32> = scan.vertices.iter().map(|v| v.object_id as u32).filter(|&i| i != 0).collect();
        ids.sort_unstable();
        ids.dedup();
        let frames = (1..=ids.len())
            .map(|t| {
                let seen: Vec<_> = scan.vertices.iter().filter(|v| ids[..t].contains(&(v.object_id as u32))).collect();
                PointCloud::new(
                    seen.iter().map(|v| v.position).collect(),
                    None,
                    seen.iter().map(|v| v.object_id as u32).collect(),
                )
            })
            .collect();
        (scan.scan_id, frames)
    }

    /// Every frame's output through reused encodings is bit for bit the whole forward pass of
    /// the frame's sample (logits compared with `Tensor::equal`), for every model and at bf16
    /// too, while encodings of unchanged objects and edges are in fact reused. Bit-exact because
    /// each encoder works row by row: a reused row is the same bits the full pass would compute
    /// (the same GEMM on the same row), and everything after the encoders runs unchanged.
    #[test]
    fn reused_encodings_give_the_full_forward_bit_for_bit() {
        let (scan_id, frames) = frames(7);
        let prep = PrepConfig { setting: Setting::O27R7, ..tiny_prep() };
        for (kind, precision) in
            ModelKind::ALL.map(|k| (k, Precision::Fp32)).into_iter().chain([(ModelKind::Ksgn, Precision::Bf16)])
        {
            let (mut vs, model) = tiny_model(kind, Setting::O27R7);
            let model = AtPrecision::cast(&mut vs, model, precision);
            let encoded = model.encoded().expect("every model has the split");
            let mut builder = SampleBuilder::new(&prep.for_prediction()).unwrap().with_part_cache();
            let mut cache = EncodingCache::default();
            let mut reused = EncodingReuse::default();
            let mut part_edges_reused = 0;
            for f in &frames {
                let prepared = builder.build(&scan_id, f, &GroundTruth::NONE).unwrap();
                part_edges_reused += prepared.reuse.edges_reused;
                let sample = prepared.sample;
                if sample.n_objects() == 0 {
                    continue;
                }
                let (out, r, _) = cache.forward(encoded, &sample, Device::Cpu);
                let full = tch::no_grad(|| model.forward_t(&SceneBatch::from_sample(&sample, Device::Cpu), false));
                assert!(out.object_logits.equal(&full.object_logits), "{kind:?} {precision}: object logits differ");
                assert!(out.predicate_logits.equal(&full.predicate_logits), "{kind:?} {precision}: predicates differ");
                reused.objects_reused += r.objects_reused;
                reused.edges_reused += r.edges_reused;
                assert_eq!((r.objects_total, r.edges_total), (sample.n_objects(), sample.n_edges()));
            }
            assert!(reused.objects_reused > 0 && reused.edges_reused > 0, "{kind:?}: nothing reused: {reused:?}");
            // An edge part the builder reused has bit-identical inputs, so its encoding is reused.
            assert!(reused.edges_reused >= part_edges_reused, "{reused:?}, {part_edges_reused} edge parts reused");
        }
    }

    /// The online predictor's graph of every frame is the one-shot graph of the frame's sample,
    /// every predicate score included (threshold 0).
    #[test]
    fn online_frames_equal_the_full_recomputation() {
        let (scan_id, frames) = frames(6);
        let prep = PrepConfig { setting: Setting::O27R7, ..tiny_prep() };
        let labels = Setting::O27R7.labels();
        let (_vs, model) = tiny_model(ModelKind::Sgfn, Setting::O27R7);
        let cfg = PredictConfig { predicate_threshold: 0.0, ..Default::default() };
        let mut online = OnlinePredictor::new(model.as_ref(), labels, &prep, &cfg).unwrap();
        let mut fresh = SampleBuilder::new(&prep.for_prediction()).unwrap();
        let mut reused = 0;
        for f in &frames {
            let u = online.update(&scan_id, f).unwrap();
            let p = fresh.build(&scan_id, f, &GroundTruth::NONE).unwrap();
            if p.sample.n_objects() > 0 {
                assert_eq!(u.graph, predict_prepared(model.as_ref(), &p, labels, &cfg).unwrap());
            }
            reused += u.encodings.objects_reused;
        }
        assert!(reused > 0);
    }
}
