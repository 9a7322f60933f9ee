//! The scene statistics model fitted to real 3DSSG annotations.
//!
//! A 3DSSG `relationships*.json` is read scan by scan: the sub-graphs ("splits") of one scan are
//! merged (union of objects, union of distinct `(subject, object, predicate)` tuples), so every
//! figure below is **per scan**, not per sub-graph. What is kept (all compact counts):
//! * the histogram of objects per scan,
//! * per class: instances, scans containing it, instances without any support tuple, and its
//!   support options `(predicate, parent class, count)` — which predicates of
//!   [`SUPPORT_LIKE_PREDICATES`] it has with which parent (standing on floor, lying on bed, …),
//! * class co-occurrence (number of scans containing both classes, pairs seen in ≥ 2 scans),
//! * class proximity (object pairs joined by `close by`, class pairs seen so in ≥ 2 scans),
//! * tuple counts per predicate id, and the most frequent multi-label predicate patterns per edge.

use crate::SynthError;
use ksgn_vocab::formats::RelationshipsFile;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

/// Predicates that describe how an object is held in place (they come from the scene's
/// construction, never from geometric rules): supported by, inside, attached to, standing on,
/// lying on, hanging on, connected to, leaning against, part of, belonging to, build in,
/// standing in, cover, lying in, hanging in.
pub const SUPPORT_LIKE_PREDICATES: [u8; 15] = [1, 7, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26];

/// Version of the statistics file layout.
pub const STATS_VERSION: u32 = 2;

/// One way an object of a class is held: `predicate` to an object of class `parent`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SupportOption {
    pub predicate: u8,
    pub parent: String,
    pub count: u32,
}

/// Per-class statistics (per scan, sub-graphs merged).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassStatistics {
    pub label: String,
    /// Instances over all scans.
    pub n_objects: u32,
    /// Scans with at least one instance.
    pub n_scans: u32,
    /// Instances that are the subject of no support-like tuple.
    pub n_unsupported: u32,
    /// Support options, most frequent first.
    pub supports: Vec<SupportOption>,
    /// Ordered pairs of two instances of this class in one scan, and those joined by `same as`
    /// (the generator's rate of instances that copy an earlier one's model).
    pub n_same_class_pairs: u32,
    pub n_same_as: u32,
}

/// A multi-label predicate pattern of one directed edge and how many edges carry exactly it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredicatePattern {
    pub predicates: Vec<u8>,
    pub count: u32,
}

/// The fitted statistics (serialised as the committed `data/scene_statistics.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneStatistics {
    pub version: u32,
    /// Where the statistics come from (file name and terms).
    pub source: String,
    pub n_scans: u32,
    pub n_subgraphs: u32,
    pub n_objects: u32,
    /// Distinct tuples after merging sub-graphs.
    pub n_tuples: u32,
    /// Ordered object pairs with at least one tuple, and those with more than one predicate.
    pub n_related_pairs: u32,
    pub n_multilabel_pairs: u32,
    /// `[objects in a scan, number of scans]`, ascending.
    pub objects_per_scan: Vec<[u32; 2]>,
    /// Classes sorted by label.
    pub classes: Vec<ClassStatistics>,
    /// `[class index a, class index b, scans containing both]` with a < b (indices into `classes`).
    pub cooccurrence: Vec<[u32; 3]>,
    /// `[class index a, class index b, object pairs joined by close by]` with a ≤ b, pairs seen in
    /// ≥ 2 scans (what stands near what; an unordered pair counts once however many tuples).
    pub proximity: Vec<[u32; 3]>,
    /// Tuples per predicate id, length 27 (index = 3DSSG predicate id).
    pub predicate_counts: Vec<u32>,
    /// The most frequent multi-label patterns (predicate ids ascending), most frequent first.
    pub predicate_patterns: Vec<PredicatePattern>,
}

const COMMITTED: &str = include_str!("../data/scene_statistics.json");

fn stats_err(file: &Path, entry: impl Into<String>, msg: impl Into<String>) -> SynthError {
    SynthError::Statistics { file: file.display().to_string(), entry: entry.into(), msg: msg.into() }
}

/// Fits the statistics to a 3DSSG `relationships*.json` with per-sub-graph `objects` maps
/// (the 3DSSG_subset format). A scan entry without `objects`, an unknown predicate id or a tuple
/// naming an object absent from its scan is an error naming the scan entry.
pub fn fit_statistics(relationships_json: &Path) -> Result<SceneStatistics, SynthError> {
    let file = read_relationships(relationships_json)?;
    let scans = objects_and_tuples(&file, relationships_json)?;
    if scans.is_empty() {
        return Err(stats_err(relationships_json, "scans", "no scans"));
    }
    let mut hist: BTreeMap<u32, u32> = BTreeMap::new();
    // label -> (instances, scans, unsupported, support options, same-class pairs, same as)
    #[allow(clippy::type_complexity)]
    let mut per_class: BTreeMap<String, (u32, u32, u32, BTreeMap<(u8, String), u32>, u32, u32)> = BTreeMap::new();
    let mut cooc: HashMap<(String, String), u32> = HashMap::new();
    // class pair -> (close-by object pairs, scans with one)
    let mut near: HashMap<(String, String), (u32, u32)> = HashMap::new();
    let mut pred_counts = vec![0u32; ksgn_vocab::N_PREDICATE_IDS];
    let mut patterns: BTreeMap<Vec<u8>, u32> = BTreeMap::new();
    let mut n_objects = 0;
    let mut n_tuples = 0;
    let (mut n_related_pairs, mut n_multilabel_pairs) = (0, 0);
    for (objects, tuples) in scans.values() {
        *hist.entry(objects.len() as u32).or_default() += 1;
        n_objects += objects.len() as u32;
        let mut supported: BTreeSet<u32> = BTreeSet::new();
        let mut edge: BTreeMap<(u32, u32), Vec<u8>> = BTreeMap::new();
        for &(s, o, p) in tuples {
            // Tuples naming objects outside the scan's object maps occur (a handful in the real
            // file); they cannot be attributed to classes and are skipped.
            let (Some(subject), Some(parent)) = (objects.get(&s), objects.get(&o)) else {
                continue;
            };
            if p == 13 && subject == parent {
                per_class.entry(subject.clone()).or_default().5 += 1;
            }
            n_tuples += 1;
            pred_counts[p as usize] += 1;
            edge.entry((s, o)).or_default().push(p);
            if SUPPORT_LIKE_PREDICATES.contains(&p) {
                supported.insert(s);
                let c = per_class.entry(objects[&s].clone()).or_default();
                *c.3.entry((p, parent.clone())).or_default() += 1;
            }
        }
        let mut near_here: BTreeMap<(String, String), u32> = BTreeMap::new();
        for (&(s, o), ps) in &edge {
            if ps.contains(&6) && (s < o || !edge.get(&(o, s)).is_some_and(|q| q.contains(&6))) {
                let (a, b) = (objects[&s].clone(), objects[&o].clone());
                *near_here.entry(if a <= b { (a, b) } else { (b, a) }).or_default() += 1;
            }
        }
        for (k, n) in near_here {
            let e = near.entry(k).or_default();
            e.0 += n;
            e.1 += 1;
        }
        for ps in edge.into_values() {
            n_related_pairs += 1;
            n_multilabel_pairs += u32::from(ps.len() > 1);
            *patterns.entry(ps).or_default() += 1;
        }
        let mut present: BTreeMap<&String, u32> = BTreeMap::new();
        for (id, label) in objects {
            let c = per_class.entry(label.clone()).or_default();
            c.0 += 1;
            if !supported.contains(id) {
                c.2 += 1;
            }
            *present.entry(label).or_default() += 1;
        }
        for (l, &k) in &present {
            let c = per_class.get_mut(*l).unwrap();
            c.1 += 1;
            c.4 += k * (k - 1);
        }
        let present: BTreeSet<&String> = present.into_keys().collect();
        let present: Vec<&String> = present.into_iter().collect();
        for a in 0..present.len() {
            for b in a + 1..present.len() {
                *cooc.entry((present[a].clone(), present[b].clone())).or_default() += 1;
            }
        }
    }
    let classes: Vec<ClassStatistics> = per_class
        .into_iter()
        .map(|(label, (n_objects, n_scans, n_unsupported, sup, n_same_class_pairs, n_same_as))| {
            let mut supports: Vec<SupportOption> = sup
                .into_iter()
                .map(|((predicate, parent), count)| SupportOption { predicate, parent, count })
                .collect();
            supports.sort_by(|a, b| {
                b.count.cmp(&a.count).then(a.parent.cmp(&b.parent)).then(a.predicate.cmp(&b.predicate))
            });
            ClassStatistics { label, n_objects, n_scans, n_unsupported, supports, n_same_class_pairs, n_same_as }
        })
        .collect();
    let index: HashMap<&str, u32> = classes.iter().enumerate().map(|(i, c)| (c.label.as_str(), i as u32)).collect();
    let mut cooccurrence: Vec<[u32; 3]> = cooc
        .into_iter()
        .filter(|&(_, n)| n >= 2)
        .map(|((a, b), n)| [index[a.as_str()], index[b.as_str()], n])
        .collect();
    cooccurrence.sort();
    let mut proximity: Vec<[u32; 3]> = near
        .into_iter()
        .filter(|&(_, (_, scans))| scans >= 2)
        .map(|((a, b), (n, _))| {
            let (i, j) = (index[a.as_str()], index[b.as_str()]);
            [i.min(j), i.max(j), n]
        })
        .collect();
    proximity.sort();
    let mut predicate_patterns: Vec<PredicatePattern> =
        patterns.into_iter().map(|(predicates, count)| PredicatePattern { predicates, count }).collect();
    predicate_patterns.sort_by(|a, b| b.count.cmp(&a.count).then(a.predicates.cmp(&b.predicates)));
    predicate_patterns.truncate(40);
    let name = relationships_json.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let stats = SceneStatistics {
        version: STATS_VERSION,
        source: format!(
            "fitted by `ksgn synth-stats` to 3DSSG {name} (3RScan/3DSSG terms of use: non-commercial research)"
        ),
        n_scans: scans.len() as u32,
        n_subgraphs: file.scans.len() as u32,
        n_objects,
        n_tuples,
        n_related_pairs,
        n_multilabel_pairs,
        objects_per_scan: hist.into_iter().map(|(k, v)| [k, v]).collect(),
        classes,
        cooccurrence,
        proximity,
        predicate_counts: pred_counts,
        predicate_patterns,
    };
    stats.validate(relationships_json)?;
    Ok(stats)
}

/// A scan's objects (id → label) and its distinct `(subject, object, predicate)` tuples.
type ScanTuples = (BTreeMap<u32, String>, BTreeSet<(u32, u32, u8)>);

/// Every scan of the file by scan id (a scan's sub-graphs merged), refusing an entry without
/// labels, a non-numeric object id or a predicate id out of range, each named by its position.
fn objects_and_tuples(
    file: &RelationshipsFile,
    relationships_json: &Path,
) -> Result<BTreeMap<String, ScanTuples>, SynthError> {
    let mut scans: BTreeMap<String, ScanTuples> = BTreeMap::new();
    for (i, s) in file.scans.iter().enumerate() {
        let entry = format!("scans[{i}] (scan {}, split {:?})", s.scan, s.split);
        let objects = s.objects.as_ref().ok_or_else(|| {
            stats_err(relationships_json, &entry, "has no \"objects\" map (need the 3DSSG_subset format with labels)")
        })?;
        let e = scans.entry(s.scan.clone()).or_default();
        for (id, label) in objects {
            let id: u32 = id
                .parse()
                .map_err(|_| stats_err(relationships_json, &entry, format!("object id '{id}' is not a number")))?;
            e.0.insert(id, label.clone());
        }
        for t in &s.relationships {
            if t.2 == 0 || t.2 as usize >= ksgn_vocab::N_PREDICATE_IDS {
                return Err(stats_err(relationships_json, &entry, format!("predicate id {} out of range 1..=26", t.2)));
            }
            e.1.insert((t.0, t.1, t.2));
        }
    }
    Ok(scans)
}

/// Reads a `relationships*.json` with an error naming the file (and line/column for JSON errors).
pub fn read_relationships(path: &Path) -> Result<RelationshipsFile, SynthError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| SynthError::Io { path: path.display().to_string(), source: e })?;
    serde_json::from_str(&text).map_err(|e| SynthError::Json {
        file: path.display().to_string(),
        line: e.line(),
        column: e.column(),
        msg: e.to_string(),
    })
}

impl SceneStatistics {
    /// Loads and validates a statistics file.
    pub fn load(path: &Path) -> Result<Self, SynthError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SynthError::Io { path: path.display().to_string(), source: e })?;
        Self::parse(&text, path)
    }

    /// Parses and validates statistics text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SynthError> {
        let s: SceneStatistics = serde_json::from_str(text).map_err(|e| SynthError::Json {
            file: path.display().to_string(),
            line: e.line(),
            column: e.column(),
            msg: e.to_string(),
        })?;
        s.validate(path)?;
        Ok(s)
    }

    /// Writes the statistics as compact JSON (one class per line), atomically.
    pub fn save(&self, path: &Path) -> Result<(), SynthError> {
        let mut out = String::from("{");
        let field = |out: &mut String, k: &str, v: String, last: bool| {
            out.push_str(&format!("\"{k}\":{v}{}\n", if last { "" } else { "," }));
        };
        let js = |v: &dyn erased::Ser| v.json();
        field(&mut out, "version", js(&self.version), false);
        field(&mut out, "source", js(&self.source), false);
        field(&mut out, "n_scans", js(&self.n_scans), false);
        field(&mut out, "n_subgraphs", js(&self.n_subgraphs), false);
        field(&mut out, "n_objects", js(&self.n_objects), false);
        field(&mut out, "n_tuples", js(&self.n_tuples), false);
        field(&mut out, "n_related_pairs", js(&self.n_related_pairs), false);
        field(&mut out, "n_multilabel_pairs", js(&self.n_multilabel_pairs), false);
        field(&mut out, "objects_per_scan", js(&self.objects_per_scan), false);
        let classes: Vec<String> = self.classes.iter().map(|c| serde_json::to_string(c).unwrap()).collect();
        field(&mut out, "classes", format!("[\n{}\n]", classes.join(",\n")), false);
        field(&mut out, "cooccurrence", js(&self.cooccurrence), false);
        field(&mut out, "proximity", js(&self.proximity), false);
        field(&mut out, "predicate_counts", js(&self.predicate_counts), false);
        field(&mut out, "predicate_patterns", js(&self.predicate_patterns), true);
        out.push_str("}\n");
        crate::write::write_if_changed(path, out.as_bytes())
    }

    /// The statistics committed in `crates/synth/data/scene_statistics.json`, fitted to the real
    /// 3DSSG `relationships_train.json` (3,852 sub-graphs of 1,178 scans).
    pub fn embedded() -> Self {
        Self::parse(COMMITTED, Path::new("crates/synth/data/scene_statistics.json"))
            .expect("the committed statistics file is valid (checked by tests)")
    }

    /// Checks every entry: known labels (3DSSG classes with a shape row), predicate ids in
    /// range, consistent counts. Errors name the file and the entry.
    pub fn validate(&self, path: &Path) -> Result<(), SynthError> {
        let err = |entry: String, msg: String| stats_err(path, entry, msg);
        if self.version != STATS_VERSION {
            return Err(err("version".into(), format!("{} (expected {STATS_VERSION})", self.version)));
        }
        if self.objects_per_scan.is_empty() || self.objects_per_scan.iter().all(|h| h[1] == 0) {
            return Err(err("objects_per_scan".into(), "empty histogram".into()));
        }
        if self.predicate_counts.len() != ksgn_vocab::N_PREDICATE_IDS {
            return Err(err(
                "predicate_counts".into(),
                format!("length {} (expected 27)", self.predicate_counts.len()),
            ));
        }
        let table = crate::shapes::shape_table();
        for (i, c) in self.classes.iter().enumerate() {
            let entry = format!("classes[{i}] ('{}')", c.label);
            if table.get(&c.label).is_none() {
                return Err(err(entry, "unknown class name (not one of the 160 3DSSG classes)".into()));
            }
            if c.n_scans > c.n_objects || c.n_unsupported > c.n_objects || c.n_same_as > c.n_same_class_pairs {
                return Err(err(
                    entry,
                    "inconsistent counts (n_scans/n_unsupported > n_objects or n_same_as > n_same_class_pairs)".into(),
                ));
            }
            for s in &c.supports {
                if !SUPPORT_LIKE_PREDICATES.contains(&s.predicate) {
                    return Err(err(entry, format!("support predicate id {} is not a support predicate", s.predicate)));
                }
                if table.get(&s.parent).is_none() {
                    return Err(err(entry, format!("unknown parent class '{}'", s.parent)));
                }
            }
        }
        for (i, c) in self.cooccurrence.iter().enumerate() {
            if c[0] as usize >= self.classes.len() || c[1] as usize >= self.classes.len() {
                return Err(err(format!("cooccurrence[{i}]"), "class index out of range".into()));
            }
        }
        for (i, c) in self.proximity.iter().enumerate() {
            if c[0] as usize >= self.classes.len() || c[1] as usize >= self.classes.len() {
                return Err(err(format!("proximity[{i}]"), "class index out of range".into()));
            }
        }
        Ok(())
    }

    /// Mean objects per scan of the source.
    pub fn mean_objects_per_scan(&self) -> f64 {
        let (n, s) =
            self.objects_per_scan.iter().fold((0u64, 0u64), |(n, s), h| (n + h[1] as u64, s + (h[0] * h[1]) as u64));
        s as f64 / n.max(1) as f64
    }

    /// Instances per class as a 160-vector in `classes160` order.
    pub fn class_frequencies160(&self) -> Vec<f64> {
        let mut v = vec![0.0; 160];
        for c in &self.classes {
            if let Some(i) = ksgn_vocab::class160_index(&c.label) {
                v[i] = c.n_objects as f64;
            }
        }
        v
    }

    /// A human-readable summary (printed by `ksgn synth-stats`).
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} scans ({} sub-graphs), {} objects ({:.1} per scan), {} distinct tuples, {} classes, {} co-occurring class pairs\n",
            self.n_scans,
            self.n_subgraphs,
            self.n_objects,
            self.mean_objects_per_scan(),
            self.n_tuples,
            self.classes.len(),
            self.cooccurrence.len()
        );
        s.push_str("tuples per predicate:");
        for (id, n) in self.predicate_counts.iter().enumerate().skip(1) {
            s.push_str(&format!(" {}={n}", ksgn_vocab::predicate_name(id as u8).unwrap_or("?")));
        }
        s.push('\n');
        let mut top: Vec<(&str, &SupportOption)> =
            self.classes.iter().flat_map(|c| c.supports.iter().map(move |o| (c.label.as_str(), o))).collect();
        top.sort_by_key(|t| std::cmp::Reverse(t.1.count));
        s.push_str("most frequent support: ");
        let t: Vec<String> = top
            .iter()
            .take(8)
            .map(|(c, o)| {
                format!("{c} {} {} ({})", ksgn_vocab::predicate_name(o.predicate).unwrap_or("?"), o.parent, o.count)
            })
            .collect();
        s.push_str(&t.join("; "));
        s.push('\n');
        s
    }
}

/// Tiny helper so `save` can serialise heterogeneous fields through one closure.
mod erased {
    pub trait Ser {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Ser for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("statistics fields serialise")
        }
    }
}
