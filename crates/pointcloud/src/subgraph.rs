//! Training-time sub-graph sampling of 3DSSG (docs/reference-implementations.md §2.3) over a
//! sample's candidate edges.
//!
//! Steps (the [M] variant, seeds included): draw `seeds` nodes uniformly with replacement and
//! dedupe; grow `hops` hops through the candidate-edge graph; if more than `max_nodes` nodes were
//! reached keep a uniform random subset of them; take every candidate edge inside the set; keep a
//! random fraction U(1 − `drop_edge`, 1) of those edges ([C]); cap at `max_edges` (random subset).
//! Nodes keep their original relative order, so node indices stay sorted by object id.
//!
//! Default `max_nodes = 9`: the 3DSSG_subset sub-scenes the paper trains on have 4–9 objects.

use ksgn_vocab::{SceneSample, CONTEXT_DIM};
use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, HashMap};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SubgraphConfig {
    /// Seed nodes drawn with replacement.
    pub seeds: usize,
    /// Neighbourhood hops from the seeds.
    pub hops: usize,
    /// Cap on nodes (random subset beyond it).
    pub max_nodes: usize,
    /// Cap on directed edges after dropping (random subset beyond it).
    pub max_edges: usize,
    /// Edges keep a random fraction U(1 − drop_edge, 1); 0 keeps all.
    pub drop_edge: f32,
}

impl Default for SubgraphConfig {
    fn default() -> Self {
        SubgraphConfig { seeds: 4, hops: 2, max_nodes: 9, max_edges: 512, drop_edge: 0.5 }
    }
}

/// Samples a sub-graph of `sample`; every array of the result is consistent with its new nodes
/// and edges (ground-truth triplets are restricted to the kept nodes, candidate or not).
pub fn sample_subgraph(sample: &SceneSample, cfg: &SubgraphConfig, rng: &mut impl Rng) -> SceneSample {
    let n = sample.n_objects();
    if n == 0 {
        return sample.clone();
    }
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &[s, o] in &sample.edges {
        adj[s as usize].push(o);
        adj[o as usize].push(s);
    }
    let mut reached: BTreeSet<u32> = (0..cfg.seeds.max(1)).map(|_| rng.gen_range(0..n as u32)).collect();
    let mut frontier: Vec<u32> = reached.iter().copied().collect();
    for _ in 0..cfg.hops {
        let mut next = Vec::new();
        for v in frontier {
            for &w in &adj[v as usize] {
                if reached.insert(w) {
                    next.push(w);
                }
            }
        }
        frontier = next;
    }
    let mut nodes: Vec<u32> = reached.into_iter().collect();
    if nodes.len() > cfg.max_nodes.max(1) {
        nodes.shuffle(rng);
        nodes.truncate(cfg.max_nodes.max(1));
        nodes.sort_unstable();
    }
    let new_index: HashMap<u32, u32> = nodes.iter().enumerate().map(|(i, &v)| (v, i as u32)).collect();
    let mut edge_ids: Vec<usize> = sample
        .edges
        .iter()
        .enumerate()
        .filter(|(_, [s, o])| new_index.contains_key(s) && new_index.contains_key(o))
        .map(|(k, _)| k)
        .collect();
    let drop = cfg.drop_edge.clamp(0.0, 1.0);
    if drop > 0.0 && !edge_ids.is_empty() {
        let frac = rng.gen_range((1.0 - drop)..=1.0);
        let keep = ((edge_ids.len() as f32 * frac).round() as usize).clamp(1, edge_ids.len());
        edge_ids.shuffle(rng);
        edge_ids.truncate(keep);
    }
    if edge_ids.len() > cfg.max_edges {
        edge_ids.shuffle(rng);
        edge_ids.truncate(cfg.max_edges);
    }
    edge_ids.sort_unstable();
    select(sample, &nodes, &edge_ids, &new_index)
}

/// Builds the sample of the given old node indices and old edge indices.
fn select(s: &SceneSample, nodes: &[u32], edge_ids: &[usize], new_index: &HashMap<u32, u32>) -> SceneSample {
    let (c, p, pu, r, d) = (s.channels, s.points_per_object, s.points_per_union, s.n_predicates, CONTEXT_DIM);
    let rows = |v: &[f32], width: usize, idx: &mut dyn Iterator<Item = usize>| -> Vec<f32> {
        idx.flat_map(|i| v[i * width..(i + 1) * width].iter().copied()).collect()
    };
    let node_iter = || nodes.iter().map(|&v| v as usize);
    let edge_iter = || edge_ids.iter().copied();
    SceneSample {
        scan_id: s.scan_id.clone(),
        object_ids: node_iter().map(|v| s.object_ids[v]).collect(),
        channels: c,
        points_per_object: p,
        points_per_union: pu,
        object_points: rows(&s.object_points, c * p, &mut node_iter()),
        object_context: rows(&s.object_context, d, &mut node_iter()),
        edges: edge_iter().map(|k| s.edges[k].map(|v| new_index[&v])).collect(),
        union_points: rows(&s.union_points, (c + 1) * pu, &mut edge_iter()),
        union_context: rows(&s.union_context, d, &mut edge_iter()),
        edge_descriptor: rows(&s.edge_descriptor, d, &mut edge_iter()),
        object_labels: node_iter().map(|v| s.object_labels[v]).collect(),
        predicate_targets: rows(&s.predicate_targets, r, &mut edge_iter()),
        n_predicates: r,
        gt_triplets: s
            .gt_triplets
            .iter()
            .filter_map(|t| Some([*new_index.get(&t[0])?, *new_index.get(&t[1])?, t[2]]))
            .collect(),
    }
}
