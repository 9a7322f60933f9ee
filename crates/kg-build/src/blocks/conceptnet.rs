//! `obj_obj[2]`: ConceptNet RelatedTo between the classes (binary, symmetric, zero diagonal),
//! from a ConceptNet 5.7 dump given by path, else the embedded real edge sample
//! (`data/conceptnet_edges.tsv`).
//!
//! **WordNet fallback**: a class with no RelatedTo edge in the ConceptNet source is linked to
//! every other class whose WordNet synset is related to its own: Wu-Palmer ≥
//! [`WORDNET_FALLBACK_WUP`], the same synset, or a direct part/member/substance meronym or
//! holonym. Pairs of two covered classes are never added. `KgSources::no_wordnet_fallback`
//! leaves it out (an ablation row of the study).

use crate::blocks::wordnet::synset_of;
use crate::conceptnet;
use crate::coverage::CoverageReport;
use crate::error::Result;
use crate::graph::Matrix3;
use crate::mapping::ClassMapping;
use crate::sources::{embedded_record, file_record, progress, KgSources, SourceRecord};
use crate::wordnet::{SynsetId, WordNet};
use std::collections::HashMap;
use std::path::Path;

/// 161 real ConceptNet 5.7 RelatedTo edges between mapped terms (the full dump is not
/// obtainable here).
pub const CONCEPTNET_EDGES_TSV: &str = include_str!("../../data/conceptnet_edges.tsv");

/// WordNet fallback threshold for classes ConceptNet does not cover.
pub const WORDNET_FALLBACK_WUP: f64 = 0.8;

/// RelatedTo `[1, C, C]` plus the WordNet fallback; fills the ConceptNet part of `cov`.
pub(crate) fn related_to(
    sources: &KgSources,
    classes: &[&ClassMapping],
    wn: &WordNet,
    cov: &mut CoverageReport,
) -> Result<(Matrix3, SourceRecord)> {
    let c = classes.len();
    let mut by_term: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, m) in classes.iter().enumerate() {
        for t in &m.conceptnet {
            by_term.entry(t.as_str()).or_default().push(i);
        }
    }
    let mut m = Matrix3::zeros(1, c, c);
    let add = |a: &str, b: &str, m: &mut Matrix3| {
        if let (Some(xs), Some(ys)) = (by_term.get(a), by_term.get(b)) {
            for &x in xs {
                for &y in ys {
                    if x != y {
                        m.set(0, x, y, 1.0);
                        m.set(0, y, x, 1.0);
                    }
                }
            }
        }
    };
    let rec = match &sources.conceptnet {
        Some(p) => {
            let bar = progress(sources.progress, "ConceptNet assertions");
            let stats = conceptnet::for_each_assertion(p, |a| {
                if a.rel == "/r/RelatedTo" {
                    if let (Some(s), Some(e)) = (conceptnet::english_term(a.start), conceptnet::english_term(a.end)) {
                        add(s, e, &mut m);
                    }
                }
            })?;
            bar.finish_and_clear();
            let rec = file_record(
                "conceptnet",
                "file",
                p,
                "ConceptNet 5.7 assertions",
                &format!("{} lines, {} dirty lines skipped", stats.lines, stats.dirty),
            )?;
            cov.conceptnet = Some(stats);
            rec
        }
        None => {
            for (rel, s, e) in
                conceptnet::parse_edge_table(CONCEPTNET_EDGES_TSV, Path::new("data/conceptnet_edges.tsv"))?
            {
                if rel == "/r/RelatedTo" {
                    if let (Some(s), Some(e)) = (conceptnet::english_term(&s), conceptnet::english_term(&e)) {
                        add(s, e, &mut m);
                    }
                }
            }
            embedded_record(
                "conceptnet",
                "conceptnet_edges.tsv",
                CONCEPTNET_EDGES_TSV,
                "ConceptNet 5.7 (real edge sample)",
                "the full dump is not obtainable here; pass --conceptnet",
            )
        }
    };
    let degree: Vec<usize> = (0..c).map(|i| (0..c).filter(|&j| m.get(0, i, j) > 0.0).count()).collect();
    cov.conceptnet_related_to_edges = degree.iter().sum::<usize>() / 2;
    let fallback =
        if sources.no_wordnet_fallback { vec![0; c] } else { add_wordnet_fallback(&mut m, classes, &degree, wn)? };
    // Each undirected pair is visited once (the mirrored visit sees the edge already set).
    cov.wordnet_fallback_edges = fallback.iter().sum::<usize>() / 2;
    for (k, cc) in cov.classes.iter_mut().enumerate() {
        cc.conceptnet_edges = degree[k];
        cc.wordnet_fallback_edges = fallback[k];
    }
    Ok((m, rec))
}

/// Links each class without a ConceptNet edge (`degree` 0) to the classes its synset is related
/// to (see the module doc); returns the fallback edges per class.
fn add_wordnet_fallback(
    m: &mut Matrix3,
    classes: &[&ClassMapping],
    degree: &[usize],
    wn: &WordNet,
) -> Result<Vec<usize>> {
    let c = classes.len();
    let syn: Vec<SynsetId> = classes.iter().map(|k| synset_of(wn, &k.wordnet)).collect::<Result<_>>()?;
    let mut fallback = vec![0usize; c];
    for i in 0..c {
        for j in 0..c {
            if i == j || (degree[i] > 0 && degree[j] > 0) || m.get(0, i, j) > 0.0 {
                continue;
            }
            let related = syn[i] == syn[j]
                || wn.part_relations(syn[i]).contains(&syn[j])
                || wn.wup_similarity(syn[i], syn[j]).unwrap_or(0.0) >= WORDNET_FALLBACK_WUP;
            if related {
                m.set(0, i, j, 1.0);
                m.set(0, j, i, 1.0);
                fallback[i] += 1;
                fallback[j] += 1;
            }
        }
    }
    Ok(fallback)
}
