//! Reuse of sample parts between the scans a [`crate::prep::SampleBuilder`] builds: the online
//! mode's growing frames of one scene.
//!
//! Each part depends only on the point sets involved (see [`crate::parts`]), so it is keyed by
//! them: an object part by the object id and an order-independent hash of its points, a pair's
//! candidate-edge decision by both ids and hashes, an edge part by the subject, the object and the
//! hashes of every point group whose box meets the union box. A cached part is bit-identical to a
//! fresh one. Only the parts the latest scan used are kept, so memory stays bounded by one scan's
//! worth. The cache belongs to one builder and so to one [`crate::config::PrepConfig`]: its key
//! needs no sizes, seed or rule.

use crate::geometry::Aabb;
use crate::parts::{mix_seed, EdgePart, ObjectGeometry, ObjectPart};
use crate::PointCloud;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

type Hash = [u8; 32];
type ObjHash = [u64; 3];

/// The parts of the latest scan.
#[derive(Debug, Default)]
pub(crate) struct PartCache {
    objects: HashMap<(u32, ObjHash), Arc<ObjectPart>>,
    edges: HashMap<Hash, Arc<EdgePart>>,
    /// Edge-rule decision per unordered pair of point sets.
    pairs: HashMap<(u32, ObjHash, u32, ObjHash), bool>,
}

/// How many of a scan's parts came from the part cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReuseStats {
    pub objects_total: usize,
    pub objects_reused: usize,
    pub edges_total: usize,
    pub edges_reused: usize,
}

/// Order-independent hash of a point multiset: two independent 64-bit sums of per-point hashes
/// and the count (O(M), no sort, so unchanged objects cost one pass per frame).
fn hash_points(idx: &[u32], cloud: &PointCloud) -> ObjHash {
    let (mut a, mut b) = (0u64, 0u64);
    for &i in idx {
        let p = cloud.positions[i as usize];
        let c = cloud.colors.as_ref().map_or(0, |c| {
            let c = c[i as usize];
            u32::from_le_bytes([c[0], c[1], c[2], 0])
        });
        let h = mix_seed(&[
            p[0].to_bits() as u64 | (p[1].to_bits() as u64) << 32,
            p[2].to_bits() as u64 | (c as u64) << 32,
        ]);
        a = a.wrapping_add(h);
        b = b.wrapping_add(mix_seed(&[h, 0xA5A5]));
    }
    [a, b, idx.len() as u64]
}

/// Lookups of one scan in the previous scan's parts, and the parts this scan keeps.
struct Lookup<'c> {
    previous: &'c mut PartCache,
    next: PartCache,
    /// Hash of every point group (instance 0 included).
    hashes: HashMap<u32, ObjHash>,
    /// Box of every point group: unlabelled points and left-out objects are scene points of the
    /// union clouds too.
    boxes: Vec<(u32, Aabb)>,
}

/// Where the parts of one scan come from: the cache when the builder has one, else made fresh.
pub(crate) struct ScanParts<'c> {
    lookup: Option<Lookup<'c>>,
    reuse: ReuseStats,
}

impl<'c> ScanParts<'c> {
    /// `groups`: every instance's vertices (any order; instance 0 included).
    pub(crate) fn new(
        cache: Option<&'c mut PartCache>,
        cloud: &PointCloud,
        groups: &BTreeMap<u32, Vec<u32>>,
    ) -> ScanParts<'c> {
        let lookup = cache.map(|previous| Lookup {
            previous,
            next: PartCache::default(),
            hashes: groups.iter().map(|(&id, idx)| (id, hash_points(idx, cloud))).collect(),
            boxes: groups
                .iter()
                .map(|(&id, idx)| (id, Aabb::of(idx.iter().map(|&i| cloud.positions[i as usize]))))
                .collect(),
        });
        ScanParts { lookup, reuse: ReuseStats::default() }
    }

    /// The part of object `id`: cached, or `make()`.
    pub(crate) fn object(&mut self, id: u32, make: impl FnOnce() -> ObjectPart) -> Arc<ObjectPart> {
        self.reuse.objects_total += 1;
        let Some(l) = &mut self.lookup else { return Arc::new(make()) };
        let key = (id, l.hashes[&id]);
        let part = match l.previous.objects.get(&key) {
            Some(p) => {
                self.reuse.objects_reused += 1;
                p.clone()
            }
            None => Arc::new(make()),
        };
        l.next.objects.insert(key, part.clone());
        part
    }

    /// Whether objects `a` and `b` are a candidate pair: cached, or `decide()`.
    pub(crate) fn is_candidate(&mut self, a: u32, b: u32, decide: impl FnOnce() -> bool) -> bool {
        let Some(l) = &mut self.lookup else { return decide() };
        let key = (a, l.hashes[&a], b, l.hashes[&b]);
        let ok = match l.previous.pairs.get(&key) {
            Some(&ok) => ok,
            None => decide(),
        };
        l.next.pairs.insert(key, ok);
        ok
    }

    /// The part of edge (s, o) whose union box is `union`: cached, or `make()`.
    pub(crate) fn edge(
        &mut self,
        s: &ObjectGeometry,
        o: &ObjectGeometry,
        union: &Aabb,
        make: impl FnOnce() -> EdgePart,
    ) -> Arc<EdgePart> {
        self.reuse.edges_total += 1;
        let Some(l) = &mut self.lookup else { return Arc::new(make()) };
        let mut key = Sha256::new();
        key.update(s.id.to_le_bytes());
        key.update(o.id.to_le_bytes());
        for (id, _) in l.boxes.iter().filter(|g| g.1.gap(union) <= 0.0) {
            key.update(id.to_le_bytes());
            for w in l.hashes[id] {
                key.update(w.to_le_bytes());
            }
        }
        let key: Hash = key.finalize().into();
        let part = match l.previous.edges.get(&key) {
            Some(p) => {
                self.reuse.edges_reused += 1;
                p.clone()
            }
            None => Arc::new(make()),
        };
        l.next.edges.insert(key, part.clone());
        part
    }

    /// Keeps this scan's parts (and only those) for the next scan.
    pub(crate) fn finish(self) -> ReuseStats {
        if let Some(l) = self.lookup {
            *l.previous = l.next;
        }
        self.reuse
    }
}
