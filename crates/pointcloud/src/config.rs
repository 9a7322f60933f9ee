//! How a scan becomes a sample: [`PrepConfig`] (the experiment's settings, part of the cache
//! key), its [`EdgeRule`], and the machine's [`ResourceLimits`] (never part of the key).

use crate::PrepError;
use ksgn_vocab::Setting;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt;
use std::str::FromStr;

/// Candidate-edge rule between two objects.
///
/// Two spellings, each fixed by a format: [`FromStr`] / [`Display`](fmt::Display) spell the rule's
/// name (`distance`, `bbox`: the command line and messages; the distance is a number of its own,
/// see [`EdgeRule::with_metres`]), serde spells the saved configuration (`rule = "distance"`,
/// `"b_box_overlap"`), which is part of [`PrepConfig::hash`] and so stays as it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum EdgeRule {
    /// The paper's rule: minimum point-to-point distance between the objects below `max_m` metres.
    Distance { max_m: f32 },
    /// 3DSSG's rule (docs/reference-implementations.md §2.2): the objects' AABBs, each grown by
    /// `margin_m` on every side, overlap.
    BBoxOverlap { margin_m: f32 },
}

impl Default for EdgeRule {
    fn default() -> Self {
        EdgeRule::Distance { max_m: 0.5 }
    }
}

impl EdgeRule {
    /// Every rule's name, in declaration order.
    pub const NAMES: [&'static str; 2] = ["distance", "bbox"];

    /// The name [`FromStr`] reads and [`Display`](fmt::Display) writes.
    pub fn name(&self) -> &'static str {
        match self {
            EdgeRule::Distance { .. } => Self::NAMES[0],
            EdgeRule::BBoxOverlap { .. } => Self::NAMES[1],
        }
    }

    /// The rule's distance in metres: `max_m` or `margin_m`.
    pub fn metres(&self) -> f32 {
        match *self {
            EdgeRule::Distance { max_m } => max_m,
            EdgeRule::BBoxOverlap { margin_m } => margin_m,
        }
    }

    /// The same rule at `m` metres.
    pub fn with_metres(self, m: f32) -> EdgeRule {
        match self {
            EdgeRule::Distance { .. } => EdgeRule::Distance { max_m: m },
            EdgeRule::BBoxOverlap { .. } => EdgeRule::BBoxOverlap { margin_m: m },
        }
    }
}

/// A name that is none of [`EdgeRule::NAMES`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown edge rule '{0}' (valid: distance, bbox)")]
pub struct UnknownEdgeRule(pub String);

/// The rule of that name at 0.5 m (both rules' usual distance).
impl FromStr for EdgeRule {
    type Err = UnknownEdgeRule;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "distance" => Ok(EdgeRule::Distance { max_m: 0.5 }),
            "bbox" => Ok(EdgeRule::BBoxOverlap { margin_m: 0.5 }),
            _ => Err(UnknownEdgeRule(s.to_string())),
        }
    }
}

impl fmt::Display for EdgeRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Caps that bound the memory of preparing one scan (and of predicting on it). A scan over a cap
/// is refused with [`PrepError::Limit`], naming the scan, the count and the flag that raises the
/// cap. They are properties of the machine, not of the experiment: never saved in a config nor
/// part of the cache key. The defaults admit every 3RScan scan with a wide margin (the largest
/// has well under 1.5 M vertices and 200 objects); BENCHMARKS.md gives the peak memory of a 1 M
/// vertex, 300 object, 5,310 edge scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResourceLimits {
    /// Vertices of a scan's PLY (checked on its header, before the body is parsed).
    pub max_vertices: usize,
    /// Objects (nodes) of a scan.
    pub max_objects: usize,
    /// Directed candidate edges of a scan (after `max_edges_per_scan` subsampling).
    pub max_edges: usize,
}

impl Default for ResourceLimits {
    fn default() -> Self {
        ResourceLimits { max_vertices: 20_000_000, max_objects: 2_000, max_edges: 50_000 }
    }
}

impl ResourceLimits {
    /// Refuses `n` objects over the cap.
    pub fn check_objects(&self, scan: &str, n: usize) -> Result<(), PrepError> {
        over_cap(scan, "objects", n, self.max_objects, "--max-objects")
    }

    /// Refuses `n` directed candidate edges over the cap.
    pub fn check_edges(&self, scan: &str, n: usize) -> Result<(), PrepError> {
        over_cap(scan, "directed candidate edges", n, self.max_edges, "--max-edges")
    }
}

fn over_cap(scan: &str, what: &'static str, count: usize, cap: usize, flag: &'static str) -> Result<(), PrepError> {
    if count > cap {
        return Err(PrepError::Limit { scan: scan.to_string(), what, count, cap, flag });
    }
    Ok(())
}

/// Settings of the preprocessing; every field but `limits` is part of the cache key
/// ([`PrepConfig::hash`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrepConfig {
    pub setting: Setting,
    /// P, points sampled per object.
    pub points_per_object: usize,
    /// Pu, points sampled per union cloud.
    pub points_per_union: usize,
    pub edge_rule: EdgeRule,
    /// Adds rgb channels (C = 6 instead of 3).
    pub use_rgb: bool,
    /// Objects with fewer vertices are not nodes (counted skip).
    pub min_object_points: usize,
    /// PLY vertex property holding the instance id (fallback `label`).
    pub instance_property: String,
    pub seed: u64,
    /// Random subset of a scan's vertices kept before anything else (speed), `None` = all.
    pub max_points_per_scan: Option<usize>,
    /// Cap on directed candidate edges per scan: pairs with ground truth are kept first, the rest
    /// is a random subset; both directions of a pair are kept or dropped together.
    pub max_edges_per_scan: Option<usize>,
    /// Not part of the experiment (see [`ResourceLimits`]).
    #[serde(skip)]
    pub limits: ResourceLimits,
}

impl Default for PrepConfig {
    fn default() -> Self {
        PrepConfig {
            setting: Setting::O160R26,
            points_per_object: 128,
            points_per_union: 256,
            edge_rule: EdgeRule::default(),
            use_rgb: false,
            min_object_points: 8,
            instance_property: "objectId".to_string(),
            seed: 0,
            max_points_per_scan: None,
            max_edges_per_scan: None,
            limits: ResourceLimits::default(),
        }
    }
}

impl PrepConfig {
    /// Stable hex SHA-256 of the configuration (its JSON, fields in declaration order).
    pub fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("PrepConfig serialises");
        hex::encode(Sha256::digest(&json))
    }

    /// Point channels C of object points (3 = xyz, 6 = xyz + rgb).
    pub fn channels(&self) -> usize {
        if self.use_rgb {
            6
        } else {
            3
        }
    }

    /// The configuration of a prediction: this one without the two subsampling caps
    /// (`max_points_per_scan`, `max_edges_per_scan`), which speed up training. A prediction
    /// looks at every vertex and every candidate pair, and the online mode's cached parts stay
    /// valid across frames (a random vertex subset would differ every frame).
    pub fn for_prediction(&self) -> PrepConfig {
        PrepConfig { max_points_per_scan: None, max_edges_per_scan: None, ..self.clone() }
    }

    pub fn validate(&self) -> Result<(), PrepError> {
        let bad = |msg: &str| Err(PrepError::Config(msg.to_string()));
        if self.points_per_object == 0 || self.points_per_union == 0 {
            return bad("points per object and per union must be at least 1");
        }
        match self.edge_rule {
            EdgeRule::Distance { max_m } if !(max_m > 0.0 && max_m.is_finite()) => {
                return bad("edge distance must be a positive finite number of metres")
            }
            EdgeRule::BBoxOverlap { margin_m } if !(margin_m >= 0.0 && margin_m.is_finite()) => {
                return bad("box margin must be a non-negative finite number of metres")
            }
            _ => {}
        }
        if self.min_object_points == 0 {
            return bad("min_object_points must be at least 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_rule_names_round_trip_and_unknown_names_list_the_valid_ones() {
        for name in EdgeRule::NAMES {
            let rule: EdgeRule = name.parse().unwrap();
            assert_eq!(rule.to_string(), name);
            assert_eq!(rule.metres(), 0.5);
            assert_eq!(rule.with_metres(0.2).metres(), 0.2);
            assert_eq!(rule.with_metres(0.2).name(), name);
        }
        assert_eq!("distance".parse::<EdgeRule>().unwrap(), EdgeRule::default());
        let e = "bbox_overlap".parse::<EdgeRule>().unwrap_err().to_string();
        assert!(e.contains("bbox_overlap") && e.contains("distance") && e.contains("bbox"), "{e}");
        assert!("Distance".parse::<EdgeRule>().is_err());
    }

    #[test]
    fn prediction_config_drops_only_the_subsampling_caps() {
        let cfg =
            PrepConfig { max_points_per_scan: Some(10), max_edges_per_scan: Some(4), seed: 3, ..Default::default() };
        let p = cfg.for_prediction();
        assert_eq!((p.max_points_per_scan, p.max_edges_per_scan), (None, None));
        assert_eq!(PrepConfig { max_points_per_scan: Some(10), max_edges_per_scan: Some(4), ..p }, cfg);
    }
}
