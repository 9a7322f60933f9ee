//! `ksgn check-data`: what a 3RScan + 3DSSG download holds, checked before anything trains.
//!
//! It reads what prep reads (the split lists or `3RScan.json`, the relationships files) and looks
//! for every listed scan's folder, PLY and semseg file, without parsing the scans. Problems are
//! what prep would refuse or silently skip: a listed scan without its folder or files, a scan
//! with relationships in no split, a split without annotations. The split sizes are compared
//! with the published 3DSSG ones (1,178 train / 157 validation scans, Wald et al. 2020), which a
//! partial download or another dataset differs from: said, not an error. 3RScan publishes no
//! per-file checksums, so none are checked.

use crate::cache::{list_scans, relationships_files, rescans, DatasetRoots, SUBSET_FILES};
use crate::readers::read_relationships;
use crate::PrepError;
use ksgn_vocab::formats::{Split, PLY_FILE, RELATIONSHIPS_FILE, SEMSEG_FILE};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::PathBuf;

/// The published 3DSSG split sizes (scans with scene-graph annotations).
pub const PUBLISHED_3DSSG: [(Split, usize); 2] = [(Split::Train, 1178), (Split::Validation, 157)];

/// How many examples of each problem the report names.
const EXAMPLES: usize = 5;

/// One split of the check.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SplitCheck {
    pub listed: usize,
    pub with_folder: usize,
    pub with_ply: usize,
    pub with_semseg: usize,
    /// Listed scans with at least one relationship.
    pub annotated: usize,
    pub relationships: usize,
    /// Listed scans that are rescans in `3RScan.json`.
    pub rescans: usize,
}

/// The whole check; [`DataCheck::problems`] empty means prep will find what the files promise.
#[derive(Debug, Clone, Serialize)]
pub struct DataCheck {
    pub scans_root: PathBuf,
    pub annotations_root: PathBuf,
    /// The files read: split lists or `3RScan.json`, relationships files.
    pub files: Vec<PathBuf>,
    pub splits: BTreeMap<String, SplitCheck>,
    /// Scans with relationships that no split lists.
    pub annotated_unlisted: usize,
    /// Each problem with up to [`EXAMPLES`] scan ids.
    pub problems: Vec<String>,
    /// Differences from the published 3DSSG sizes (information).
    pub notes: Vec<String>,
    /// Per listed scan: its split, whether its files are there, its relationship count.
    pub scans: Vec<ScanCheck>,
}

/// One listed scan of the check (`--json` carries them all).
#[derive(Debug, Clone, Serialize)]
pub struct ScanCheck {
    pub scan: String,
    pub split: String,
    pub files: bool,
    pub rescan: bool,
    pub relationships: usize,
}

/// Checks the download under `roots`. Unreadable or malformed listing and relationships files
/// are errors (with file and position, as prep reports them); everything else is a finding.
pub fn check_data(roots: &DatasetRoots) -> Result<DataCheck, PrepError> {
    let scans = list_scans(roots)?;
    let mut files: Vec<PathBuf> =
        Split::ALL.iter().map(|s| roots.annotations.join(s.scans_file())).filter(|p| p.exists()).collect();
    if roots.scenes_file().exists() {
        files.push(roots.scenes_file());
    }
    let rescans = rescans(roots)?;
    let rel_files = relationships_files(roots);
    let mut problems = Vec::new();
    if rel_files.is_empty() {
        problems.push(format!(
            "no {RELATIONSHIPS_FILE} (nor {}) in {}",
            SUBSET_FILES.join(", "),
            roots.annotations.display()
        ));
    }
    let mut per_scan: BTreeMap<String, usize> = BTreeMap::new();
    for f in &rel_files {
        for entry in read_relationships(f)?.scans {
            *per_scan.entry(entry.scan).or_default() += entry.relationships.len();
        }
    }
    files.extend(rel_files);

    let mut splits: BTreeMap<String, SplitCheck> = BTreeMap::new();
    let mut missing: BTreeMap<&'static str, Vec<String>> = BTreeMap::new();
    let listed: BTreeSet<&str> = scans.iter().map(|(_, id)| id.as_str()).collect();
    let mut per_scan_checks = Vec::with_capacity(scans.len());
    for (split, id) in &scans {
        let c = splits.entry(split.name().to_string()).or_default();
        c.listed += 1;
        let dir = roots.scans.join(id);
        let mut have = |ok: bool, count: &mut usize, what: &'static str| {
            if ok {
                *count += 1;
            } else {
                missing.entry(what).or_default().push(id.clone());
            }
            ok
        };
        if have(dir.is_dir(), &mut c.with_folder, "scan folder") {
            have(dir.join(PLY_FILE).is_file(), &mut c.with_ply, PLY_FILE);
            have(dir.join(SEMSEG_FILE).is_file(), &mut c.with_semseg, SEMSEG_FILE);
        }
        if let Some(&n) = per_scan.get(id).filter(|&&n| n > 0) {
            c.annotated += 1;
            c.relationships += n;
        }
        if rescans.contains_key(id) {
            c.rescans += 1;
        }
        per_scan_checks.push(ScanCheck {
            scan: id.clone(),
            split: split.name().to_string(),
            files: dir.join(PLY_FILE).is_file() && dir.join(SEMSEG_FILE).is_file(),
            rescan: rescans.contains_key(id),
            relationships: per_scan.get(id).copied().unwrap_or(0),
        });
    }
    for (what, ids) in &missing {
        problems.push(format!(
            "{} listed scan(s) without {what} under {}: {}{}",
            ids.len(),
            roots.scans.display(),
            ids.iter().take(EXAMPLES).cloned().collect::<Vec<_>>().join(", "),
            if ids.len() > EXAMPLES { ", …" } else { "" }
        ));
    }
    let unlisted: Vec<&String> = per_scan.keys().filter(|id| !listed.contains(id.as_str())).collect();
    if !unlisted.is_empty() {
        problems.push(format!(
            "{} scan(s) have relationships but no split lists them (prep ignores them): {}{}",
            unlisted.len(),
            unlisted.iter().take(EXAMPLES).map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
            if unlisted.len() > EXAMPLES { ", …" } else { "" }
        ));
    }
    for split in [Split::Train, Split::Validation] {
        if splits.get(split.name()).is_none_or(|c| c.annotated == 0) {
            problems.push(format!(
                "the {} split has no annotated scan (training needs both train and validation)",
                split.name()
            ));
        }
    }
    let mut notes = Vec::new();
    for (split, published) in PUBLISHED_3DSSG {
        let found = splits.get(split.name()).map_or(0, |c| c.annotated);
        if found != published {
            notes.push(format!(
                "{}: {found} annotated scans, the published 3DSSG split has {published} (a partial download or another dataset)",
                split.name()
            ));
        }
    }
    if splits.get(Split::Test.name()).is_none_or(|c| c.annotated == 0) {
        notes.push("test: no annotated scan (3DSSG publishes no test annotations; evaluate with --split val)".into());
    }
    Ok(DataCheck {
        scans_root: roots.scans.clone(),
        annotations_root: roots.annotations.clone(),
        files,
        splits,
        annotated_unlisted: unlisted.len(),
        problems,
        notes,
        scans: per_scan_checks,
    })
}

impl fmt::Display for DataCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scans: {}", self.scans_root.display())?;
        writeln!(f, "annotations: {}", self.annotations_root.display())?;
        for file in &self.files {
            writeln!(f, "read: {}", file.display())?;
        }
        writeln!(f, "split        listed  folder     ply  semseg  annotated  relationships  rescans")?;
        for split in Split::ALL {
            let c = self.splits.get(split.name()).cloned().unwrap_or_default();
            writeln!(
                f,
                "{:<10} {:>8} {:>7} {:>7} {:>7} {:>10} {:>14} {:>8}",
                split.name(),
                c.listed,
                c.with_folder,
                c.with_ply,
                c.with_semseg,
                c.annotated,
                c.relationships,
                c.rescans
            )?;
        }
        for n in &self.notes {
            writeln!(f, "note: {n}")?;
        }
        for p in &self.problems {
            writeln!(f, "problem: {p}")?;
        }
        if self.problems.is_empty() {
            writeln!(f, "ok: every listed scan has its folder, PLY and semseg file")?;
        }
        Ok(())
    }
}
