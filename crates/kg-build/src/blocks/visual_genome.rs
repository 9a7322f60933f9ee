//! The Visual Genome types `obj_obj[0..2]`, `obj_pred`, `pred_obj`: from a raw VG dump given by
//! path (streamed into triplet counts, normalised as GB-Net, `crate::stats`), else GB-Net's VG
//! statistics embedded in `data/gbnet_vg_edges.tsv`.

use crate::coverage::CoverageReport;
use crate::error::{KgError, Result};
use crate::graph::Matrix3;
use crate::mapping::{self, ClassMapping};
use crate::sources::{embedded_record, file_record, progress, KgSources, SourceRecord};
use crate::stats::TripletCounts;
use crate::vg;
use crate::wordnet::{Pos, WordNet};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// GB-Net's VG statistics (graphs/005, top-5 per receiver) restricted to the mapped VG150/VG50
/// names.
pub const GBNET_VG_EDGES_TSV: &str = include_str!("../../data/gbnet_vg_edges.tsv");

/// The VG blocks: `obj_obj [2, C, C]` (subject→object, object→subject), `obj_pred [2, C, R+1]`
/// (subject-of, object-of), `pred_obj [2, R+1, C]` (predicate has subject, has object).
pub(crate) struct VgBlocks {
    pub obj_obj: Matrix3,
    pub obj_pred: Matrix3,
    pub pred_obj: Matrix3,
}

impl VgBlocks {
    /// The blocks of counted triplets, with the VG normalisations of [`TripletCounts`].
    pub(crate) fn of_counts(counts: &TripletCounts) -> Self {
        VgBlocks { obj_obj: counts.obj_obj(), obj_pred: counts.obj_pred(), pred_obj: counts.pred_obj() }
    }
}

/// The VG blocks from the dump in `sources`, else the embedded GB-Net statistics; fills the VG
/// part of `cov` (dumps only) and returns the records of what was read.
pub(crate) fn vg_blocks(
    sources: &KgSources,
    classes: &[&ClassMapping],
    preds: &[&str],
    wn: &WordNet,
    cov: &mut CoverageReport,
) -> Result<(VgBlocks, Vec<SourceRecord>)> {
    let mut records = Vec::new();
    let blocks = if let Some(p) = &sources.vg_relationships {
        let counts = from_dump(sources, classes, preds, wn, cov)?;
        records.push(file_record("visual_genome", "file", p, "VG relationships.json (v1.2/v1.4)", "")?);
        if let Some(o) = &sources.vg_objects {
            records.push(file_record("visual_genome", "file", o, "VG objects.json", "instance counts N_e")?);
        }
        VgBlocks::of_counts(&counts)
    } else {
        records.push(embedded_record(
            "visual_genome",
            "gbnet_vg_edges.tsv",
            GBNET_VG_EDGES_TSV,
            "GB-Net graphs/005 VG statistics (top-5 per receiver) restricted to mapped VG150/VG50 names",
            "raw VG dumps are not obtainable here; pass --vg-relationships",
        ));
        from_gbnet(classes, preds)?
    };
    Ok((blocks, records))
}

/// The blocks from the embedded GB-Net statistics: every VG150→VG150 weight is copied onto
/// every pair of classes mapped to those labels; several VG50 predicates mapped onto one 3DSSG
/// predicate are combined by maximum.
fn from_gbnet(classes: &[&ClassMapping], preds: &[&str]) -> Result<VgBlocks> {
    let c = classes.len();
    let p = preds.len();
    let mut by_label: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, m) in classes.iter().enumerate() {
        if let Some(l) = &m.vg150 {
            by_label.entry(l.as_str()).or_default().push(i);
        }
    }
    let mut by_pred: HashMap<String, Vec<usize>> = HashMap::new();
    for (i, n) in preds.iter().enumerate().skip(1) {
        if let Some(m) = mapping::predicate_mapping(n) {
            for v in &m.vg50 {
                by_pred.entry(v.clone()).or_default().push(i);
            }
        }
    }
    let mut oo = Matrix3::zeros(2, c, c);
    let mut op = Matrix3::zeros(2, c, p);
    let mut po = Matrix3::zeros(2, p, c);
    let file = Path::new("data/gbnet_vg_edges.tsv");
    let empty = Vec::new();
    for (i, line) in GBNET_VG_EDGES_TSV.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 9 {
            return Err(KgError::parse(file, i + 1, "expected 9 columns"));
        }
        let w: f32 = f[8].parse().map_err(|_| KgError::parse(file, i + 1, "weight is not a number"))?;
        let ent = |name: &str| by_label.get(name).unwrap_or(&empty);
        let pre = |name: &str| by_pred.get(name).unwrap_or(&empty);
        let (m, t, src, dst) = match (f[0], f[1]) {
            ("edges_ent2ent", "5") => (&mut oo, 0, ent(f[4]), ent(f[7])),
            ("edges_ent2ent", "6") => (&mut oo, 1, ent(f[4]), ent(f[7])),
            ("edges_ent2pred", "1") => (&mut op, 0, ent(f[4]), pre(f[7])),
            ("edges_ent2pred", "2") => (&mut op, 1, ent(f[4]), pre(f[7])),
            ("edges_pred2ent", "1") => (&mut po, 0, pre(f[4]), ent(f[7])),
            ("edges_pred2ent", "2") => (&mut po, 1, pre(f[4]), ent(f[7])),
            _ => continue,
        };
        for &s in src {
            for &d in dst {
                let old = m.get(t, s, d);
                m.set(t, s, d, old.max(w.clamp(0.0, 1.0)));
            }
        }
    }
    Ok(VgBlocks { obj_obj: oo, obj_pred: op, pred_obj: po })
}

/// Resolves raw VG names to classes: the class name itself, its VG150 label, WordNet morphy
/// singulars of either, or the first object synset equal to the class synset.
struct VgResolver {
    by_name: HashMap<String, Vec<usize>>,
    by_synset: HashMap<String, Vec<usize>>,
    by_pred: HashMap<String, Vec<usize>>,
}

impl VgResolver {
    fn new(classes: &[&ClassMapping], preds: &[&str]) -> Self {
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        let mut by_synset: HashMap<String, Vec<usize>> = HashMap::new();
        for (i, m) in classes.iter().enumerate() {
            let mut keys = vec![m.name.clone()];
            keys.extend(m.vg150.clone());
            for k in keys {
                let v = by_name.entry(k).or_default();
                if !v.contains(&i) {
                    v.push(i);
                }
            }
            by_synset.entry(m.wordnet.clone()).or_default().push(i);
        }
        let mut by_pred: HashMap<String, Vec<usize>> = HashMap::new();
        for (i, n) in preds.iter().enumerate().skip(1) {
            by_pred.entry(n.to_string()).or_default().push(i);
            if let Some(m) = mapping::predicate_mapping(n) {
                for v in &m.vg50 {
                    by_pred.entry(v.clone()).or_default().push(i);
                }
            }
        }
        Self { by_name, by_synset, by_pred }
    }

    fn object(&self, o: &vg::VgObject, wn: &WordNet) -> Vec<usize> {
        for n in o.all_names() {
            if let Some(v) = self.by_name.get(&n) {
                return v.clone();
            }
            for s in wn.morphy(&n, Pos::Noun) {
                if let Some(v) = self.by_name.get(&s.replace('_', " ")) {
                    return v.clone();
                }
            }
        }
        o.synsets.first().and_then(|s| self.by_synset.get(s)).cloned().unwrap_or_default()
    }
}

/// Streams a raw VG dump into triplet counts (duplicate (subject, object, predicate) annotations
/// of one image are counted once, as GB-Net's `filter_duplicate_rels`).
fn from_dump(
    sources: &KgSources,
    classes: &[&ClassMapping],
    preds: &[&str],
    wn: &WordNet,
    cov: &mut CoverageReport,
) -> Result<TripletCounts> {
    let rel_path = sources.vg_relationships.as_ref().expect("called with a dump");
    let res = VgResolver::new(classes, preds);
    let mut counts = TripletCounts::new(classes.len(), preds.len());
    let mut unmapped: HashMap<String, u64> = HashMap::new();
    let mut unmapped_p: HashMap<String, u64> = HashMap::new();
    let mut seen_inst: HashSet<(u64, u64)> = HashSet::new();
    let mut inst_from_rel = vec![0f64; classes.len()];
    let bar = progress(sources.progress, "VG relationships.json");
    let mut any_relationship = false;
    let n_images = vg::for_each_relationship_image(rel_path, |_, img| {
        bar.inc(1);
        let mut dedup = HashSet::new();
        any_relationship |= !img.relationships.is_empty();
        for r in &img.relationships {
            cov.vg_relationships += 1;
            let pn = r.predicate_norm();
            let ps = match res.by_pred.get(&pn) {
                Some(v) => v.clone(),
                None => {
                    *unmapped_p.entry(pn).or_default() += 1;
                    continue;
                }
            };
            let (ss, os) = (res.object(&r.subject, wn), res.object(&r.object, wn));
            for (o, cls) in [(&r.subject, &ss), (&r.object, &os)] {
                if cls.is_empty() {
                    if let Some(n) = o.all_names().into_iter().next() {
                        *unmapped.entry(n).or_default() += 1;
                    }
                } else if seen_inst.insert((img.image_id, o.object_id)) {
                    cls.iter().for_each(|&c| inst_from_rel[c] += 1.0);
                }
            }
            if ss.is_empty() || os.is_empty() || !dedup.insert((r.subject.object_id, r.object.object_id, pn)) {
                continue;
            }
            cov.vg_relationships_mapped += 1;
            // A name mapped onto several classes shares one annotation's unit mass among them.
            let w = 1.0 / (ss.len() * os.len() * ps.len()) as f64;
            for &s in &ss {
                for &o in &os {
                    for &p in &ps {
                        counts.add(s, p, o, w);
                    }
                }
            }
        }
    })?;
    bar.finish_and_clear();
    // A user-supplied dump with no relationship at all is not a source (likely the wrong file).
    if !any_relationship {
        return Err(KgError::Format {
            file: rel_path.clone(),
            msg: format!("no relationship in its {n_images} image records (is it Visual Genome relationships.json?)"),
        });
    }
    cov.vg_images = n_images;
    counts.instances = inst_from_rel;
    if let Some(obj_path) = &sources.vg_objects {
        // Instance counts N_e from objects.json when given (all annotated objects, not only related ones).
        let mut inst = vec![0f64; classes.len()];
        vg::for_each_object_image(obj_path, |_, img| {
            for o in &img.objects {
                res.object(o, wn).iter().for_each(|&c| inst[c] += 1.0);
            }
        })?;
        counts.instances = inst;
    }
    let top = |m: HashMap<String, u64>| {
        let mut v: Vec<(String, u64)> = m.into_iter().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        v.truncate(50);
        v
    };
    cov.unmapped_vg_names = top(unmapped);
    cov.unmapped_vg_predicates = top(unmapped_p);
    Ok(counts)
}
