//! The knowledge graph of the knowledge probe: an external-variant graph
//! whose class–class, class–predicate and predicate–class edges are exactly a generator's rules
//! (`ksgn_synth::probe`, handed in as plain [`RuleTriplet`]s so this crate does not depend on
//! the generator).
//!
//! Same shapes and edge types as [`crate::build_external`], so KSGN loads it with
//! `kg_mode = external` (and `KnowledgeGraph::internal` of it is the internal graph):
//! * `obj_obj[0..2]`, `obj_pred`, `pred_obj` (the Visual Genome slots): the rules counted as
//!   triplets (one each) with the VG normalisations of [`crate::stats::TripletCounts`], so both
//!   directions are present as in the VG blocks (subject→object and object→subject, subject-of
//!   and object-of, has-subject and has-object);
//! * `obj_obj[2]` (ConceptNet RelatedTo) and `pred_pred[1]` (WordNet Wu-Palmer): empty, so no
//!   edge that is not a rule reaches a class node;
//! * `pred_pred[0]`: the hand-made predicate category matrix, as in every variant (it relates
//!   predicates only, no class);
//! * GloVe node features as usual.

use crate::blocks::visual_genome::VgBlocks;
use crate::build::{assemble_external, node_names};
use crate::coverage::CoverageReport;
use crate::embedding::{embed_nodes, load_glove, wanted_tokens};
use crate::error::{KgError, Result};
use crate::graph::{KnowledgeGraph, Matrix3};
use crate::mapping;
use crate::sources::{KgManifest, KgSources, SourceRecord};
use crate::stats::TripletCounts;
use ksgn_vocab::Setting;
use sha2::{Digest, Sha256};

/// One rule `subject predicate object` by class and predicate name (e.g. pillow, lying on, bed).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RuleTriplet {
    pub subject: String,
    pub predicate: String,
    pub object: String,
}

impl RuleTriplet {
    pub fn new(subject: &str, predicate: &str, object: &str) -> Self {
        RuleTriplet { subject: subject.into(), predicate: predicate.into(), object: object.into() }
    }
}

/// `(subject class, predicate node, object class)` indices of the rules in `setting`. Names
/// that are not classes / predicates of the setting are errors, and so are two subjects that
/// fall onto one class (the probe's twins would be one class: O27R7 maps cushion onto pillow).
pub fn rule_indices(setting: Setting, rules: &[RuleTriplet]) -> Result<Vec<(usize, usize, usize)>> {
    let labels = setting.labels();
    let preds = labels.kg_predicate_names();
    // 3RScan label → class of the setting (identity in O160R26, the RIO27 mapping in O27R7).
    let class = |n: &str| {
        labels
            .class_of_label(n)
            .ok_or_else(|| KgError::Invalid(format!("probe rule: '{n}' is not a class of {setting}")))
    };
    for (i, a) in rules.iter().enumerate() {
        for b in &rules[..i] {
            if a.subject != b.subject && class(&a.subject)? == class(&b.subject)? {
                return Err(KgError::Invalid(format!(
                    "probe rules: '{}' and '{}' are one class in {setting}",
                    a.subject, b.subject
                )));
            }
        }
    }
    let mut out = Vec::with_capacity(rules.len());
    for r in rules {
        let (s, o) = (class(&r.subject)?, class(&r.object)?);
        let p = preds.iter().position(|x| *x == r.predicate).filter(|&p| p > 0).ok_or_else(|| {
            KgError::Invalid(format!("probe rule: '{}' is not a predicate of {setting}", r.predicate))
        })?;
        out.push((s, p, o));
    }
    Ok(out)
}

/// The probe's graph of `setting` from `rules` (module doc), its manifest and coverage report.
pub fn build_probe(
    setting: Setting,
    rules: &[RuleTriplet],
    sources: &KgSources,
) -> Result<(KnowledgeGraph, KgManifest, CoverageReport)> {
    if rules.is_empty() {
        return Err(KgError::Invalid("the probe graph needs at least one rule".into()));
    }
    let idx = rule_indices(setting, rules)?;
    let classes = mapping::classes_of(setting)?;
    let (class_names, preds) = node_names(setting);
    let (c, p) = (class_names.len(), preds.len());
    let (glove, glove_rec) = load_glove(sources, &wanted_tokens(&class_names, &preds))?;
    let features = embed_nodes(&glove, &class_names, &preds);
    let cov = CoverageReport::of_names(&classes, &preds, &features.missing_class_tokens, &features.missing_pred_tokens);
    let mut counts = TripletCounts::new(c, p);
    for &(s, k, o) in &idx {
        counts.add(s, k, o, 1.0);
    }
    let (no_related, no_wup) = (Matrix3::zeros(1, c, c), Matrix3::zeros(1, p, p));
    let kg = assemble_external(setting, VgBlocks::of_counts(&counts), &no_related, &no_wup, features, glove.dim)?;
    let text: String = rules.iter().map(|r| format!("{}\t{}\t{}\n", r.subject, r.predicate, r.object)).collect();
    let rules_rec = SourceRecord {
        source: "probe_rules".into(),
        kind: "rules".into(),
        path: None,
        bytes: text.len() as u64,
        sha256: hex::encode(Sha256::digest(text.as_bytes())),
        version: "the knowledge probe's generator rules (ksgn_synth::probe::TWIN_PAIRS)".into(),
        note: format!(
            "{} rules in the VG slots; ConceptNet and Wu-Palmer slots empty; predicate categories as usual",
            rules.len()
        ),
    };
    let manifest = kg.manifest(vec![rules_rec, glove_rec]);
    Ok((kg, manifest, cov))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::predicate_category::category_matrix;
    use crate::build::external_edge_types;
    use crate::graph::KgVariant;

    fn rules() -> Vec<RuleTriplet> {
        vec![
            RuleTriplet::new("pillow", "lying on", "bed"),
            RuleTriplet::new("cushion", "lying on", "sofa"),
            RuleTriplet::new("monitor", "standing on", "desk"),
            RuleTriplet::new("tv", "standing on", "tv stand"),
        ]
    }

    /// Every class–class / class–predicate / predicate–class entry is non-zero exactly where a
    /// rule puts it; the other slots are empty or the category matrix.
    #[test]
    fn probe_graph_encodes_exactly_the_rules() {
        let setting = Setting::O160R26;
        let (kg, manifest, _) = build_probe(setting, &rules(), &KgSources::default()).unwrap();
        let (c, p) = (kg.n_classes(), kg.n_pred_nodes());
        assert_eq!((c, p), (160, 27));
        assert_eq!(kg.variant, KgVariant::External);
        let [oot, opt, pot, ppt] = external_edge_types();
        assert_eq!((kg.obj_obj_types.clone(), kg.obj_pred_types.clone()), (oot, opt));
        assert_eq!((kg.pred_obj_types.clone(), kg.pred_pred_types.clone()), (pot, ppt));
        assert_eq!([kg.obj_obj.k, kg.obj_pred.k, kg.pred_obj.k, kg.pred_pred.k], [3, 2, 2, 2]);
        let idx = rule_indices(setting, &rules()).unwrap();
        let so: Vec<(usize, usize)> = idx.iter().map(|&(s, _, o)| (s, o)).collect();
        let sp: Vec<(usize, usize)> = idx.iter().map(|&(s, k, _)| (s, k)).collect();
        let op: Vec<(usize, usize)> = idx.iter().map(|&(_, k, o)| (o, k)).collect();
        for a in 0..c {
            for b in 0..c {
                assert_eq!(kg.obj_obj.get(0, a, b) > 0.0, so.contains(&(a, b)), "subject→object {a} {b}");
                assert_eq!(kg.obj_obj.get(1, a, b) > 0.0, so.contains(&(b, a)), "object→subject {a} {b}");
                assert_eq!(kg.obj_obj.get(2, a, b), 0.0);
            }
            for k in 0..p {
                assert_eq!(kg.obj_pred.get(0, a, k) > 0.0, sp.contains(&(a, k)));
                assert_eq!(kg.obj_pred.get(1, a, k) > 0.0, op.contains(&(a, k)));
                assert_eq!(kg.pred_obj.get(0, k, a) > 0.0, sp.contains(&(a, k)));
                assert_eq!(kg.pred_obj.get(1, k, a) > 0.0, op.contains(&(a, k)));
            }
        }
        // One parent per twin: full weight; two twins share a predicate: half each.
        let id = |n: &str| setting.labels().classes.iter().position(|x| x == n).unwrap();
        assert_eq!(kg.obj_obj.get(0, id("pillow"), id("bed")), 1.0);
        assert_eq!(kg.obj_obj.get(1, id("bed"), id("pillow")), 1.0);
        let lying = kg.setting.labels().kg_predicate_names().iter().position(|x| *x == "lying on").unwrap();
        assert_eq!(kg.obj_pred.get(0, id("cushion"), lying), 0.5);
        assert_eq!(kg.pred_obj.get(1, lying, id("sofa")), 1.0);
        assert_eq!(kg.pred_pred.layer(0), category_matrix(&kg.setting.labels().kg_predicate_names()));
        assert!(kg.pred_pred.layer(1).data.iter().all(|x| *x == 0.0));
        assert!(kg.obj_embedding.iter().any(|x| *x != 0.0));
        assert!(manifest.sources.iter().any(|s| s.source == "probe_rules" && s.sha256.len() == 64));
        // It round-trips and its internal graph has the same shapes.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("probe.safetensors");
        kg.save(&path).unwrap();
        assert_eq!(KnowledgeGraph::load(&path).unwrap(), kg);
        let internal = KnowledgeGraph::internal(setting, &kg).unwrap();
        assert_eq!(internal.obj_obj.shape(), kg.obj_obj.shape());
    }

    #[test]
    fn bad_rules_are_errors() {
        let s = Setting::O160R26;
        let e = |r: Vec<RuleTriplet>, st| build_probe(st, &r, &KgSources::default()).unwrap_err().to_string();
        assert!(e(vec![RuleTriplet::new("unicorn", "lying on", "bed")], s).contains("unicorn"));
        assert!(e(vec![RuleTriplet::new("pillow", "floating over", "bed")], s).contains("floating over"));
        assert!(e(vec![RuleTriplet::new("pillow", "none", "bed")], s).contains("none"));
        assert!(e(vec![], s).contains("at least one"));
        // In RIO27 cushion is a pillow: the twins collapse.
        let r = vec![RuleTriplet::new("pillow", "lying on", "bed"), RuleTriplet::new("cushion", "lying on", "sofa")];
        let msg = e(r, Setting::O27R7);
        assert!(msg.contains("'cushion' and 'pillow' are one class in o27r7"), "{msg}");
    }
}
