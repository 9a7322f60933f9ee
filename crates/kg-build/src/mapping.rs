//! The committed, reviewed name mapping (`data/class_map.tsv`, `data/predicate_map.tsv`): every
//! 3DSSG class (the 160 and RIO27's `fridge`) → WordNet synset, VG150 label, ConceptNet terms;
//! every 3DSSG predicate → WordNet noun/verb synset and VG50 predicates. See the files' headers for
//! how senses were chosen.

use crate::error::{KgError, Result};
use std::path::Path;
use std::sync::OnceLock;

pub const CLASS_MAP_TSV: &str = include_str!("../data/class_map.tsv");
pub const PREDICATE_MAP_TSV: &str = include_str!("../data/predicate_map.tsv");

/// How a class name meets a VG150 label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VgMatch {
    Exact,
    Plural,
    Head,
    Synonym,
    None,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassMapping {
    pub name: String,
    /// NLTK synset name, e.g. `table.n.02`.
    pub wordnet: String,
    pub vg150: Option<String>,
    pub vg_match: VgMatch,
    /// ConceptNet terms (`_` for spaces); the first is the name itself.
    pub conceptnet: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PredicateMapping {
    pub name: String,
    pub wordnet: String,
    pub vg50: Vec<String>,
}

fn rows<'a>(text: &'a str, file: &str, ncols: usize) -> Result<Vec<(usize, Vec<&'a str>)>> {
    let mut out = Vec::new();
    let mut header = true;
    for (i, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        if header {
            header = false;
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != ncols {
            return Err(KgError::parse(
                Path::new(file),
                i + 1,
                format!("expected {ncols} tab-separated columns, found {}", f.len()),
            ));
        }
        out.push((i + 1, f));
    }
    Ok(out)
}

fn opt(s: &str) -> Option<String> {
    (s != "-" && !s.is_empty()).then(|| s.to_string())
}

pub fn parse_class_map(text: &str, file: &str) -> Result<Vec<ClassMapping>> {
    rows(text, file, 5)?
        .into_iter()
        .map(|(line, f)| {
            let vg_match = match f[3] {
                "exact" => VgMatch::Exact,
                "plural" => VgMatch::Plural,
                "head" => VgMatch::Head,
                "synonym" => VgMatch::Synonym,
                "none" => VgMatch::None,
                m => return Err(KgError::parse(Path::new(file), line, format!("unknown vg_match '{m}'"))),
            };
            Ok(ClassMapping {
                name: f[0].to_string(),
                wordnet: f[1].to_string(),
                vg150: opt(f[2]),
                vg_match,
                conceptnet: f[4].split(',').map(str::to_string).collect(),
            })
        })
        .collect()
}

pub fn parse_predicate_map(text: &str, file: &str) -> Result<Vec<PredicateMapping>> {
    Ok(rows(text, file, 3)?
        .into_iter()
        .map(|(_, f)| PredicateMapping {
            name: f[0].to_string(),
            wordnet: f[1].to_string(),
            vg50: f[2].split(',').filter(|s| *s != "-").map(str::to_string).collect(),
        })
        .collect())
}

/// The embedded class table.
pub fn class_table() -> &'static [ClassMapping] {
    static T: OnceLock<Vec<ClassMapping>> = OnceLock::new();
    T.get_or_init(|| parse_class_map(CLASS_MAP_TSV, "class_map.tsv").expect("embedded class map parses (tested)"))
}

/// The embedded predicate table.
pub fn predicate_table() -> &'static [PredicateMapping] {
    static T: OnceLock<Vec<PredicateMapping>> = OnceLock::new();
    T.get_or_init(|| {
        parse_predicate_map(PREDICATE_MAP_TSV, "predicate_map.tsv").expect("embedded predicate map parses (tested)")
    })
}

pub fn class_mapping(name: &str) -> Option<&'static ClassMapping> {
    class_table().iter().find(|c| c.name == name)
}

pub fn predicate_mapping(name: &str) -> Option<&'static PredicateMapping> {
    predicate_table().iter().find(|p| p.name == name)
}

/// The mapping of every class of a setting, in class order (`MissingSource` if one is absent).
pub fn classes_of(setting: ksgn_vocab::Setting) -> Result<Vec<&'static ClassMapping>> {
    setting
        .labels()
        .classes
        .iter()
        .map(|c| {
            class_mapping(c)
                .ok_or_else(|| KgError::Invalid(format!("class '{c}' of {setting} is not in data/class_map.tsv")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_vocab::Setting;

    #[test]
    fn tables_cover_both_settings() {
        for s in [Setting::O160R26, Setting::O27R7] {
            assert_eq!(classes_of(s).unwrap().len(), s.labels().n_classes());
            for p in s.labels().kg_predicate_names().into_iter().skip(1) {
                assert!(predicate_mapping(p).is_some(), "{p}");
            }
        }
        assert_eq!(class_mapping("table").unwrap().wordnet, "table.n.02");
        assert_eq!(class_mapping("books").unwrap().vg_match, VgMatch::Plural);
        assert!(parse_class_map("h\nx\ty\n", "bad.tsv").unwrap_err().to_string().contains("bad.tsv:2"));
    }

    #[test]
    fn every_synset_exists_in_wordnet() {
        let dir = crate::wordnet::default_dir();
        if !dir.join("data.noun").exists() {
            ksgn_plumbing::setup_missing("every_synset_exists_in_wordnet", &dir.display().to_string());
            return;
        }
        let wn = crate::wordnet::WordNet::load(&dir).unwrap();
        for c in class_table() {
            let s = wn.synset(&c.wordnet).unwrap_or_else(|| panic!("{}: {}", c.name, c.wordnet));
            assert_eq!(wn.pos(s), crate::wordnet::Pos::Noun, "{}", c.name);
        }
        for p in predicate_table() {
            let s = wn.synset(&p.wordnet).unwrap_or_else(|| panic!("{}: {}", p.name, p.wordnet));
            // Noun or verb senses only: adverbs/adjectives have no hypernyms
            // (docs/reference-implementations.md §6.3).
            assert!(matches!(wn.pos(s), crate::wordnet::Pos::Noun | crate::wordnet::Pos::Verb), "{}", p.name);
        }
    }
}
