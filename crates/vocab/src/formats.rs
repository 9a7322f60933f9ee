//! Serde records of the 3RScan / 3DSSG JSON files (docs/reference-implementations.md §1.2, §1.4).
//!
//! Readers (`ksgn-pointcloud`) and the synthetic writer (`ksgn-synth`) both use these types, so
//! what is written is exactly what is read. Field names follow the files; unknown fields are
//! ignored on reading (real files carry more than the pipeline needs).

use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

/// Oriented bounding box of a semseg group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obb {
    pub centroid: [f64; 3],
    #[serde(rename = "axesLengths")]
    pub axes_lengths: [f64; 3],
    #[serde(rename = "normalizedAxes")]
    pub normalized_axes: [f64; 9],
}

/// One instance of `semseg.v2.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegGroup {
    pub id: u32,
    #[serde(rename = "objectId")]
    pub object_id: u32,
    pub label: String,
    #[serde(default)]
    pub segments: Vec<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obb: Option<Obb>,
}

/// `semseg.v2.json` of one scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SemSeg {
    #[serde(rename = "scan_id", default)]
    pub scan_id: String,
    #[serde(rename = "segGroups")]
    pub seg_groups: Vec<SegGroup>,
}

/// One object of 3DSSG `objects.json` (ids are strings in the real file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectRecord {
    pub id: String,
    pub global_id: String,
    pub label: String,
    #[serde(default)]
    pub ply_color: String,
    #[serde(default)]
    pub nyu40: String,
    #[serde(default)]
    pub eigen13: String,
    #[serde(default)]
    pub rio27: String,
    #[serde(default)]
    pub attributes: BTreeMap<String, Vec<String>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanObjects {
    pub scan: String,
    pub objects: Vec<ObjectRecord>,
}

/// 3DSSG `objects.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectsFile {
    pub scans: Vec<ScanObjects>,
}

/// `[subject_id, object_id, predicate_id, predicate_name]`. Ids may be numbers or numeric strings
/// in public files; both are accepted and numbers are written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RelationshipTuple(pub u32, pub u32, pub u8, pub String);

impl RelationshipTuple {
    pub fn subject(&self) -> u32 {
        self.0
    }
    pub fn object(&self) -> u32 {
        self.1
    }
    pub fn predicate_id(&self) -> u8 {
        self.2
    }
    pub fn predicate_name(&self) -> &str {
        &self.3
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum NumOrString {
    Num(u64),
    Str(String),
}

impl NumOrString {
    fn get<E: serde::de::Error>(self, what: &str) -> Result<u64, E> {
        match self {
            NumOrString::Num(n) => Ok(n),
            NumOrString::Str(s) => {
                s.trim().parse().map_err(|_| E::custom(format!("{what} '{s}' is not a non-negative integer")))
            }
        }
    }
}

impl<'de> Deserialize<'de> for RelationshipTuple {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let (s, o, p, name): (NumOrString, NumOrString, NumOrString, String) = Deserialize::deserialize(d)?;
        let s =
            u32::try_from(s.get::<D::Error>("subject id")?).map_err(|_| D::Error::custom("subject id too large"))?;
        let o = u32::try_from(o.get::<D::Error>("object id")?).map_err(|_| D::Error::custom("object id too large"))?;
        let p =
            u8::try_from(p.get::<D::Error>("predicate id")?).map_err(|_| D::Error::custom("predicate id too large"))?;
        Ok(RelationshipTuple(s, o, p, name))
    }
}

/// One scan (full file) or one sub-graph "split" (3DSSG_subset files) of `relationships*.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanRelationships {
    pub scan: String,
    /// Sub-graph number in the 3DSSG_subset files; absent in the full file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<u32>,
    /// Object id → 3RScan label (3DSSG_subset files); absent in the full file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objects: Option<BTreeMap<String, String>>,
    pub relationships: Vec<RelationshipTuple>,
}

/// 3DSSG `relationships.json` / `relationships_{train,validation}.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelationshipsFile {
    pub scans: Vec<ScanRelationships>,
}

/// One rescan entry of `3RScan.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rescan {
    pub reference: String,
    /// Row-major read of 16 floats (docs/reference-implementations.md §2.1: p' = [x y z 1] · M).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transform: Option<[f64; 16]>,
}

/// One scene (reference scan and its rescans) of `3RScan.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntry {
    pub reference: String,
    /// `train`, `validation` or `test`.
    #[serde(rename = "type")]
    pub split: String,
    #[serde(default)]
    pub scans: Vec<Rescan>,
}

/// `3RScan.json`: the scene list.
pub type ScenesFile = Vec<SceneEntry>;

/// Dataset splits of the project (3DSSG's proportions: train, validation, test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Validation,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Validation, Split::Test];
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
        }
    }
    /// Name of the split file (`train_scans.txt`, …) in a dataset root.
    pub fn scans_file(self) -> String {
        format!("{}_scans.txt", self.name())
    }
}

/// Per-scan file names inside `<root>/<scan_id>/`.
pub const PLY_FILE: &str = "labels.instances.annotated.v2.ply";
pub const SEMSEG_FILE: &str = "semseg.v2.json";
/// Dataset-level file names in `<root>/`.
pub const OBJECTS_FILE: &str = "objects.json";
pub const RELATIONSHIPS_FILE: &str = "relationships.json";
pub const SCENES_FILE: &str = "3RScan.json";
pub const CLASSES_FILE: &str = "classes.txt";
pub const PREDICATES_FILE: &str = "relationships.txt";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subset_file_roundtrip_and_string_ids() {
        let text = r#"{"scans": [{"scan": "ab83", "split": 1, "objects": {"1": "floor", "6": "toilet"},
            "relationships": [[6, 1, 15, "standing on"], ["6", "1", "6", "close by"]]}]}"#;
        let f: RelationshipsFile = serde_json::from_str(text).unwrap();
        let r = &f.scans[0].relationships;
        assert_eq!(r[0], RelationshipTuple(6, 1, 15, "standing on".into()));
        assert_eq!(r[1].predicate_id(), 6);
        let back: RelationshipsFile = serde_json::from_str(&serde_json::to_string(&f).unwrap()).unwrap();
        assert_eq!(back, f);
        assert!(serde_json::from_str::<RelationshipsFile>(
            r#"{"scans":[{"scan":"a","relationships":[[1,"x",2,"left"]]}]}"#
        )
        .is_err());
    }
}
