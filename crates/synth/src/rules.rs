//! Geometric predicates computed from the generated geometry, and the geometric meaning of the
//! support predicates that come from the construction.
//!
//! Every rule reads only the objects' construction boxes, written as the `obb` of
//! `semseg.v2.json` (centroid, axesLengths = the object-frame size, normalizedAxes = the object's
//! axes turned by its yaw about z). A box is its **footprint** (an oriented rectangle in the
//! horizontal plane) times its z range. Conventions:
//! * **Viewpoint.** The viewer stands outside the room at y → −∞ looking along +y, z up; so
//!   +x is the viewer's right. `A left B` ⟺ `c_B.x − c_A.x > 0.25 m`; `A right B` ⟺
//!   `c_A.x − c_B.x > 0.25 m`; `A front B` (A nearer the viewer) ⟺ `c_B.y − c_A.y > 0.60 m`;
//!   `A behind B` ⟺ `c_A.y − c_B.y > 0.60 m` (c = box centre).
//! * **Candidate pairs.** Geometric predicates join only ordered pairs of distinct
//!   non-structural objects (not floor, wall, ceiling) with no support-like tuple between them
//!   in either direction (as in 3DSSG, where "standing on" edges carry no spatial labels).
//! * **Viewpoint pairs** (left, right, front, behind, close by, and same symmetry as): boxes
//!   within [`NEIGHBOUR_GAP`] = 0.5 m (the 3DSSG neighbour radius) that **share a support
//!   parent, or one of them has none**. In the real 3DSSG training annotations 85 % of the pairs
//!   with a viewpoint predicate share a parent (both standing on the floor, both lying on the
//!   bed), 14 % have an unsupported member and 1 % different parents: the annotation compares
//!   neighbours on one surface, not a cup on a table with the chair beside it.
//!   Centres are the box centres (the centre of the box's world axis-aligned bounds).
//! * **Same-class pairs** (comparisons, same as): any two instances of one class, at any
//!   distance (every comparative tuple of the real annotations, and 98 % of `same as`, join
//!   instances of one class; most are not neighbours).
//! * **Gap** of two boxes = √(g_xy² + g_z²): g_xy the distance between the two oriented footprints
//!   in the plane, g_z the separation of the z ranges (0 when they touch or overlap; for
//!   axis-aligned boxes the Euclidean norm of the per-axis separations).
//! * `close by` ⟺ box gap ≤ 0.15 m.
//! * Comparisons: `bigger than` ⟺ volume ratio ≥ 1.8, `smaller than` ⟺ ≤ 1/1.8; `higher than`
//!   ⟺ `c_A.z − c_B.z > 0.30 m`, `lower than` inverse; `same as` ⟺ every sorted object-frame
//!   size within 5 % (relative): two instances of one model (the generator copies a model with
//!   its class's real `same as` rate).
//! * `same symmetry as` ⟺ a viewpoint pair whose shapes are both rotationally symmetric about
//!   z (cylinder, stool, lamp, plant templates) and that is not `same as`.

//! * **Calibration.** The margins, the close-by gap and the comparison thresholds were chosen so
//!   that the generated tuples follow the real 3DSSG training mix (shares of viewpoint, support,
//!   comparative, `same as` and the other semantic predicates within ±5 points, multi-label
//!   pairs near the real 33 %; `ksgn synth` prints both, and a test checks them); they are fitted
//!   to the annotation statistics, never to a model's score.

use crate::shapes::{Footprint, ShapeKind};

pub const NEIGHBOUR_GAP: f64 = 0.5;
pub const LEFT_RIGHT_MARGIN: f64 = 0.25;
pub const FRONT_BEHIND_MARGIN: f64 = 0.60;
pub const CLOSE_BY_GAP: f64 = 0.15;
pub const BIGGER_RATIO: f64 = 1.8;
pub const HIGHER_MARGIN: f64 = 0.30;
pub const SAME_AS_TOLERANCE: f64 = 0.05;
/// Contact tolerance of the support checks (metres).
pub const CONTACT_TOL: f64 = 0.01;

/// What the rules need of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleObject {
    pub id: u32,
    pub label: String,
    pub shape: ShapeKind,
    /// Object-frame size `[w, d, h]`.
    pub size: [f64; 3],
    /// Turn about z (radians) of the object frame.
    pub yaw: f64,
    /// World axis-aligned bounds of the turned box.
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl RuleObject {
    pub fn centre(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]))
    }
    pub fn volume(&self) -> f64 {
        self.size.iter().product()
    }
    /// The box's oriented footprint and z range.
    pub fn footprint(&self) -> Footprint {
        let c = self.centre();
        Footprint {
            c: [c[0], c[1]],
            h: [0.5 * self.size[0], 0.5 * self.size[1]],
            yaw: self.yaw,
            z: [self.min[2], self.max[2]],
        }
    }
}

/// Gap between two boxes (module doc; 0 when they touch or overlap).
pub fn gap(a: &RuleObject, b: &RuleObject) -> f64 {
    let gz = (b.min[2] - a.max[2]).max(a.min[2] - b.max[2]).max(0.0);
    a.footprint().plane_gap(&b.footprint()).hypot(gz)
}

/// Overlap of two boxes: `[in the plane (separating-axis overlap of the footprints), in z]`
/// (negative = separated).
pub fn overlap(a: &RuleObject, b: &RuleObject) -> [f64; 2] {
    [a.footprint().plane_overlap(&b.footprint()), a.max[2].min(b.max[2]) - a.min[2].max(b.min[2])]
}

/// Whether `child`'s box lies inside `parent`'s (every footprint corner within the parent's
/// footprint and the z range within the parent's, all up to `tol`).
pub fn box_inside(child: &RuleObject, parent: &RuleObject, tol: f64) -> bool {
    let pf = parent.footprint();
    child.footprint().corners().iter().all(|&p| pf.contains_xy(p, tol))
        && child.min[2] >= parent.min[2] - tol
        && child.max[2] <= parent.max[2] + tol
}

fn sorted(s: [f64; 3]) -> [f64; 3] {
    let mut s = s;
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    s
}

/// Same-as rule on the sizes.
pub fn same_size(a: &RuleObject, b: &RuleObject) -> bool {
    let (x, y) = (sorted(a.size), sorted(b.size));
    (0..3).all(|k| (x[k] - y[k]).abs() <= SAME_AS_TOLERANCE * x[k].max(y[k]))
}

/// The geometric predicate ids of the ordered pair (a, b) under the rules above, ascending;
/// `None` when the pair is neither a viewpoint nor a same-class pair. `supported` says whether a
/// support-like tuple joins them in either direction, `same_support` whether they share a
/// support parent or one of them has none.
pub fn pair_predicates(a: &RuleObject, b: &RuleObject, supported: bool, same_support: bool) -> Option<Vec<u8>> {
    if a.id == b.id || a.shape.is_structural() || b.shape.is_structural() || supported {
        return None;
    }
    let g = gap(a, b);
    let viewpoint = same_support && g <= NEIGHBOUR_GAP;
    let same_class = a.label == b.label;
    if !viewpoint && !same_class {
        return None;
    }
    let (ca, cb) = (a.centre(), b.centre());
    let mut p = Vec::new();
    if viewpoint {
        if cb[0] - ca[0] > LEFT_RIGHT_MARGIN {
            p.push(2);
        }
        if ca[0] - cb[0] > LEFT_RIGHT_MARGIN {
            p.push(3);
        }
        if cb[1] - ca[1] > FRONT_BEHIND_MARGIN {
            p.push(4);
        }
        if ca[1] - cb[1] > FRONT_BEHIND_MARGIN {
            p.push(5);
        }
        if g <= CLOSE_BY_GAP {
            p.push(6);
        }
    }
    if same_class {
        if a.volume() >= BIGGER_RATIO * b.volume() {
            p.push(8);
        }
        if b.volume() >= BIGGER_RATIO * a.volume() {
            p.push(9);
        }
        if ca[2] - cb[2] > HIGHER_MARGIN {
            p.push(10);
        }
        if cb[2] - ca[2] > HIGHER_MARGIN {
            p.push(11);
        }
    }
    let same = same_class && same_size(a, b);
    if viewpoint && a.shape.is_rotationally_symmetric() && b.shape.is_rotationally_symmetric() && !same {
        p.push(12);
    }
    if same {
        p.push(13);
    }
    Some(p)
}

/// Geometric kinds of the support-like predicates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupportKind {
    /// Resting on the parent's top (or seat) surface: supported by, standing on, lying on, cover.
    On,
    /// Inside the parent's box: inside, standing in, lying in, hanging in.
    Inside,
    /// Touching: attached to, hanging on, connected to, leaning against, part of, belonging to.
    Contact,
    /// Embedded: the boxes interpenetrate (build in).
    BuildIn,
}

pub fn support_kind(predicate: u8) -> Option<SupportKind> {
    Some(match predicate {
        1 | 15 | 16 | 24 => SupportKind::On,
        7 | 23 | 25 | 26 => SupportKind::Inside,
        14 | 17 | 18 | 19 | 20 | 21 => SupportKind::Contact,
        22 => SupportKind::BuildIn,
        _ => return None,
    })
}

/// Whether `child predicate parent` holds on the (turned) boxes: on = the footprints share area
/// and the child's bottom lies within the parent's z range; inside = the child's box within the
/// parent's; contact = gap ≤ [`CONTACT_TOL`]; build in = footprints and z ranges interpenetrate.
/// All up to [`CONTACT_TOL`]. On a wall or ceiling every support predicate means contact (a
/// picture "standing on" a wall touches it).
pub fn support_holds(predicate: u8, child: &RuleObject, parent: &RuleObject) -> bool {
    let Some(kind) = support_kind(predicate) else {
        return false;
    };
    let o = overlap(child, parent);
    let kind = if matches!(parent.shape, ShapeKind::Wall | ShapeKind::Ceiling) && kind != SupportKind::BuildIn {
        SupportKind::Contact
    } else {
        kind
    };
    match kind {
        SupportKind::On => {
            o[0] > 0.0 && child.min[2] >= parent.min[2] - CONTACT_TOL && child.min[2] <= parent.max[2] + CONTACT_TOL
        }
        SupportKind::Inside => box_inside(child, parent, CONTACT_TOL),
        SupportKind::Contact => gap(child, parent) <= CONTACT_TOL,
        SupportKind::BuildIn => o.iter().all(|&v| v > 0.0),
    }
}
