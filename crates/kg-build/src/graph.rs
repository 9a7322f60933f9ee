//! The in-memory knowledge graph, shared with `ksgn-model` (which turns it into tensors).
//!
//! Node sets for a setting with C classes and R predicate outputs: C commonsense entities (the
//! classes, in the setting's order) and R + 1 commonsense predicates (`none` at node 0, then the
//! outputs; see `ksgn_vocab::label_set`). Every adjacency block is stacked `[K, N_src, N_dst]`,
//! **row = sender, column = receiver** (as GB-Net), weights in [0, 1], not yet in-weight
//! normalised (the model normalises per receiver at load time, as GB-Net;
//! docs/reference-implementations.md §5.2).

use serde::{Deserialize, Serialize};

/// A stack of K dense matrices `[K, rows, cols]`, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Matrix3 {
    pub k: usize,
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
}

impl Matrix3 {
    pub fn zeros(k: usize, rows: usize, cols: usize) -> Self {
        Self { k, rows, cols, data: vec![0.0; k * rows * cols] }
    }
    pub fn get(&self, t: usize, r: usize, c: usize) -> f32 {
        self.data[(t * self.rows + r) * self.cols + c]
    }
    pub fn set(&mut self, t: usize, r: usize, c: usize, v: f32) {
        self.data[(t * self.rows + r) * self.cols + c] = v;
    }
    pub fn shape(&self) -> [usize; 3] {
        [self.k, self.rows, self.cols]
    }

    /// The types of `parts` stacked in order: `[Σ k, rows, cols]` (all parts share rows, cols).
    pub fn stacked(parts: &[&Matrix3]) -> Matrix3 {
        let (rows, cols) = (parts[0].rows, parts[0].cols);
        let mut m = Matrix3::zeros(0, rows, cols);
        for p in parts {
            assert_eq!((p.rows, p.cols), (rows, cols), "stacked blocks share a shape");
            m.k += p.k;
            m.data.extend_from_slice(&p.data);
        }
        m
    }

    /// Type `t` alone, `[1, rows, cols]`.
    pub fn layer(&self, t: usize) -> Matrix3 {
        let n = self.rows * self.cols;
        Matrix3 { k: 1, rows: self.rows, cols: self.cols, data: self.data[t * n..(t + 1) * n].to_vec() }
    }
}

/// Where the edges of one adjacency type come from (for per-source ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeSource {
    VisualGenome,
    ConceptNet,
    WordNet,
    Manual,
    DatasetStatistics,
}

/// Name and source of one adjacency type, e.g. `("vg_subject_object", VisualGenome)`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeType {
    pub name: String,
    pub source: EdgeSource,
}

impl EdgeType {
    pub fn new(name: &str, source: EdgeSource) -> Self {
        EdgeType { name: name.into(), source }
    }
}

/// Which knowledge graph this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KgVariant {
    /// Built from VG / ConceptNet / WordNet (the paper's external KG).
    External,
    /// All-zero adjacencies of the same shapes, learned by the model (the paper's internal KG).
    Internal,
    /// Co-occurrence statistics of the training annotations (ablation).
    Stats,
}

/// The knowledge graph of one setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnowledgeGraph {
    pub setting: ksgn_vocab::Setting,
    pub variant: KgVariant,
    /// Entity → entity `[3, C, C]` (VG subject→object, VG object→subject, ConceptNet RelatedTo).
    pub obj_obj: Matrix3,
    /// Entity → predicate `[2, C, R+1]` (VG subject-of, object-of).
    pub obj_pred: Matrix3,
    /// Predicate → entity `[2, R+1, C]` (VG predicate-has-subject, has-object).
    pub pred_obj: Matrix3,
    /// Predicate → predicate `[2, R+1, R+1]` (category matrix, WordNet Wu-Palmer).
    pub pred_pred: Matrix3,
    /// One entry per type of each block, in stacking order.
    pub obj_obj_types: Vec<EdgeType>,
    pub obj_pred_types: Vec<EdgeType>,
    pub pred_obj_types: Vec<EdgeType>,
    pub pred_pred_types: Vec<EdgeType>,
    /// `[C, D]` GloVe features of the class names (mean over tokens).
    pub obj_embedding: Vec<f32>,
    /// `[R+1, D]` GloVe features of the predicate names (`none` = zero row).
    pub pred_embedding: Vec<f32>,
    /// Embedding width D.
    pub embedding_dim: usize,
}
