//! Validation, file format and exports of [`KnowledgeGraph`].
//!
//! **safetensors layout** (all float32, row-major; row = sender, column = receiver):
//! `obj_obj [K_oo, C, C]`, `obj_pred [K_op, C, R+1]`, `pred_obj [K_po, R+1, C]`,
//! `pred_pred [K_pp, R+1, R+1]`, `obj_embedding [C, D]`, `pred_embedding [R+1, D]`. The metadata
//! holds `format` (`ksgn-kg/1`), `setting`, `variant`, `class_names` and `predicate_names` (JSON
//! lists, node order) and `edge_types` (JSON: block → list of {name, source}, stacking order).

use crate::error::{KgError, Result};
use crate::graph::{EdgeType, KgVariant, KnowledgeGraph, Matrix3};
use crate::sources::{KgManifest, SourceRecord, TensorInfo};
use ksgn_plumbing::write_atomic;
use ksgn_vocab::Setting;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "ksgn-kg/1";

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl KnowledgeGraph {
    /// The one constructor: the four blocks `[obj_obj, obj_pred, pred_obj, pred_pred]`, each a
    /// matrix with its edge types in stacking order, and the node features `[C, D]` (classes)
    /// and `[R+1, D]` (predicates). It does not validate: a graph for a setting is checked with
    /// [`KnowledgeGraph::validate`], a test graph of other sizes is not.
    pub fn new(
        setting: Setting,
        variant: KgVariant,
        blocks: [(Matrix3, Vec<EdgeType>); 4],
        [obj_embedding, pred_embedding]: [Vec<f32>; 2],
        embedding_dim: usize,
    ) -> KnowledgeGraph {
        let [(obj_obj, obj_obj_types), (obj_pred, obj_pred_types), (pred_obj, pred_obj_types), (pred_pred, pred_pred_types)] =
            blocks;
        KnowledgeGraph {
            setting,
            variant,
            obj_obj,
            obj_pred,
            pred_obj,
            pred_pred,
            obj_obj_types,
            obj_pred_types,
            pred_obj_types,
            pred_pred_types,
            obj_embedding,
            pred_embedding,
            embedding_dim,
        }
    }

    /// `(block name, matrix, types)` in file order.
    pub fn blocks(&self) -> [(&'static str, &Matrix3, &[EdgeType]); 4] {
        [
            ("obj_obj", &self.obj_obj, &self.obj_obj_types),
            ("obj_pred", &self.obj_pred, &self.obj_pred_types),
            ("pred_obj", &self.pred_obj, &self.pred_obj_types),
            ("pred_pred", &self.pred_pred, &self.pred_pred_types),
        ]
    }

    pub fn n_classes(&self) -> usize {
        self.obj_obj.rows
    }
    pub fn n_pred_nodes(&self) -> usize {
        self.pred_pred.rows
    }

    /// Checks shapes against the setting, type counts, value range [0, 1] and finiteness.
    pub fn validate(&self) -> Result<()> {
        let l = self.setting.labels();
        let (c, p, d) = (l.n_classes(), l.n_predicates() + 1, self.embedding_dim);
        let bad = |m: String| Err(KgError::Invalid(m));
        let want = [(c, c), (c, p), (p, c), (p, p)];
        for ((name, m, types), (r, cc)) in self.blocks().into_iter().zip(want) {
            if (m.rows, m.cols) != (r, cc) || m.data.len() != m.k * r * cc {
                return bad(format!("{name}: shape {:?} (data {}), expected [K, {r}, {cc}]", m.shape(), m.data.len()));
            }
            if types.len() != m.k {
                return bad(format!("{name}: {} edge types for {} stacked matrices", types.len(), m.k));
            }
            if let Some(x) = m.data.iter().find(|x| !(0.0..=1.0).contains(*x)) {
                return bad(format!("{name}: weight {x} outside [0, 1]"));
            }
        }
        if self.obj_embedding.len() != c * d || self.pred_embedding.len() != p * d {
            return bad(format!(
                "embeddings: {} / {} values, expected [{c}, {d}] / [{p}, {d}]",
                self.obj_embedding.len(),
                self.pred_embedding.len()
            ));
        }
        if self.obj_embedding.iter().chain(&self.pred_embedding).any(|x| !x.is_finite()) {
            return bad("embeddings: non-finite value".into());
        }
        Ok(())
    }

    /// The internal (learned) knowledge graph: all-zero adjacencies of the same shapes and edge
    /// types as `from`, the same node features.
    pub fn internal(setting: Setting, from: &KnowledgeGraph) -> Result<KnowledgeGraph> {
        if from.setting != setting {
            return Err(KgError::Invalid(format!("internal graph for {setting} from a {} graph", from.setting)));
        }
        let zero = |m: &Matrix3, t: &[EdgeType]| (Matrix3::zeros(m.k, m.rows, m.cols), t.to_vec());
        let blocks = from.blocks().map(|(_, m, t)| zero(m, t));
        let features = [from.obj_embedding.clone(), from.pred_embedding.clone()];
        Ok(KnowledgeGraph::new(setting, KgVariant::Internal, blocks, features, from.embedding_dim))
    }

    fn tensor_list(&self) -> Vec<(String, Vec<usize>, &[f32], String)> {
        let (c, p, d) = (self.n_classes(), self.n_pred_nodes(), self.embedding_dim);
        let mut v: Vec<(String, Vec<usize>, &[f32], String)> = self
            .blocks()
            .into_iter()
            .map(|(name, m, types)| {
                let names: Vec<&str> = types.iter().map(|t| t.name.as_str()).collect();
                (
                    name.to_string(),
                    m.shape().to_vec(),
                    m.data.as_slice(),
                    format!("row = sender, column = receiver; types: {}", names.join(", ")),
                )
            })
            .collect();
        v.push((
            "obj_embedding".into(),
            vec![c, d],
            &self.obj_embedding,
            "GloVe mean over name tokens, class order".into(),
        ));
        v.push((
            "pred_embedding".into(),
            vec![p, d],
            &self.pred_embedding,
            "GloVe mean over name tokens; row 0 = none = zeros".into(),
        ));
        v
    }

    /// Manifest of this graph (sources supplied by the builder).
    pub fn manifest(&self, sources: Vec<SourceRecord>) -> KgManifest {
        let l = self.setting.labels();
        let mut edge_types = BTreeMap::new();
        let mut nonzeros = BTreeMap::new();
        for (name, m, types) in self.blocks() {
            edge_types.insert(name.to_string(), types.to_vec());
            let n = m.rows * m.cols;
            nonzeros.insert(
                name.to_string(),
                (0..m.k).map(|t| m.data[t * n..(t + 1) * n].iter().filter(|x| **x != 0.0).count()).collect(),
            );
        }
        KgManifest {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            setting: self.setting,
            variant: self.variant,
            n_classes: self.n_classes(),
            n_predicate_nodes: self.n_pred_nodes(),
            embedding_dim: self.embedding_dim,
            class_names: l.classes.clone(),
            predicate_names: l.kg_predicate_names().into_iter().map(str::to_string).collect(),
            tensors: self
                .tensor_list()
                .into_iter()
                .map(|(name, shape, _, doc)| TensorInfo { name, shape, doc })
                .collect(),
            edge_types,
            sources,
            nonzeros,
        }
    }

    /// Saves as safetensors (atomically); see the module doc for the layout.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.validate()?;
        let list = self.tensor_list();
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> =
            list.iter().map(|(n, s, d, _)| (n.clone(), s.clone(), f32_bytes(d))).collect();
        let views: Vec<(String, TensorView)> = bytes
            .iter()
            .map(|(n, s, b)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<std::result::Result<_, _>>()
            .map_err(|source| safetensors_error(path, "tensor view", source))?;
        let l = self.setting.labels();
        let types: BTreeMap<&str, &[EdgeType]> = self.blocks().into_iter().map(|(n, _, t)| (n, t)).collect();
        let meta: HashMap<String, String> = [
            ("format".to_string(), FORMAT.to_string()),
            ("setting".into(), self.setting.name().into()),
            ("variant".into(), serde_json::to_value(self.variant).unwrap().as_str().unwrap_or_default().to_string()),
            ("class_names".into(), serde_json::to_string(&l.classes).unwrap()),
            ("predicate_names".into(), serde_json::to_string(&l.kg_predicate_names()).unwrap()),
            ("edge_types".into(), serde_json::to_string(&types).unwrap()),
        ]
        .into_iter()
        .collect();
        let data = safetensors::serialize(views, &Some(meta))
            .map_err(|source| safetensors_error(path, "serialisation", source))?;
        Ok(write_atomic(path, &sorted_header(data))?)
    }

    /// Loads a file written by [`KnowledgeGraph::save`], checking format, names and shapes.
    pub fn load(path: &Path) -> Result<KnowledgeGraph> {
        let bytes = std::fs::read(path).map_err(|e| KgError::io(path, e))?;
        // The layout check first: the safetensors reader's own errors give no byte or file.
        ksgn_plumbing::check_safetensors(path, &bytes)?;
        let bad = |m: String| KgError::Format { file: path.to_path_buf(), msg: m };
        let (_, header) =
            SafeTensors::read_metadata(&bytes).map_err(|source| safetensors_error(path, "header", source))?;
        let meta = header.metadata().clone().ok_or_else(|| bad("no metadata".into()))?;
        let get = |k: &str| meta.get(k).cloned().ok_or_else(|| bad(format!("metadata key '{k}' missing")));
        if get("format")? != FORMAT {
            return Err(bad(format!("format '{}' is not {FORMAT}", get("format")?)));
        }
        let json = |key: &'static str| move |source| KgError::Metadata { file: path.to_path_buf(), key, source };
        let setting: Setting =
            get("setting")?.parse().map_err(|source| KgError::Setting { file: path.to_path_buf(), source })?;
        let variant: KgVariant =
            serde_json::from_value(serde_json::Value::String(get("variant")?)).map_err(json("variant"))?;
        let classes: Vec<String> = serde_json::from_str(&get("class_names")?).map_err(json("class_names"))?;
        if classes != setting.labels().classes {
            return Err(bad(format!("class names differ from the {setting} label set")));
        }
        let mut types: BTreeMap<String, Vec<EdgeType>> =
            serde_json::from_str(&get("edge_types")?).map_err(json("edge_types"))?;
        let st = SafeTensors::deserialize(&bytes).map_err(|source| safetensors_error(path, "data", source))?;
        let tensor = |name: &str, rank: usize| -> Result<(Vec<usize>, Vec<f32>)> {
            let t = st.tensor(name).map_err(|source| safetensors_error(path, &format!("tensor '{name}'"), source))?;
            if t.dtype() != Dtype::F32 || t.shape().len() != rank {
                return Err(bad(format!(
                    "tensor '{name}' is {:?} {:?}, expected F32 of rank {rank}",
                    t.dtype(),
                    t.shape()
                )));
            }
            Ok((
                t.shape().to_vec(),
                t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
            ))
        };
        let m3 = |name: &str| -> Result<Matrix3> {
            let (s, data) = tensor(name, 3)?;
            Ok(Matrix3 { k: s[0], rows: s[1], cols: s[2], data })
        };
        let (es, obj_embedding) = tensor("obj_embedding", 2)?;
        let (_, pred_embedding) = tensor("pred_embedding", 2)?;
        let mut take = |n: &str| types.remove(n).ok_or_else(|| bad(format!("edge types of '{n}' missing")));
        let blocks = [
            (m3("obj_obj")?, take("obj_obj")?),
            (m3("obj_pred")?, take("obj_pred")?),
            (m3("pred_obj")?, take("pred_obj")?),
            (m3("pred_pred")?, take("pred_pred")?),
        ];
        let kg = KnowledgeGraph::new(setting, variant, blocks, [obj_embedding, pred_embedding], es[1]);
        kg.validate().map_err(|e| KgError::Inconsistent { file: path.to_path_buf(), source: Box::new(e) })?;
        Ok(kg)
    }

    /// Writes every tensor as `<dir>/<name>.npy` (v1.0, `<f4`, C order) plus `<dir>/kg_meta.json`
    /// (names, edge types); returns the written paths.
    pub fn export_npy(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        let mut out = Vec::new();
        for (name, shape, data, _) in self.tensor_list() {
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
            while (10 + header.len() + 1) % 64 != 0 {
                header.push(' ');
            }
            header.push('\n');
            let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
            bytes.extend((header.len() as u16).to_le_bytes());
            bytes.extend(header.as_bytes());
            bytes.extend(f32_bytes(data));
            let p = dir.join(format!("{name}.npy"));
            write_atomic(&p, &bytes)?;
            out.push(p);
        }
        let p = dir.join("kg_meta.json");
        let meta = serde_json::to_vec_pretty(&self.manifest(Vec::new()))
            .map_err(|source| KgError::JsonWrite { file: p.clone(), source })?;
        write_atomic(&p, &meta)?;
        out.push(p);
        Ok(out)
    }
}

fn safetensors_error(file: &Path, what: &str, source: safetensors::SafeTensorError) -> KgError {
    KgError::Safetensors { file: file.to_path_buf(), what: what.to_string(), source }
}

/// `safetensors::serialize` writes its JSON header from a `HashMap`, in a random order: re-emit
/// it with sorted keys (serde_json's map is ordered) so that the same graph always gives the same
/// bytes. Tensor offsets are relative to the data section, which is unchanged.
fn sorted_header(data: Vec<u8>) -> Vec<u8> {
    let n = u64::from_le_bytes(data[..8].try_into().expect("8-byte length")) as usize;
    let header: serde_json::Value = serde_json::from_slice(&data[8..8 + n]).expect("safetensors writes JSON");
    let mut text = serde_json::to_vec(&header).expect("a JSON value serialises");
    // safetensors pads the header with spaces to a multiple of 8 bytes.
    text.resize(text.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + text.len() + data.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&data[8 + n..]);
    out
}
