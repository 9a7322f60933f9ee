//! Readers of the 3RScan / 3DSSG JSON and text files (docs/reference-implementations.md §1.2, §1.4)
//! into the serde records of [`ksgn_vocab::formats`]. Errors name the file and the JSON
//! line/column.

use ksgn_vocab::formats::{ObjectsFile, RelationshipsFile, ScenesFile, SemSeg, Split};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{}", file.display())]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{}:{line}:{column}: {msg}", file.display())]
    Json { file: PathBuf, line: usize, column: usize, msg: String },
    #[error("{}:{line}: {msg}", file.display())]
    Text { file: PathBuf, line: usize, msg: String },
    /// An id that must be unique (an objectId in semseg.v2.json, an object id within a scan of
    /// objects.json) appears twice; `record` is the 0-based index of the repeat in its list.
    #[error("{}: scan {scan}: {what} {id} appears twice (record {first} and record {record})", file.display())]
    DuplicateId { file: PathBuf, scan: String, what: &'static str, id: String, first: usize, record: usize },
    /// A scan in two places of the split files or of `3RScan.json`: it would belong to whichever
    /// was read last.
    #[error("scan {scan} is listed twice: {first} and {second}")]
    DuplicateScan { scan: String, first: Listing, second: Listing },
}

/// Where a scan is listed: a line of a split file, or an entry of `3RScan.json` (its reference
/// or one of its rescans).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Listing {
    pub file: PathBuf,
    pub at: ListedAt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ListedAt {
    /// 1-based line of a split file.
    Line(usize),
    /// `[entry].reference` of `3RScan.json`.
    Reference(usize),
    /// `[entry].scans[rescan].reference` of `3RScan.json`.
    Rescan(usize, usize),
}

impl std::fmt::Display for Listing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let file = self.file.display();
        match self.at {
            ListedAt::Line(line) => write!(f, "{file}:{line}"),
            ListedAt::Reference(i) => write!(f, "{file} [{i}].reference"),
            ListedAt::Rescan(i, j) => write!(f, "{file} [{i}].scans[{j}].reference"),
        }
    }
}

/// A scan id and where it is listed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ListedScan {
    pub id: String,
    pub listing: Listing,
}

/// Refuses the first scan listed twice among `scans`, naming both places.
pub fn check_listed_once<'a>(scans: impl IntoIterator<Item = &'a ListedScan>) -> Result<(), ReadError> {
    let mut seen: std::collections::HashMap<&str, &Listing> = std::collections::HashMap::new();
    for s in scans {
        if let Some(first) = seen.insert(&s.id, &s.listing) {
            return Err(ReadError::DuplicateScan {
                scan: s.id.clone(),
                first: first.clone(),
                second: s.listing.clone(),
            });
        }
    }
    Ok(())
}

/// The first repeated id of `ids` as `(id, first index, repeat index)`.
fn first_duplicate<T: std::hash::Hash + Eq + Clone>(ids: impl IntoIterator<Item = T>) -> Option<(T, usize, usize)> {
    let mut seen = std::collections::HashMap::new();
    for (i, id) in ids.into_iter().enumerate() {
        if let Some(&first) = seen.get(&id) {
            return Some((id, first, i));
        }
        seen.insert(id, i);
    }
    None
}

/// Reads any JSON file into `T`, wrapping serde errors with the file and line/column.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io { file: path.to_path_buf(), source })?;
    parse_json(&bytes, path)
}

/// Parses JSON held in memory; `path` only names the source in errors.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T, ReadError> {
    serde_json::from_slice(bytes).map_err(|e| ReadError::Json {
        file: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        msg: e.to_string(),
    })
}

/// `<scan>/semseg.v2.json`. A repeated `objectId` is an error (two labels for one instance).
pub fn read_semseg(path: &Path) -> Result<SemSeg, ReadError> {
    let s: SemSeg = read_json(path)?;
    if let Some((id, first, record)) = first_duplicate(s.seg_groups.iter().map(|g| g.object_id)) {
        return Err(ReadError::DuplicateId {
            file: path.to_path_buf(),
            scan: s.scan_id.clone(),
            what: "segGroups objectId",
            id: id.to_string(),
            first,
            record,
        });
    }
    Ok(s)
}

/// 3DSSG `objects.json`. A repeated object id within one scan is an error.
pub fn read_objects(path: &Path) -> Result<ObjectsFile, ReadError> {
    let f: ObjectsFile = read_json(path)?;
    for scan in &f.scans {
        if let Some((id, first, record)) = first_duplicate(scan.objects.iter().map(|o| o.id.trim())) {
            return Err(ReadError::DuplicateId {
                file: path.to_path_buf(),
                scan: scan.scan.clone(),
                what: "object id",
                id: id.to_string(),
                first,
                record,
            });
        }
    }
    Ok(f)
}

/// 3DSSG `relationships.json` (full) or a 3DSSG_subset `relationships_{train,validation}.json`.
pub fn read_relationships(path: &Path) -> Result<RelationshipsFile, ReadError> {
    read_json(path)
}

/// `3RScan.json`.
pub fn read_scenes(path: &Path) -> Result<ScenesFile, ReadError> {
    read_json(path)
}

/// A split file (`train_scans.txt`, …): one scan id per line; blank lines and `#` comments
/// ignored. A scan listed twice is an error.
pub fn read_split_file(path: &Path) -> Result<Vec<ListedScan>, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io { file: path.to_path_buf(), source })?;
    let mut ids = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if l.split_ascii_whitespace().count() != 1 {
            return Err(ReadError::Text {
                file: path.to_path_buf(),
                line: i + 1,
                msg: format!("expected one scan id, got '{l}'"),
            });
        }
        ids.push(ListedScan {
            id: l.to_string(),
            listing: Listing { file: path.to_path_buf(), at: ListedAt::Line(i + 1) },
        });
    }
    check_listed_once(&ids)?;
    Ok(ids)
}

/// Split of every scan (references and rescans) of `3RScan.json` (read from `path`) by its
/// scene's type (`train` / `validation` / `test`; other types are ignored). A scan listed twice
/// (as two references, a reference and a rescan, or under two scenes) is an error.
pub fn splits_from_scenes(scenes: &ScenesFile, path: &Path) -> Result<Vec<(Split, ListedScan)>, ReadError> {
    let mut out = Vec::new();
    let listed = |id: &str, at| ListedScan { id: id.to_string(), listing: Listing { file: path.to_path_buf(), at } };
    for (i, scene) in scenes.iter().enumerate() {
        let split = match scene.split.as_str() {
            "train" => Split::Train,
            "validation" | "val" => Split::Validation,
            "test" => Split::Test,
            _ => continue,
        };
        out.push((split, listed(&scene.reference, ListedAt::Reference(i))));
        for (j, r) in scene.scans.iter().enumerate() {
            out.push((split, listed(&r.reference, ListedAt::Rescan(i, j))));
        }
    }
    check_listed_once(out.iter().map(|(_, s)| s))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_errors_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("semseg.v2.json");
        std::fs::write(&p, "{\"scan_id\": \"a\",\n \"segGroups\": [ {\"id\": 1, \"objectId\": 1, \"label\": 5} ]}")
            .unwrap();
        let e = read_semseg(&p).unwrap_err().to_string();
        assert!(e.contains("semseg.v2.json:2:"), "{e}");
        std::fs::write(&p, "{\"scan_id\": \"a\", \"segGroups\": [").unwrap();
        let e = read_semseg(&p).unwrap_err().to_string();
        assert!(e.contains("semseg.v2.json:1:"), "{e}");
        std::fs::write(&p, r#"{"scan_id": "a", "segGroups": [{"id": 1, "objectId": 3, "label": "x"}, {"id": 2, "objectId": 3, "label": "y"}]}"#).unwrap();
        let e = read_semseg(&p).unwrap_err().to_string();
        assert!(e.contains("semseg.v2.json") && e.contains("objectId 3") && e.contains("record 1"), "{e}");
        let o = dir.path().join("objects.json");
        std::fs::write(&o, r#"{"scans": [{"scan": "s", "objects": [{"id": "1", "global_id": "1", "label": "a"}, {"id": "2", "global_id": "2", "label": "b"}]},
            {"scan": "t", "objects": [{"id": "4", "global_id": "1", "label": "a"}, {"id": "4", "global_id": "2", "label": "b"}]}]}"#).unwrap();
        let e = read_objects(&o).unwrap_err().to_string();
        assert!(e.contains("objects.json") && e.contains("scan t") && e.contains("object id 4"), "{e}");
        let missing = dir.path().join("nope.json");
        assert!(read_objects(&missing).unwrap_err().to_string().contains("nope.json"));
    }

    #[test]
    fn objects_and_full_relationships_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("objects.json");
        std::fs::write(
            &p,
            r##"{"scans": [{"scan": "s", "objects": [{"id": "1", "global_id": "6", "label": "floor",
            "ply_color": "#aec7e8", "attributes": {"color": ["grey"]}, "affordances": ["walking on"]}]}]}"##,
        )
        .unwrap();
        let o = read_objects(&p).unwrap();
        assert_eq!(o.scans[0].objects[0].label, "floor");
        let r = dir.path().join("relationships.json");
        std::fs::write(&r, r#"{"scans": [{"scan": "s", "relationships": [[2, 1, 1, "supported by"]]}]}"#).unwrap();
        let f = read_relationships(&r).unwrap();
        assert_eq!(f.scans[0].relationships[0].predicate_id(), 1);
        assert!(f.scans[0].split.is_none());
    }

    #[test]
    fn scenes_and_split_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("3RScan.json");
        std::fs::write(
            &p,
            r#"[{"reference": "r1", "type": "train", "ambiguity": [], "scans": [{"reference": "s1", "transform": [1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]}]},
                {"reference": "r2", "type": "validation", "scans": []}, {"reference": "r3", "type": "test"}]"#,
        )
        .unwrap();
        let s: Vec<(Split, String)> =
            splits_from_scenes(&read_scenes(&p).unwrap(), &p).unwrap().into_iter().map(|(s, l)| (s, l.id)).collect();
        let want = [(Split::Train, "r1"), (Split::Train, "s1"), (Split::Validation, "r2"), (Split::Test, "r3")];
        assert_eq!(s, want.map(|(s, id)| (s, id.to_string())));
        let t = dir.path().join("train_scans.txt");
        std::fs::write(&t, "a\n\n# c\n b \n").unwrap();
        let ids: Vec<(String, String)> =
            read_split_file(&t).unwrap().into_iter().map(|l| (l.id, l.listing.to_string())).collect();
        let at = |line| format!("{}:{line}", t.display());
        assert_eq!(ids, [("a".to_string(), at(1)), ("b".to_string(), at(4))]);
        std::fs::write(&t, "a\nb c\n").unwrap();
        assert!(read_split_file(&t).unwrap_err().to_string().contains("train_scans.txt:2"));
    }

    /// A scan listed twice in one split file, or twice in 3RScan.json (two references, a
    /// reference and a rescan, under two types): the file, both positions and the scan.
    #[test]
    fn a_scan_listed_twice_is_named_with_both_places() {
        let dir = tempfile::tempdir().unwrap();
        let t = dir.path().join("train_scans.txt");
        std::fs::write(&t, "a\nb\n\na\n").unwrap();
        let e = read_split_file(&t).unwrap_err();
        assert!(matches!(&e, ReadError::DuplicateScan { scan, .. } if scan == "a"), "{e}");
        let want = format!("scan a is listed twice: {0}:1 and {0}:4", t.display());
        assert_eq!(e.to_string(), want);

        let p = dir.path().join("3RScan.json");
        let scenes = |json: &str| {
            std::fs::write(&p, json).unwrap();
            splits_from_scenes(&read_scenes(&p).unwrap(), &p).unwrap_err().to_string()
        };
        let f = p.display();
        let e = scenes(
            r#"[{"reference": "r1", "type": "train", "scans": [{"reference": "s1"}]},
                          {"reference": "r2", "type": "test", "scans": [{"reference": "x"}, {"reference": "r1"}]}]"#,
        );
        assert_eq!(e, format!("scan r1 is listed twice: {f} [0].reference and {f} [1].scans[1].reference"));
        let e = scenes(r#"[{"reference": "r1", "type": "train"}, {"reference": "r1", "type": "validation"}]"#);
        assert_eq!(e, format!("scan r1 is listed twice: {f} [0].reference and {f} [1].reference"));
        let e = scenes(r#"[{"reference": "r1", "type": "train", "scans": [{"reference": "s"}, {"reference": "s"}]}]"#);
        assert_eq!(e, format!("scan s is listed twice: {f} [0].scans[0].reference and {f} [0].scans[1].reference"));
    }
}
