//! Scene layout: which objects a scan has and how each is held (from the statistics or from a
//! blueprint graph), then placement of every object without interpenetration so that each
//! support tuple holds geometrically.

use crate::rules::{self, support_kind, RuleObject, SupportKind};
use crate::shapes::{self, primitives, quarter_yaw, rotate_xy, rotated_extent, shape_table, Primitive, ShapeKind};
use crate::stats::SceneStatistics;
use crate::SynthError;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// One object of a synthetic scan.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthObject {
    /// Instance id (`objectId`), ≥ 1.
    pub id: u32,
    pub label: String,
    pub shape: ShapeKind,
    /// Object-frame size `[w, d, h]` (metres).
    pub size: [f64; 3],
    /// Turn about z (radians, counter-clockwise from above) of the object frame.
    pub yaw: f64,
    /// World axis-aligned bounds of the turned construction box.
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// The parts, world coordinates.
    pub parts: Vec<Primitive>,
    /// How the object is held: `(parent id, predicate id, emitted as a tuple)`.
    pub support: Option<(u32, u8, bool)>,
    /// Ids of ancestors whose box legitimately contains this object (containers, nesting panels,
    /// embedding parents): excluded from collision and occlusion tests.
    pub containers: Vec<u32>,
    /// For floor, wall and ceiling: the unit normal of the face that looks into the room.
    pub inner_normal: Option<[f64; 3]>,
    /// Instance colour.
    pub color: [u8; 3],
}

impl SynthObject {
    pub fn rule_object(&self) -> RuleObject {
        RuleObject {
            id: self.id,
            label: self.label.clone(),
            shape: self.shape,
            size: self.size,
            yaw: self.yaw,
            min: self.min,
            max: self.max,
        }
    }
}

/// A planned object before placement.
#[derive(Debug, Clone)]
pub(crate) struct Planned {
    pub id: u32,
    pub label: String,
    /// `(index into the plan, predicate, emitted)`; the parent precedes the child.
    pub support: Option<(usize, u8, bool)>,
    /// Probability that the object takes its class's shared model (size and template) when an
    /// earlier instance made one: two instances of one model are `same as`.
    pub same_model: f64,
}

fn structural(label: &str) -> bool {
    matches!(label, "floor" | "wall" | "ceiling")
}

/// Samples from weights (all ≥ 0); `None` when all are 0.
fn pick(rng: &mut ChaCha8Rng, w: &[f64]) -> Option<usize> {
    let total: f64 = w.iter().sum();
    if total <= 0.0 {
        return None;
    }
    let mut x = rng.gen::<f64>() * total;
    for (i, &v) in w.iter().enumerate() {
        if x < v {
            return Some(i);
        }
        x -= v;
    }
    w.iter().rposition(|&v| v > 0.0)
}

/// What stands near what: close-by object pairs per scan containing both classes, from the
/// statistics' proximity and co-occurrence counts.
pub(crate) struct Proximity<'a> {
    /// Class label → index into the statistics' classes (the sampler's lookup too).
    index: HashMap<&'a str, usize>,
    /// `[C × C]`, symmetric.
    rate: Vec<f64>,
    n: usize,
}

impl<'a> Proximity<'a> {
    pub fn new(stats: &'a SceneStatistics) -> Self {
        let n = stats.classes.len();
        let index = stats.classes.iter().enumerate().map(|(i, c)| (c.label.as_str(), i)).collect();
        let mut both = vec![0.0; n * n];
        for &[a, b, k] in &stats.cooccurrence {
            both[a as usize * n + b as usize] = k as f64;
        }
        let mut rate = vec![0.0; n * n];
        for &[a, b, k] in &stats.proximity {
            let (a, b) = (a as usize, b as usize);
            let scans = if a == b { stats.classes[a].n_scans as f64 } else { both[a * n + b] };
            let r = k as f64 / scans.max(1.0);
            rate[a * n + b] = r;
            rate[b * n + a] = r;
        }
        Self { index, rate, n }
    }

    fn rate(&self, a: &str, b: &str) -> f64 {
        match (self.index.get(a), self.index.get(b)) {
            (Some(&i), Some(&j)) => self.rate[i * self.n + j],
            _ => 0.0,
        }
    }

    /// Weight of a candidate position of `o` among the objects placed so far: a base of 0.25
    /// (a place near nothing in particular) plus the rate of every neighbour within the 3DSSG
    /// neighbour radius.
    fn weight(&self, o: &SynthObject, objects: &[SynthObject]) -> f64 {
        let ro = o.rule_object();
        0.25 + objects
            .iter()
            .filter(|p| !p.shape.is_structural() && rules::gap(&ro, &p.rule_object()) <= rules::NEIGHBOUR_GAP)
            .map(|p| self.rate(&o.label, &p.label))
            .sum::<f64>()
    }
}

/// Candidate positions [`try_place`] weighs against each other when placing by proximity.
const PROXIMITY_CANDIDATES: usize = 6;

/// Pre-computed sampling tables of a statistics file.
pub(crate) struct Sampler<'a> {
    stats: &'a SceneStatistics,
    /// `[C × C]` conditional P(b present | a present).
    cond: Vec<f64>,
    n_classes: usize,
    pub near: Proximity<'a>,
}

impl<'a> Sampler<'a> {
    pub fn new(stats: &'a SceneStatistics) -> Self {
        let n = stats.classes.len();
        let mut cond = vec![0.0; n * n];
        for &[a, b, k] in &stats.cooccurrence {
            let (a, b) = (a as usize, b as usize);
            cond[a * n + b] = k as f64 / stats.classes[a].n_scans.max(1) as f64;
            cond[b * n + a] = k as f64 / stats.classes[b].n_scans.max(1) as f64;
        }
        Self { stats, cond, n_classes: n, near: Proximity::new(stats) }
    }

    fn class_count(&self, label: &str) -> (f64, f64) {
        self.near
            .index
            .get(label)
            .map_or((0.0, 0.0), |&i| (self.stats.classes[i].n_objects as f64, self.stats.classes[i].n_scans as f64))
    }

    /// Plans one scan: object count from the histogram, room surfaces, then classes weighted by
    /// frequency × co-occurrence with the classes already chosen, each with a support option.
    pub fn plan(&self, rng: &mut ChaCha8Rng, min_objects: usize, max_objects: usize) -> Vec<Planned> {
        let hist: Vec<f64> = self.stats.objects_per_scan.iter().map(|h| h[1] as f64).collect();
        let n_target =
            pick(rng, &hist).map_or(20, |i| self.stats.objects_per_scan[i][0] as usize).clamp(min_objects, max_objects);
        let n_scans = self.stats.n_scans.max(1) as f64;
        let mut plan: Vec<Planned> = Vec::new();
        let push = |plan: &mut Vec<Planned>, label: &str, support| {
            let id = plan.len() as u32 + 1;
            plan.push(Planned { id, label: label.to_string(), support, same_model: 0.0 });
        };
        let (_, floor_scans) = self.class_count("floor");
        if rng.gen::<f64>() < floor_scans / n_scans {
            push(&mut plan, "floor", None);
        }
        let (walls, wall_scans) = self.class_count("wall");
        if wall_scans > 0.0 && rng.gen::<f64>() < wall_scans / n_scans {
            let mean = walls / wall_scans;
            let k = mean.floor() as usize + usize::from(rng.gen::<f64>() < mean.fract());
            for _ in 0..k.clamp(1, 8) {
                push(&mut plan, "wall", None);
            }
        }
        let (_, ceiling_scans) = self.class_count("ceiling");
        if rng.gen::<f64>() < ceiling_scans / n_scans {
            push(&mut plan, "ceiling", None);
        }
        // Room surfaces: their own support options, restricted to room surfaces (decided at placement).
        let n_struct = plan.len();
        let mut chosen: Vec<usize> = Vec::new();
        while plan.len() < n_target.max(n_struct + 1) {
            let w: Vec<f64> = (0..self.n_classes)
                .map(|c| {
                    let cs = &self.stats.classes[c];
                    if structural(&cs.label) {
                        return 0.0;
                    }
                    let lift = if chosen.is_empty() {
                        1.0
                    } else {
                        let p: f64 = chosen.iter().map(|&o| self.cond[o * self.n_classes + c]).sum::<f64>()
                            / chosen.len() as f64;
                        (p / (cs.n_scans as f64 / n_scans).max(1e-6)).min(5.0)
                    };
                    cs.n_objects as f64 * (0.3 + 0.7 * lift)
                })
                .collect();
            let Some(c) = pick(rng, &w) else { break };
            let budget = n_target.saturating_sub(plan.len());
            self.add_object(rng, &mut plan, c, budget, 0);
            chosen.push(c);
        }
        plan
    }

    /// Adds an object of class `c` (and, budget allowing, its parent first); returns its index.
    fn add_object(
        &self,
        rng: &mut ChaCha8Rng,
        plan: &mut Vec<Planned>,
        c: usize,
        budget: usize,
        depth: usize,
    ) -> usize {
        let cs = &self.stats.classes[c];
        let mut options: Vec<(Option<(u8, &str)>, f64)> = vec![(None, cs.n_unsupported as f64)];
        options.extend(cs.supports.iter().map(|o| (Some((o.predicate, o.parent.as_str())), o.count as f64)));
        let mut support = None;
        for _ in 0..4 {
            let w: Vec<f64> = options.iter().map(|o| o.1).collect();
            let Some(k) = pick(rng, &w) else { break };
            let Some((pred, parent)) = options[k].0 else {
                break;
            };
            let existing: Vec<usize> = (0..plan.len()).filter(|&i| plan[i].label == parent).collect();
            let parent_shape = shape_table().get(parent).map(|s| s.shape).unwrap_or(ShapeKind::Box);
            // Inside-type predicates need a container; otherwise the object rests on the parent.
            let pred = match (support_kind(pred), parent_shape.is_container()) {
                (Some(SupportKind::Inside), false) => {
                    if pred == 25 {
                        16
                    } else {
                        15
                    }
                }
                _ => pred,
            };
            if !existing.is_empty() {
                support = Some((existing[rng.gen_range(0..existing.len())], pred, true));
                break;
            }
            if !structural(parent) && budget >= 2 && depth < 2 {
                if let Some(&pc) = self.near.index.get(parent) {
                    let p = self.add_object(rng, plan, pc, budget - 1, depth + 1);
                    support = Some((p, pred, true));
                    break;
                }
            }
            options[k].1 = 0.0;
        }
        let id = plan.len() as u32 + 1;
        // Two instances are one model when both took the shared model (probability q², or q for
        // the instance that made it): q = √(real same-as rate of the class's instance pairs).
        let same_model = (cs.n_same_as as f64 / cs.n_same_class_pairs.max(1) as f64).sqrt();
        plan.push(Planned { id, label: cs.label.clone(), support, same_model });
        plan.len() - 1
    }
}

/// Plans a scan from a blueprint graph: its objects and labels, and for each object the first
/// support-like tuple whose parent is known and placed earlier (cycles are broken by dropping
/// the closing edge). Unknown labels are an error naming `file`, the scan and the object.
pub(crate) fn plan_from_blueprint(
    file: &str,
    scan: &str,
    objects: &std::collections::BTreeMap<u32, String>,
    tuples: &[(u32, u32, u8)],
) -> Result<Vec<Planned>, SynthError> {
    for (id, label) in objects {
        if shape_table().get(label).is_none() {
            return Err(SynthError::Blueprint {
                file: file.to_string(),
                entry: format!("scan {scan}, object {id}"),
                msg: format!("unknown class name '{label}' (not one of the 160 3DSSG classes)"),
            });
        }
    }
    let mut parent: HashMap<u32, (u32, u8)> = HashMap::new();
    let same_as: std::collections::HashSet<u32> =
        tuples.iter().filter(|t| t.2 == 13 && t.0 != t.1).flat_map(|t| [t.0, t.1]).collect();
    for &(s, o, p) in tuples {
        if s != o
            && objects.contains_key(&s)
            && objects.contains_key(&o)
            && crate::stats::SUPPORT_LIKE_PREDICATES.contains(&p)
            && !structural(&objects[&s])
        {
            parent.entry(s).or_insert((o, p));
        }
    }
    // Depth-first order: parents first; a cycle edge is dropped.
    let mut order: Vec<u32> = Vec::new();
    let mut state: HashMap<u32, u8> = HashMap::new();
    fn visit(id: u32, parent: &mut HashMap<u32, (u32, u8)>, state: &mut HashMap<u32, u8>, order: &mut Vec<u32>) {
        match state.get(&id) {
            Some(_) => return,
            None => {
                state.insert(id, 1);
            }
        }
        if let Some(&(p, _)) = parent.get(&id) {
            if state.get(&p) == Some(&1) {
                parent.remove(&id);
            } else {
                visit(p, parent, state, order);
            }
        }
        state.insert(id, 2);
        order.push(id);
    }
    // Room surfaces first so that their geometry exists before anything rests on it.
    let mut ids: Vec<u32> = objects.keys().copied().collect();
    ids.sort_by_key(|id| (!structural(&objects[id]), *id));
    for id in ids {
        visit(id, &mut parent, &mut state, &mut order);
    }
    let pos: HashMap<u32, usize> = order.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    Ok(order
        .iter()
        .map(|&id| {
            let support = parent.get(&id).map(|&(p, pred)| {
                let pshape = shape_table().get(&objects[&p]).map(|s| s.shape).unwrap_or(ShapeKind::Box);
                let pred = match (support_kind(pred), pshape.is_container()) {
                    (Some(SupportKind::Inside), false) => {
                        if pred == 25 {
                            16
                        } else {
                            15
                        }
                    }
                    _ => pred,
                };
                (pos[&p], pred, true)
            });
            // The blueprint says which instances are one model.
            let same_model = if same_as.contains(&id) { 1.0 } else { 0.0 };
            Planned { id, label: objects[&id].clone(), support, same_model }
        })
        .collect())
}

/// Room dimensions `[width x, depth y, height z]`.
pub(crate) fn room_size(rng: &mut ChaCha8Rng, n_objects: usize) -> [f64; 3] {
    let area = (4.0 + 0.9 * n_objects as f64).clamp(9.0, 60.0) * rng.gen_range(0.8..1.2);
    let aspect = rng.gen_range(1.0..1.6);
    let w = (area * aspect).sqrt();
    [w, area / w, rng.gen_range(2.4..2.8)]
}

const WALL_T: f64 = 0.1;
const FLOOR_T: f64 = 0.05;

pub(crate) fn jitter_color(rng: &mut ChaCha8Rng, c: [u8; 3]) -> [u8; 3] {
    let d: i32 = rng.gen_range(-25..=25);
    c.map(|v| (v as i32 + d + rng.gen_range(-8..=8)).clamp(0, 255) as u8)
}

fn make_object(id: u32, label: &str, size: [f64; 3], yaw: f64, base: [f64; 3], color: [u8; 3]) -> SynthObject {
    let row = shape_table().get(label).expect("labels are checked against the shape table");
    make_shaped_object(id, label, row.shape, size, yaw, base, color)
}

/// Yaw of an object standing free (not against a wall): half of them parallel to the walls up to
/// ±5° (rooms are mostly furnished along their walls), half at any angle.
pub(crate) fn free_yaw(rng: &mut ChaCha8Rng) -> f64 {
    if rng.gen::<bool>() {
        quarter_yaw(rng.gen_range(0..4)) + rng.gen_range(-0.087..0.087)
    } else {
        rng.gen_range(0.0..std::f64::consts::TAU)
    }
}

/// An object of class `label` built from the template `shape` (the probe gives twin classes
/// one template; everything else takes its class's own row of the shape table).
pub(crate) fn make_shaped_object(
    id: u32,
    label: &str,
    shape: ShapeKind,
    size: [f64; 3],
    yaw: f64,
    base: [f64; 3],
    color: [u8; 3],
) -> SynthObject {
    let parts = primitives(shape, size, base, yaw);
    // The construction box (every template fills it), turned: its world bounds.
    let e = rotated_extent(size, yaw);
    let min = [base[0] - 0.5 * e[0], base[1] - 0.5 * e[1], base[2]];
    let max = [base[0] + 0.5 * e[0], base[1] + 0.5 * e[1], base[2] + e[2]];
    SynthObject {
        id,
        label: label.to_string(),
        shape,
        size,
        yaw,
        min,
        max,
        parts,
        support: None,
        containers: Vec::new(),
        inner_normal: None,
        color,
    }
}

/// Places the room surfaces and all planned objects. Objects that cannot be placed on their
/// parent fall back to standing on the floor; objects that fit nowhere are dropped. With
/// `near`, each object's position is drawn among a few valid ones by what stands near what.
pub(crate) fn place(
    rng: &mut ChaCha8Rng,
    plan: &[Planned],
    room: [f64; 3],
    near: Option<&Proximity>,
) -> Vec<SynthObject> {
    let [w, d, h] = room;
    let mut placed: Vec<Option<usize>> = vec![None; plan.len()]; // plan index -> objects index
    let mut objects: Vec<SynthObject> = Vec::new();
    let table = shape_table();
    // Walls: sides south (y=0), east (x=w), north (y=d), west (x=0); k walls split the sides.
    let wall_idx: Vec<usize> = (0..plan.len()).filter(|&i| plan[i].label == "wall").collect();
    let k = wall_idx.len();
    let mut per_side = [0usize; 4];
    for j in 0..k {
        per_side[j % 4] += 1;
    }
    let mut wi = 0;
    for (side, &n) in per_side.iter().enumerate() {
        for s in 0..n {
            let i = wall_idx[wi];
            wi += 1;
            let len = if side % 2 == 0 { w } else { d };
            let (a, b) = (len * s as f64 / n as f64, len * (s + 1) as f64 / n as f64);
            let (min, max, normal) = match side {
                0 => ([a, -WALL_T, 0.0], [b, 0.0, h], [0.0, 1.0, 0.0]),
                1 => ([w, a, 0.0], [w + WALL_T, b, h], [-1.0, 0.0, 0.0]),
                2 => ([a, d, 0.0], [b, d + WALL_T, h], [0.0, -1.0, 0.0]),
                _ => ([-WALL_T, a, 0.0], [0.0, b, h], [1.0, 0.0, 0.0]),
            };
            let color = jitter_color(rng, table.get("wall").unwrap().color);
            let mut o = make_object(
                plan[i].id,
                "wall",
                [max[0] - min[0], max[1] - min[1], h],
                0.0,
                [0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1]), 0.0],
                color,
            );
            o.inner_normal = Some(normal);
            placed[i] = Some(objects.len());
            objects.push(o);
        }
    }
    for (i, p) in plan.iter().enumerate() {
        let (z0, normal, label) = match p.label.as_str() {
            "floor" => (-FLOOR_T, [0.0, 0.0, 1.0], "floor"),
            "ceiling" => (h, [0.0, 0.0, -1.0], "ceiling"),
            _ => continue,
        };
        let color = jitter_color(rng, table.get(label).unwrap().color);
        let mut o = make_object(p.id, label, [w, d, FLOOR_T], 0.0, [0.5 * w, 0.5 * d, z0], color);
        o.inner_normal = Some(normal);
        placed[i] = Some(objects.len());
        objects.push(o);
    }
    // Room-surface tuples: an option of the planned support is not known here, so surfaces get
    // the contacts the construction gives: handled by `structural_tuples`.
    let floor = objects.iter().position(|o| o.label == "floor");
    let mut model_size: HashMap<String, shapes::Instance> = HashMap::new();
    for (i, p) in plan.iter().enumerate() {
        if structural(&p.label) {
            continue;
        }
        let row = table.get(&p.label).expect("checked");
        let model = match model_size.get(&p.label) {
            // Instances of a class often share one model (a set of chairs): `same as`.
            Some(&s) if rng.gen::<f64>() < p.same_model => s,
            _ => {
                let s = row.sample_instance(rng);
                model_size.entry(p.label.clone()).or_insert(s);
                s
            }
        };
        let color = jitter_color(rng, model.color);
        let parent = p.support.and_then(|(pi, pred, emit)| placed[pi].map(|oi| (oi, pred, emit)));
        let mut done = None;
        if let Some((oi, pred, emit)) = parent {
            done = try_place(rng, &objects, p.id, &p.label, model, color, Some((oi, pred)), room, near)
                .map(|o| (o, Some((objects[oi].id, pred, emit))));
        }
        if done.is_none() {
            // Fallback: on the floor (emitted only if the plan had an emitted support and a floor exists).
            let emit = parent.is_some_and(|(_, _, e)| e) && floor.is_some();
            let sup = floor.map(|f| (f, 15u8));
            done = try_place(rng, &objects, p.id, &p.label, model, color, sup, room, near)
                .map(|o| (o, if emit { floor.map(|f| (objects[f].id, 15, true)) } else { None }));
        }
        if let Some((mut o, sup)) = done {
            o.support = sup;
            placed[i] = Some(objects.len());
            objects.push(o);
        }
    }
    objects
}

/// A pose drawn for one placement attempt of [`try_place`], before the room, collision and
/// support checks.
struct Pose {
    yaw: f64,
    /// Bottom centre.
    base: [f64; 3],
    /// Objects whose boxes the new one may overlap (its containers, a built-in parent).
    contained: Vec<u32>,
    /// Built into a wall or floor: may reach outside the room box.
    allow_outside: bool,
}

/// One attempt's outcome: a pose, a draw that does not fit (try again), or a support that can
/// never hold the object (give up).
enum Attempt {
    Pose(Pose),
    Retry,
    Impossible,
}

/// Draws a pose for an object of `model` held by `support` (see [`try_place`]).
fn propose_pose(
    rng: &mut ChaCha8Rng,
    objects: &[SynthObject],
    model: &shapes::Instance,
    support: Option<(usize, u8)>,
    room: [f64; 3],
) -> Attempt {
    let [w, d, h] = room;
    let size = model.size;
    let mut yaw = free_yaw(rng);
    let base;
    let mut contained: Vec<u32> = Vec::new();
    let mut allow_outside = false;
    match support {
        Some((pi, pred)) => {
            let par = &objects[pi];
            let Some(kind) = support_kind(pred) else { return Attempt::Impossible };
            contained.extend(par.containers.iter().copied());
            match par.shape {
                ShapeKind::Wall => {
                    let Some(n) = par.inner_normal else { return Attempt::Impossible };
                    // Back (+y local) towards the wall: quarter from the inward normal.
                    yaw = quarter_yaw(match (n[0] as i32, n[1] as i32) {
                        (0, -1) => 0,
                        (1, 0) => 1,
                        (0, 1) => 2,
                        _ => 3,
                    });
                    let e = rotated_extent(size, yaw);
                    let along = if n[1] != 0.0 { 0 } else { 1 };
                    let (lo, hi) = (par.min[along] + 0.5 * e[along], par.max[along] - 0.5 * e[along]);
                    if lo > hi {
                        return Attempt::Impossible;
                    }
                    let t = rng.gen_range(lo..=hi);
                    let inset = if kind == SupportKind::BuildIn { 0.5 * WALL_T.min(e[1 - along]) } else { 0.0 };
                    let face = if n[0] + n[1] > 0.0 { par.max[1 - along] } else { par.min[1 - along] };
                    let c = face + (n[0] + n[1]) * (0.5 * e[1 - along] - inset);
                    let z = match model.wall_z {
                        Some(z) if pred != 19 => (z + rng.gen_range(-0.1..0.1)).clamp(0.0, (h - size[2]).max(0.0)),
                        _ => 0.0,
                    };
                    base = if along == 0 { [t, c, z] } else { [c, t, z] };
                    if kind == SupportKind::BuildIn {
                        contained.push(par.id);
                        allow_outside = true;
                    }
                }
                ShapeKind::Ceiling => {
                    let e = rotated_extent(size, yaw);
                    if e[0] > w || e[1] > d {
                        return Attempt::Retry;
                    }
                    base = [
                        rng.gen_range(0.5 * e[0]..=w - 0.5 * e[0]),
                        rng.gen_range(0.5 * e[1]..=d - 0.5 * e[1]),
                        h - size[2],
                    ];
                }
                _ => {
                    if kind == SupportKind::Inside {
                        let levels = shapes::interiors(par.shape, par.size);
                        if levels.is_empty() {
                            return Attempt::Impossible;
                        }
                        let (fx, fy, fz) = levels[rng.gen_range(0..levels.len())];
                        // Things inside a container are mostly squared to it: a quarter turn
                        // relative to the parent, ±15°.
                        let rel = quarter_yaw(rng.gen_range(0..4)) + rng.gen_range(-0.26..0.26);
                        yaw = par.yaw + rel;
                        let e = rotated_extent(size, rel);
                        let (lx, ly) =
                            ([fx[0] * par.size[0], fx[1] * par.size[0]], [fy[0] * par.size[1], fy[1] * par.size[1]]);
                        if e[0] > lx[1] - lx[0] || e[1] > ly[1] - ly[0] || e[2] > (fz[1] - fz[0]) * par.size[2] {
                            return Attempt::Retry;
                        }
                        let (x, y) = (
                            rng.gen_range(lx[0] + 0.5 * e[0]..=lx[1] - 0.5 * e[0]),
                            rng.gen_range(ly[0] + 0.5 * e[1]..=ly[1] - 0.5 * e[1]),
                        );
                        base = parent_point(par, x, y, fz[0]);
                        contained.push(par.id);
                    } else if kind == SupportKind::Contact
                        && par.shape == ShapeKind::Panel
                        && (0..3).all(|k| size[k] <= par.size[k])
                    {
                        // A panel inside a panel (door belonging to its doorframe): nested, touching.
                        yaw = par.yaw;
                        base = parent_point(par, 0.0, 0.0, 0.0);
                        contained.push(par.id);
                    } else {
                        let (fx, fy, fz) = shapes::top_surface(par.shape);
                        let e = rotated_extent(size, yaw);
                        let top = parent_point(par, 0.0, 0.0, fz);
                        let (cx, cy) = if par.shape == ShapeKind::Floor {
                            if e[0] > w || e[1] > d {
                                return Attempt::Retry;
                            }
                            (rng.gen_range(0.5 * e[0]..=w - 0.5 * e[0]), rng.gen_range(0.5 * e[1]..=d - 0.5 * e[1]))
                        } else {
                            let p = parent_point(
                                par,
                                rng.gen_range(fx[0]..=fx[1]) * par.size[0],
                                rng.gen_range(fy[0]..=fy[1]) * par.size[1],
                                fz,
                            );
                            (p[0], p[1])
                        };
                        let smin = top;
                        let sink = if kind == SupportKind::BuildIn {
                            if par.shape == ShapeKind::Floor {
                                FLOOR_T.min(0.1 * size[2]) * 0.8
                            } else {
                                0.3 * size[2]
                            }
                        } else {
                            0.0
                        };
                        base = [cx, cy, smin[2] - sink];
                        if kind == SupportKind::BuildIn {
                            contained.push(par.id);
                            allow_outside = true;
                        }
                    }
                }
            }
        }
        None => {
            let e = rotated_extent(size, yaw);
            if e[0] > w || e[1] > d {
                return Attempt::Retry;
            }
            base = [rng.gen_range(0.5 * e[0]..=w - 0.5 * e[0]), rng.gen_range(0.5 * e[1]..=d - 0.5 * e[1]), 0.0];
        }
    }
    Attempt::Pose(Pose { yaw, base, contained, allow_outside })
}

/// Tries up to 40 positions for one object held by `support = (parent object index, predicate)`
/// (`None` = free on the floor plane without a floor object): the first valid one, or with
/// `near` one of the first [`PROXIMITY_CANDIDATES`] valid ones drawn by [`Proximity::weight`].
#[allow(clippy::too_many_arguments)]
fn try_place(
    rng: &mut ChaCha8Rng,
    objects: &[SynthObject],
    id: u32,
    label: &str,
    model: shapes::Instance,
    color: [u8; 3],
    support: Option<(usize, u8)>,
    room: [f64; 3],
    near: Option<&Proximity>,
) -> Option<SynthObject> {
    let [w, d, h] = room;
    let size = model.size;
    let wanted = if near.is_some() { PROXIMITY_CANDIDATES } else { 1 };
    let mut valid: Vec<SynthObject> = Vec::new();
    for _ in 0..40 {
        if valid.len() == wanted {
            break;
        }
        let Pose { mut yaw, mut base, contained, allow_outside } =
            match propose_pose(rng, objects, &model, support, room) {
                Attempt::Pose(p) => p,
                Attempt::Retry => continue,
                Attempt::Impossible => return None,
            };
        // Free floor objects are pushed against a wall half of the time (back to the wall).
        if matches!(support, Some((pi, 15)) if objects[pi].shape == ShapeKind::Floor) && rng.gen::<f64>() < 0.5 {
            let side: u8 = rng.gen_range(0..4);
            yaw = quarter_yaw([2, 3, 0, 1][side as usize]);
            let e = rotated_extent(size, yaw);
            if e[0] <= w && e[1] <= d {
                match side {
                    0 => base[1] = 0.5 * e[1],
                    1 => base[0] = w - 0.5 * e[0],
                    2 => base[1] = d - 0.5 * e[1],
                    _ => base[0] = 0.5 * e[0],
                }
                base[0] = base[0].clamp(0.5 * e[0], w - 0.5 * e[0]);
                base[1] = base[1].clamp(0.5 * e[1], d - 0.5 * e[1]);
            }
        }
        let mut o = make_shaped_object(id, label, model.shape, size, yaw, base, color);
        o.containers = contained;
        let inside_room = o.min[0] >= -1e-9
            && o.min[1] >= -1e-9
            && o.min[2] >= -1e-9
            && o.max[0] <= w + 1e-9
            && o.max[1] <= d + 1e-9
            && o.max[2] <= h + 1e-9;
        if !allow_outside && !inside_room {
            continue;
        }
        if collides(&o, objects) {
            continue;
        }
        if let Some((pi, pred)) = support {
            if !rules::support_holds(pred, &o.rule_object(), &objects[pi].rule_object()) {
                continue;
            }
        }
        valid.push(o);
    }
    match near {
        Some(near) if valid.len() > 1 => {
            let w: Vec<f64> = valid.iter().map(|o| near.weight(o, objects)).collect();
            let k = pick(rng, &w).unwrap_or(0);
            Some(valid.swap_remove(k))
        }
        _ => valid.pop(),
    }
}

/// World point of the object-frame offset `(x, y)` from the box's bottom centre at height
/// fraction `fz`.
pub(crate) fn parent_point(o: &SynthObject, x: f64, y: f64, fz: f64) -> [f64; 3] {
    let (dx, dy) = rotate_xy(o.yaw, x, y);
    [0.5 * (o.min[0] + o.max[0]) + dx, 0.5 * (o.min[1] + o.max[1]) + dy, o.min[2] + fz * o.size[2]]
}

/// Interpenetration test on the parts' oriented boxes (cylinders and ellipsoids by their
/// bounding boxes; touching is allowed; 2 mm tolerance).
pub(crate) fn collides(o: &SynthObject, objects: &[SynthObject]) -> bool {
    const TOL: f64 = 0.002;
    for other in objects {
        if o.containers.contains(&other.id) || other.containers.contains(&o.id) {
            continue;
        }
        if (0..3).any(|k| o.min[k] >= other.max[k] - TOL || other.min[k] >= o.max[k] - TOL) {
            continue;
        }
        for a in &o.parts {
            let fa = a.footprint();
            for b in &other.parts {
                let fb = b.footprint();
                if fa.z[0] < fb.z[1] - TOL && fb.z[0] < fa.z[1] - TOL && fa.plane_overlap(&fb) > TOL {
                    return true;
                }
            }
        }
    }
    false
}

/// Second support parents among the room surfaces (a doorframe attached to the wall and standing
/// on the floor): for each object already held, every other option of its class with a room
/// surface as parent, where the geometry holds on some surface of that class, is emitted with
/// the option's share of the class's instances.
pub(crate) fn extra_supports(
    rng: &mut ChaCha8Rng,
    stats: &SceneStatistics,
    objects: &[SynthObject],
    support: &[(u32, u32, u8)],
) -> Vec<(u32, u32, u8)> {
    let mut out = Vec::new();
    for o in objects.iter().filter(|o| !o.shape.is_structural()) {
        let Some(&(_, first_parent, _)) = support.iter().find(|t| t.0 == o.id) else {
            continue;
        };
        let Some(cs) = stats.classes.iter().find(|c| c.label == o.label) else {
            continue;
        };
        let ro = o.rule_object();
        for opt in cs.supports.iter().filter(|s| structural(&s.parent)) {
            if rng.gen::<f64>() >= opt.count as f64 / cs.n_objects.max(1) as f64 {
                continue;
            }
            let holds = objects.iter().find(|p| {
                p.id != first_parent
                    && p.label == opt.parent
                    && rules::support_holds(opt.predicate, &ro, &p.rule_object())
            });
            if let Some(p) = holds {
                if !out.iter().chain(support).any(|t: &(u32, u32, u8)| t.0 == o.id && t.1 == p.id) {
                    out.push((o.id, p.id, opt.predicate));
                }
            }
        }
    }
    out
}

/// Support tuples of the room surfaces, from the statistics' options of floor/wall/ceiling
/// restricted to contact predicates with touching room surfaces (wall attached to floor, ceiling
/// attached to wall, …). With no statistics (blueprints) the blueprint's own tuples are used.
pub(crate) fn structural_tuples(
    rng: &mut ChaCha8Rng,
    stats: &SceneStatistics,
    objects: &[SynthObject],
) -> Vec<(u32, u32, u8)> {
    let mut out = Vec::new();
    for o in objects.iter().filter(|o| o.shape.is_structural()) {
        let Some(cs) = stats.classes.iter().find(|c| c.label == o.label) else {
            continue;
        };
        let mut w: Vec<f64> = vec![cs.n_unsupported as f64];
        w.extend(cs.supports.iter().map(|s| {
            let ok = support_kind(s.predicate) == Some(SupportKind::Contact) && structural(&s.parent);
            if ok {
                s.count as f64
            } else {
                0.0
            }
        }));
        let Some(k) = pick(rng, &w) else { continue };
        if k == 0 {
            continue;
        }
        let opt = &cs.supports[k - 1];
        let ro = o.rule_object();
        let touching: Vec<&SynthObject> = objects
            .iter()
            .filter(|p| {
                p.id != o.id && p.label == opt.parent && rules::support_holds(opt.predicate, &ro, &p.rule_object())
            })
            .collect();
        if !touching.is_empty() {
            out.push((o.id, touching[rng.gen_range(0..touching.len())].id, opt.predicate));
        }
    }
    out
}
