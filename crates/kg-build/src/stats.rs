//! Triplet counts over (subject class, predicate node, object class) and GB-Net's marginal
//! normalisations with a top-k per receiver (docs/reference-implementations.md §5.1). Used for raw
//! Visual Genome dumps (`blocks::visual_genome`) and for the dataset-statistics variant, counted
//! here from 3DSSG training annotations ([`TripletCounts::of_3dssg`]) and assembled by
//! `build::build_stats`.

use crate::error::{KgError, Result};
use crate::graph::Matrix3;
use ksgn_vocab::Setting;
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// GB-Net keeps 5 incoming edges per receiving node in every statistical type.
pub const TOP_K: usize = 5;

/// Counts for C classes and P predicate nodes (node 0 = `none`, never counted).
#[derive(Debug, Clone, PartialEq)]
pub struct TripletCounts {
    pub n_classes: usize,
    pub n_pred_nodes: usize,
    /// `C[s,o]` `[C, C]`: triplets with subject s and object o (any predicate).
    pub c_so: Vec<f64>,
    /// `D_s[e,p]` `[C, P]`: triplets with subject e and predicate p.
    pub d_s: Vec<f64>,
    /// `D_o[e,p]` `[C, P]`: triplets with object e and predicate p.
    pub d_o: Vec<f64>,
    /// `N_e` `[C]`: object instances of class e (the pred→entity normaliser).
    pub instances: Vec<f64>,
    /// `[P, P]` predicates annotated together on the same ordered object pair (multi-label data).
    pub pred_pair: Vec<f64>,
    pub triplets: u64,
}

impl TripletCounts {
    pub fn new(n_classes: usize, n_pred_nodes: usize) -> Self {
        Self {
            n_classes,
            n_pred_nodes,
            c_so: vec![0.0; n_classes * n_classes],
            d_s: vec![0.0; n_classes * n_pred_nodes],
            d_o: vec![0.0; n_classes * n_pred_nodes],
            instances: vec![0.0; n_classes],
            pred_pair: vec![0.0; n_pred_nodes * n_pred_nodes],
            triplets: 0,
        }
    }

    /// Adds one triplet (weight w, e.g. 1/fan-out when a name maps onto several classes).
    pub fn add(&mut self, s: usize, p: usize, o: usize, w: f64) {
        if p == 0 {
            return;
        }
        self.c_so[s * self.n_classes + o] += w;
        self.d_s[s * self.n_pred_nodes + p] += w;
        self.d_o[o * self.n_pred_nodes + p] += w;
        self.triplets += 1;
    }

    /// The counts of 3DSSG training annotations (`relationships*.json` with per-scan `objects`)
    /// and the number of sub-graphs counted (those of `scans`). Repeated triplets of overlapping sub-graphs of one scan
    /// are counted once; `pred_pair` holds the predicates annotated together on one pair.
    /// `scans`: count only these scans (e.g. the training split, so no evaluation scan leaks
    /// into the graph); `None` counts every scan of the file.
    pub fn of_3dssg(
        setting: Setting,
        relationships_json: &Path,
        scans: Option<&HashSet<String>>,
    ) -> Result<(TripletCounts, usize)> {
        let labels = setting.labels();
        let p = labels.kg_predicate_names().len();
        let text = std::fs::read_to_string(relationships_json).map_err(|e| KgError::io(relationships_json, e))?;
        let file: ksgn_vocab::formats::RelationshipsFile =
            serde_json::from_str(&text).map_err(|source| KgError::Json {
                file: relationships_json.to_path_buf(),
                record: 0,
                line: source.line(),
                column: source.column(),
                source,
            })?;
        let mut counts = TripletCounts::new(labels.n_classes(), p);
        let mut seen_obj = HashSet::new();
        let mut seen_trip = HashSet::new();
        let mut pair_preds: HashMap<(String, u32, u32), HashSet<usize>> = HashMap::new();
        for scan in file.scans.iter().filter(|s| scans.is_none_or(|keep| keep.contains(&s.scan))) {
            let objects = scan.objects.as_ref().ok_or_else(|| KgError::Format {
                file: relationships_json.to_path_buf(),
                msg: format!(
                    "scan {} has no `objects` map (a 3DSSG_subset-style file is needed for labels)",
                    scan.scan
                ),
            })?;
            let class_of = |id: u32| objects.get(&id.to_string()).and_then(|l| labels.class_of_label(l));
            for (id, label) in objects {
                if let Some(c) = labels.class_of_label(label) {
                    if seen_obj.insert((scan.scan.clone(), id.clone())) {
                        counts.instances[c] += 1.0;
                    }
                }
            }
            for r in &scan.relationships {
                let (Some(s), Some(o), Some(k)) =
                    (class_of(r.subject()), class_of(r.object()), labels.predicate_index(r.predicate_id()))
                else {
                    continue;
                };
                if seen_trip.insert((scan.scan.clone(), r.subject(), r.object(), r.predicate_id())) {
                    counts.add(s, k + 1, o, 1.0);
                    pair_preds.entry((scan.scan.clone(), r.subject(), r.object())).or_default().insert(k + 1);
                }
            }
        }
        for set in pair_preds.values() {
            for &a in set {
                for &b in set {
                    if a != b {
                        counts.pred_pair[a * p + b] += 1.0;
                    }
                }
            }
        }
        Ok((counts, file.scans.iter().filter(|s| scans.is_none_or(|keep| keep.contains(&s.scan))).count()))
    }

    /// `obj_obj` VG types `[2, C, C]`: 0 = subject→object `W[s,o] = C[s,o]/Σ_s' C[s',o]`,
    /// 1 = object→subject `W[o,s] = C[s,o]/Σ_o' C[s,o']`; top-k senders per receiver column.
    pub fn obj_obj(&self) -> Matrix3 {
        let c = self.n_classes;
        let mut m = Matrix3::zeros(2, c, c);
        for o in 0..c {
            let col: f64 = (0..c).map(|s| self.c_so[s * c + o]).sum();
            if col > 0.0 {
                for s in 0..c {
                    m.set(0, s, o, (self.c_so[s * c + o] / col) as f32);
                }
            }
        }
        for s in 0..c {
            let row: f64 = (0..c).map(|o| self.c_so[s * c + o]).sum();
            if row > 0.0 {
                for o in 0..c {
                    m.set(1, o, s, (self.c_so[s * c + o] / row) as f32);
                }
            }
        }
        top_k_per_column(&mut m, TOP_K);
        m
    }

    /// `obj_pred` `[2, C, P]`: `W[e,p] = D[e,p]/Σ_e' D[e',p]` for D = D_s, D_o; top-k per p.
    pub fn obj_pred(&self) -> Matrix3 {
        let (c, p) = (self.n_classes, self.n_pred_nodes);
        let mut m = Matrix3::zeros(2, c, p);
        for (t, d) in [&self.d_s, &self.d_o].into_iter().enumerate() {
            for q in 1..p {
                let col: f64 = (0..c).map(|e| d[e * p + q]).sum();
                if col > 0.0 {
                    for e in 0..c {
                        m.set(t, e, q, (d[e * p + q] / col) as f32);
                    }
                }
            }
        }
        top_k_per_column(&mut m, TOP_K);
        m
    }

    /// `pred_obj` `[2, P, C]`: `W[p,e] = D[e,p]/N_e`, clamped to 1 (an instance can take part in
    /// several triplets); top-k per e.
    pub fn pred_obj(&self) -> Matrix3 {
        let (c, p) = (self.n_classes, self.n_pred_nodes);
        let mut m = Matrix3::zeros(2, p, c);
        for (t, d) in [&self.d_s, &self.d_o].into_iter().enumerate() {
            for e in 0..c {
                // Without instance counts fall back to the class's triplet count.
                let n = if self.instances[e] > 0.0 { self.instances[e] } else { (1..p).map(|q| d[e * p + q]).sum() };
                if n > 0.0 {
                    for q in 1..p {
                        m.set(t, q, e, ((d[e * p + q] / n) as f32).min(1.0));
                    }
                }
            }
        }
        top_k_per_column(&mut m, TOP_K);
        m
    }

    /// Symmetric class co-occurrence `[C, C]` (either direction), scaled so the maximum is 1,
    /// top-k per column, zero diagonal (GB-Net `ent2ent[7]`-like).
    pub fn cooccurrence(&self) -> Matrix3 {
        let c = self.n_classes;
        let mut m = Matrix3::zeros(1, c, c);
        let mut max = 0f64;
        for s in 0..c {
            for o in 0..c {
                if s != o {
                    max = max.max(self.c_so[s * c + o] + self.c_so[o * c + s]);
                }
            }
        }
        if max > 0.0 {
            for s in 0..c {
                for o in 0..c {
                    if s != o {
                        m.set(0, s, o, ((self.c_so[s * c + o] + self.c_so[o * c + s]) / max) as f32);
                    }
                }
            }
        }
        top_k_per_column(&mut m, TOP_K);
        m
    }

    /// Predicate co-annotation `[P, P]` scaled to max 1, zero diagonal, node 0 empty.
    pub fn predicate_cooccurrence(&self) -> Matrix3 {
        let p = self.n_pred_nodes;
        let mut m = Matrix3::zeros(1, p, p);
        let max = (0..p * p).filter(|i| i / p != i % p).map(|i| self.pred_pair[i]).fold(0.0, f64::max);
        if max > 0.0 {
            for a in 1..p {
                for b in 1..p {
                    if a != b {
                        m.set(0, a, b, (self.pred_pair[a * p + b] / max) as f32);
                    }
                }
            }
        }
        m
    }
}

/// Keeps the k largest entries of every column of every type (ties broken by lower row index),
/// zeroing the rest. Deterministic.
pub fn top_k_per_column(m: &mut Matrix3, k: usize) {
    for t in 0..m.k {
        for col in 0..m.cols {
            let mut rows: Vec<(usize, f32)> =
                (0..m.rows).map(|r| (r, m.get(t, r, col))).filter(|x| x.1 > 0.0).collect();
            if rows.len() <= k {
                continue;
            }
            rows.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            for &(r, _) in &rows[k..] {
                m.set(t, r, col, 0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marginal_normalisations_and_top_k() {
        let mut t = TripletCounts::new(7, 3);
        // subjects 1..=6 each with object 0 (counts 1..6), plus one triplet 0→1
        for s in 1..7 {
            for _ in 0..s {
                t.add(s, 1, 0, 1.0);
            }
        }
        t.add(0, 2, 1, 1.0);
        t.add(0, 0, 1, 1.0); // `none` is ignored
        let oo = t.obj_obj();
        // column 0 has 6 senders, only the 5 largest stay
        assert_eq!(oo.get(0, 1, 0), 0.0);
        assert!((oo.get(0, 6, 0) - 6.0 / 21.0).abs() < 1e-6);
        let kept: usize = (0..7).filter(|&s| oo.get(0, s, 0) > 0.0).count();
        assert_eq!(kept, 5);
        // object→subject: row sum of subject 6 is 6, all to object 0
        assert_eq!(oo.get(1, 0, 6), 1.0);
        let op = t.obj_pred();
        assert!((op.get(0, 6, 1) - 6.0 / 21.0).abs() < 1e-6);
        assert_eq!(op.get(1, 1, 2), 1.0);
        for s in 0..7 {
            assert_eq!(op.get(0, s, 0), 0.0, "none column stays empty");
        }
        t.instances[6] = 3.0;
        let po = t.pred_obj();
        assert_eq!(po.get(0, 1, 6), 1.0, "6/3 clamps to 1");
        assert!((po.get(0, 1, 5) - 1.0).abs() < 1e-6, "no instance count: class triplet count");
        let co = t.cooccurrence();
        assert_eq!(co.get(0, 6, 0), 1.0);
        assert_eq!(co.get(0, 0, 6), 1.0);
    }
}
