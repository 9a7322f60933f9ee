//! The object confusion matrix: how often each ground-truth class is predicted (top-1) as each
//! class, over every object of the evaluated scenes; written as CSV and as a labelled heatmap.

use crate::heatmap::{write_heatmap, write_legible_heatmap, Heatmap};
use crate::metrics::ScenePrediction;
use crate::{EvalError, Result};
use ksgn_vocab::LabelSet;
use std::path::Path;

/// `counts[gt * n_classes + predicted]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectConfusion {
    pub n_classes: usize,
    pub counts: Vec<u64>,
}

impl ObjectConfusion {
    /// Counts the top-1 prediction of every object (ties to the lower class index, as argmax).
    pub fn of(preds: &[ScenePrediction], n_classes: usize) -> Result<ObjectConfusion> {
        let mut counts = vec![0u64; n_classes * n_classes];
        for p in preds {
            let bad = |msg: String| EvalError::BadScene { scan_id: p.scan_id.clone(), msg };
            if p.n_classes != n_classes || p.object_probs.len() != p.object_labels.len() * n_classes {
                return Err(bad(format!(
                    "{} object probabilities for {} objects of {n_classes} classes",
                    p.object_probs.len(),
                    p.object_labels.len()
                )));
            }
            for (i, &gt) in p.object_labels.iter().enumerate() {
                let gt = usize::try_from(gt)
                    .ok()
                    .filter(|&g| g < n_classes)
                    .ok_or_else(|| bad(format!("object {i}: class {gt} out of range")))?;
                let row = &p.object_probs[i * n_classes..(i + 1) * n_classes];
                let top = row.iter().enumerate().fold(0, |best, (k, &v)| if v > row[best] { k } else { best });
                counts[gt * n_classes + top] += 1;
            }
        }
        Ok(ObjectConfusion { n_classes, counts })
    }

    /// `confusion.csv`: a header `ground truth \ predicted,<class>...`, then one row per class.
    pub fn write_csv(&self, labels: &LabelSet, path: &Path) -> Result<()> {
        let csv_err = |source| EvalError::Csv { path: path.to_path_buf(), source };
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut header = vec!["ground truth \\ predicted".to_string()];
        header.extend(labels.classes.iter().cloned());
        w.write_record(&header).map_err(csv_err)?;
        for (gt, name) in labels.classes.iter().enumerate() {
            let row = &self.counts[gt * self.n_classes..(gt + 1) * self.n_classes];
            w.write_record(std::iter::once(name.clone()).chain(row.iter().map(u64::to_string))).map_err(csv_err)?;
        }
        let bytes = w.into_inner().map_err(|e| csv_err(e.into_error().into()))?;
        Ok(ksgn_plumbing::write_atomic(path, &bytes)?)
    }

    /// The matrix as a heatmap, each row normalised by its class's objects (so rare classes are
    /// as visible as common ones); `title` names the run and split.
    pub fn write_png(&self, labels: &LabelSet, title: &str, path: &Path) -> Result<()> {
        let n = self.n_classes;
        let values: Vec<f64> = (0..n * n)
            .map(|k| {
                let total: u64 = self.counts[(k / n) * n..(k / n + 1) * n].iter().sum();
                if total == 0 {
                    0.0
                } else {
                    self.counts[k] as f64 / total as f64
                }
            })
            .collect();
        let map = Heatmap {
            title,
            rows: &labels.classes,
            cols: &labels.classes,
            row_axis: "ground truth",
            col_axis: "predicted (top-1)",
            values: &values,
            max: 1.0,
            value_label: "share of row",
        };
        write_heatmap(&map, path)
    }
}

impl ObjectConfusion {
    /// The `n` classes most involved in confusions, most first: by objects of the class
    /// predicted as another plus objects of another class predicted as it (ties: lower index).
    /// Classes never confused are left out, so there may be fewer than `n`.
    pub fn most_confused(&self, n: usize) -> Vec<usize> {
        let k = self.n_classes;
        let mut score = vec![0u64; k];
        for gt in 0..k {
            for p in (0..k).filter(|&p| p != gt) {
                let c = self.counts[gt * k + p];
                score[gt] += c;
                score[p] += c;
            }
        }
        let mut classes: Vec<usize> = (0..k).filter(|&c| score[c] > 0).collect();
        classes.sort_by(|&a, &b| score[b].cmp(&score[a]).then(a.cmp(&b)));
        classes.truncate(n);
        classes
    }

    /// The matrix of the [`ObjectConfusion::most_confused`] `n` classes as a legible heatmap
    /// (large cells, names at 13 px, each cell's percentage written in it), rows and columns in
    /// that order; each row is the share of all of the class's objects, so a row sums to less
    /// than 100 % when some went to a class outside the picture. Nothing is written when no
    /// object was confused; returns the classes drawn.
    pub fn write_top_png(&self, labels: &LabelSet, title: &str, n: usize, path: &Path) -> Result<Vec<usize>> {
        let top = self.most_confused(n);
        if top.is_empty() {
            return Ok(top);
        }
        let k = self.n_classes;
        let values: Vec<f64> = top
            .iter()
            .flat_map(|&gt| {
                let total: u64 = self.counts[gt * k..(gt + 1) * k].iter().sum();
                top.iter().map(move |&p| if total == 0 { 0.0 } else { self.counts[gt * k + p] as f64 / total as f64 })
            })
            .collect();
        let names: Vec<String> = top.iter().map(|&c| labels.classes[c].clone()).collect();
        let title = format!("{title}: the {} most confused of {k} classes", top.len());
        let map = Heatmap {
            title: &title,
            rows: &names,
            cols: &names,
            row_axis: "ground truth",
            col_axis: "predicted (top-1)",
            values: &values,
            max: 1.0,
            value_label: "% of row",
        };
        write_legible_heatmap(&map, path)?;
        Ok(top)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(probs: Vec<f32>, labels: Vec<i64>) -> ScenePrediction {
        ScenePrediction {
            scan_id: "s".into(),
            n_classes: 3,
            n_predicates: 0,
            object_probs: probs,
            object_labels: labels,
            edges: vec![],
            predicate_probs: vec![],
            predicate_targets: vec![],
            gt_triplets: vec![],
        }
    }

    /// Hand-made: object 0 (class 0) predicted 2, object 1 (class 1) predicted 1, object 2
    /// (class 0) predicted 0 with a tie broken to the lower index.
    #[test]
    fn counts_top_one_per_ground_truth_class() {
        let p = scene(vec![0.1, 0.2, 0.7, 0.1, 0.8, 0.1, 0.4, 0.4, 0.2], vec![0, 1, 0]);
        let c = ObjectConfusion::of(&[p], 3).unwrap();
        assert_eq!(c.counts, vec![1, 0, 1, 0, 1, 0, 0, 0, 0]);
        // Class 0 was confused once (as 2), so 0 and 2 are the confused classes; 1 never was.
        assert_eq!(c.most_confused(30), [0, 2]);
        assert_eq!(c.most_confused(1), [0]);
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("top.png");
        let labels = ksgn_vocab::Setting::O27R7.labels();
        let big = ObjectConfusion {
            n_classes: labels.n_classes(),
            counts: {
                let n = labels.n_classes();
                let mut v = vec![0u64; n * n];
                (v[n + 2], v[2 * n + 1], v[3 * n + 3]) = (5, 1, 9); // 1 ↔ 2 confused, 3 always right
                v
            },
        };
        assert_eq!(big.write_top_png(labels, "t", 30, &png).unwrap(), [1, 2]);
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
        let none = ObjectConfusion { n_classes: 3, counts: vec![2, 0, 0, 0, 1, 0, 0, 0, 0] };
        assert!(none.write_top_png(labels, "t", 30, &dir.path().join("none.png")).unwrap().is_empty());
        assert!(!dir.path().join("none.png").exists());
        let bad = scene(vec![0.1; 9], vec![0, 3, 0]);
        let e = ObjectConfusion::of(&[bad], 3).unwrap_err().to_string();
        assert!(e.contains("scan s") && e.contains("object 1: class 3"), "{e}");
    }
}
