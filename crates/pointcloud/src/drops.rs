//! Dropped input records, each named where it is: a vertex with a NaN / infinite coordinate, a
//! relationship tuple that contradicts itself or its scan. Prep keeps the counts in its summary
//! ([`crate::prep::ScanSkips`]) and every record in `prep-report.json` in the cache folder
//! ([`REPORT_FILE`]); [`DropPolicy`] decides which drops refuse the run.
//!
//! Only defects of the input are dropped records: what a setting leaves out by design (labels
//! and predicates outside it, objects with too few points, the caps) is counted in the summary
//! and named in the report's `left_out` ([`LeftOutRecord`]: scan, object, file position), but
//! never refused, or `--strict` could never pass on valid data.

use crate::ply::{NonFiniteVertex, PlyPosition};
use ksgn_vocab::formats::RelationshipTuple;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// The report of every dropped record, written next to the samples of a cache.
pub const REPORT_FILE: &str = "prep-report.json";

/// Why an input record was left out. Only defects of the input are records; what the setting
/// leaves out by design (labels, predicates outside it, caps) stays a count in [`ScanSkips`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DropKind {
    /// A vertex with a NaN / infinite coordinate.
    NonFiniteVertex,
    /// A relationship whose predicate id does not name its predicate; `id_names` is what the id
    /// stands for (`None`: no predicate has this id).
    PredicateIdMismatch { id_names: Option<String> },
    /// A relationship from an object to itself.
    SelfRelationship,
    /// A relationship naming an object id the scan does not have.
    MissingObject { object_id: u32 },
}

impl fmt::Display for DropKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DropKind::NonFiniteVertex => f.write_str("non-finite coordinate"),
            DropKind::PredicateIdMismatch { id_names: Some(n) } => write!(f, "predicate id names \"{n}\""),
            DropKind::PredicateIdMismatch { id_names: None } => f.write_str("predicate id names no predicate"),
            DropKind::SelfRelationship => f.write_str("subject = object"),
            DropKind::MissingObject { object_id } => write!(f, "object {object_id} is not in the scan"),
        }
    }
}

/// A relationship tuple left out as a defect: its index in the tuples filtered, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RelationshipDrop {
    pub index: usize,
    pub kind: DropKind,
}

/// The defects of one scan folder, before they are named by file and position (`cache` knows the
/// file each relationship came from).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ScanDrops {
    pub nonfinite_vertices: Vec<NonFiniteVertex>,
    pub relationships: Vec<RelationshipDrop>,
    /// What the setting left out of the scan (each a count of [`crate::prep::ScanSkips`]).
    pub left_out: Vec<LeftOut>,
}

/// Why something counted in [`crate::prep::ScanSkips`] was left out by design (not a defect).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum LeftOutKind {
    /// A PLY instance without a semseg.v2.json entry.
    ObjectWithoutSemseg,
    /// An instance whose 3RScan label has no class in the setting.
    ObjectLabelOutsideSetting { label: String },
    /// An instance with fewer vertices than `min_object_points`.
    ObjectTooFewPoints { points: usize, min_points: usize },
    /// A semseg entry with no vertex in the PLY.
    SemsegObjectWithoutPoints { label: String },
    /// A relationship whose predicate is not an output of the setting.
    PredicateOutsideSetting,
    /// A relationship naming an object of the scan that is not a node (`object_id`).
    ObjectNotNode,
    /// A relationship repeating an earlier one of the scan (on the same nodes and predicate).
    DuplicateRelationship,
    /// A ground-truth triplet whose pair is not a candidate edge (kept in the ground truth).
    TripletNotCandidate { subject: u32, object: u32, predicate: String },
    /// Vertices removed by `max_points_per_scan`.
    VerticesOverCap { count: usize },
    /// Directed candidate edges removed by `max_edges_per_scan`.
    EdgesOverCap { count: usize },
    /// The scan has no entry in the relationships files (no ground-truth predicates).
    NoRelationshipsEntry,
}

/// One thing a scan's preparation left out by design, before it is named by file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeftOut {
    pub kind: LeftOutKind,
    /// The object concerned (a relationship's: its subject, or the end that is not a node).
    pub object_id: Option<u32>,
    /// A relationship's index in the scan's tuples.
    pub tuple: Option<usize>,
}

impl LeftOut {
    pub fn object(kind: LeftOutKind, object_id: u32) -> LeftOut {
        LeftOut { kind, object_id: Some(object_id), tuple: None }
    }

    pub fn relationship(kind: LeftOutKind, object_id: u32, tuple: usize) -> LeftOut {
        LeftOut { kind, object_id: Some(object_id), tuple: Some(tuple) }
    }

    pub fn scan(kind: LeftOutKind) -> LeftOut {
        LeftOut { kind, object_id: None, tuple: None }
    }
}

/// A [`LeftOut`] in `prep-report.json`: the scan, the object, and for a relationship its file,
/// position and values.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeftOutRecord {
    pub scan: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_id: Option<u32>,
    #[serde(flatten)]
    pub kind: LeftOutKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<RecordPosition>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relationship: Option<RelationshipValues>,
}

/// Where a dropped record is in its file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordPosition {
    /// The 0-based index of a PLY vertex, and its line (ascii) or byte offset (binary).
    Vertex { index: usize, at: PlyPosition },
    /// `scans[entry].relationships[index]` of a relationships file (0-based array indices).
    Relationship { entry: usize, index: usize },
}

impl fmt::Display for RecordPosition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordPosition::Vertex { index, at } => write!(f, "vertex {index} ({at})"),
            RecordPosition::Relationship { entry, index } => write!(f, "scans[{entry}].relationships[{index}]"),
        }
    }
}

/// A relationship tuple's values, named (the file's `[subject, object, predicate id, name]`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RelationshipValues {
    pub subject: u32,
    pub object: u32,
    pub predicate_id: u8,
    pub predicate_name: String,
}

impl From<&RelationshipTuple> for RelationshipValues {
    fn from(t: &RelationshipTuple) -> Self {
        RelationshipValues {
            subject: t.subject(),
            object: t.object(),
            predicate_id: t.predicate_id(),
            predicate_name: t.predicate_name().to_string(),
        }
    }
}

/// What was done with a dropped record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropAction {
    /// Left out; its scan was used.
    Dropped,
    /// Its scan was not used at all (for another reason, e.g. fewer than 2 objects).
    ScanSkipped,
}

/// One dropped input record, named where it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DroppedRecord {
    pub file: PathBuf,
    pub scan: String,
    pub position: RecordPosition,
    #[serde(flatten)]
    pub kind: DropKind,
    /// The tuple, for a relationship.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relationship: Option<RelationshipValues>,
    pub action: DropAction,
}

impl fmt::Display for DroppedRecord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: scan {}: {}", self.file.display(), self.scan, self.position)?;
        if let Some(r) = &self.relationship {
            write!(f, " [{}, {}, {}, \"{}\"]", r.subject, r.object, r.predicate_id, r.predicate_name)?;
        }
        let action = match self.action {
            DropAction::Dropped => "dropped",
            DropAction::ScanSkipped => "scan skipped",
        };
        write!(f, ": {}; {action}", self.kind)
    }
}

/// A scan that lost more than half of its relationships to defects.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LossyScan {
    pub scan: String,
    /// Relationships dropped as defects, of `total` listed for the scan.
    pub lost: usize,
    pub total: usize,
    pub first: DroppedRecord,
}

impl LossyScan {
    /// The scan's loss when it is more than half of its relationships.
    pub fn of(scan: &str, lost: usize, total: usize, first: Option<&DroppedRecord>) -> Option<LossyScan> {
        let first = first?;
        (2 * lost > total).then(|| LossyScan { scan: scan.to_string(), lost, total, first: first.clone() })
    }
}

/// Which drops refuse a prep run. Not part of the cache key: a cache built with drops allowed
/// is checked again under the policy of each run that reuses it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropPolicy {
    /// Any dropped record is an error.
    pub strict: bool,
    /// Accept scans that lose more than half of their relationships (refused by default: such a
    /// scan is usually a file of another label set, e.g. the full 40-predicate 3DSSG release).
    pub allow_lossy: bool,
}

/// `prep-report.json`: every dropped record, in scan order, then file position; every lossy
/// scan; and everything the setting left out of the scans used, in scan order.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PrepReport {
    pub dropped: Vec<DroppedRecord>,
    pub lossy_scans: Vec<LossyScan>,
    #[serde(default)]
    pub left_out: Vec<LeftOutRecord>,
}
