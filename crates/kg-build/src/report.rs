//! Markdown report, manifest JSON and one heatmap PNG per adjacency type.

use crate::coverage::CoverageReport;
use crate::error::{KgError, Result};
use crate::graph::{KnowledgeGraph, Matrix3};
use crate::sources::KgManifest;
use ksgn_plumbing::write_atomic;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Fraction of non-zero entries of type `t`.
pub fn density(m: &Matrix3, t: usize) -> f64 {
    let n = m.rows * m.cols;
    m.data[t * n..(t + 1) * n].iter().filter(|x| **x != 0.0).count() as f64 / n.max(1) as f64
}

/// Whether type `t` is symmetric (square blocks only).
pub fn is_symmetric(m: &Matrix3, t: usize) -> bool {
    m.rows == m.cols && (0..m.rows).all(|r| (0..m.cols).all(|c| m.get(t, r, c) == m.get(t, c, r)))
}

/// Type `t` of block `m` as a labelled heatmap (names on both axes, a colour bar to the
/// block's largest weight; negative weights, which only a learned graph has, in red).
fn heatmap(
    m: &Matrix3,
    t: usize,
    title: &str,
    names: (&[String], &[String]),
    path: &Path,
    value_label: &str,
) -> Result<()> {
    let n = m.rows * m.cols;
    let values: Vec<f64> = m.data[t * n..(t + 1) * n].iter().map(|&v| v as f64).collect();
    let max = values.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let map = ksgn_eval::heatmap::Heatmap {
        title,
        rows: names.0,
        cols: names.1,
        row_axis: "from (subject)",
        col_axis: "to (object)",
        values: &values,
        max: if max > 0.0 { max } else { 1.0 },
        value_label,
    };
    Ok(ksgn_eval::heatmap::write_heatmap(&map, path)?)
}

/// The names of a block's two sides (`obj` → classes, `pred` → predicate nodes).
fn block_axes<'a>(name: &str, classes: &'a [String], preds: &'a [String]) -> (&'a [String], &'a [String]) {
    let axis = |side: &str| if side == "obj" { classes } else { preds };
    let (from, to) = name.split_once('_').expect("blocks are named <from>_<to>");
    (axis(from), axis(to))
}

/// One heatmap per adjacency type of `kg`, `heatmap_<stem>_<block>_<type>.png` in `out_dir`
/// (titled by `stem`, the colour bar labelled `value_label`); returns the paths. For a graph
/// whose weights were learned (a trained KSGN internal run's) as well as a built one.
pub fn write_heatmaps(kg: &KnowledgeGraph, out_dir: &Path, stem: &str, value_label: &str) -> Result<Vec<PathBuf>> {
    ksgn_plumbing::create_dir_all(out_dir)?;
    let l = kg.setting.labels();
    let preds: Vec<String> = l.kg_predicate_names().iter().map(|p| p.to_string()).collect();
    let mut written = Vec::new();
    for (name, m, types) in kg.blocks() {
        for (t, ty) in types.iter().enumerate() {
            let png = out_dir.join(format!("heatmap_{stem}_{name}_{t}_{}.png", ty.name));
            let title = format!("{stem} {name} type {t} ({})", ty.name);
            heatmap(m, t, &title, block_axes(name, &l.classes, &preds), &png, value_label)?;
            written.push(png);
        }
    }
    Ok(written)
}

/// Writes `report_<setting>_<variant>.md`, `manifest_<setting>_<variant>.json` and
/// `heatmap_<setting>_<variant>_<block>_<type>.png` into `out_dir`; returns the paths.
pub fn write_report(
    kg: &KnowledgeGraph,
    manifest: &KgManifest,
    coverage: &CoverageReport,
    out_dir: &Path,
) -> Result<Vec<PathBuf>> {
    ksgn_plumbing::create_dir_all(out_dir)?;
    let stem = format!("{}_{}", kg.setting.name(), serde_json::to_value(kg.variant).unwrap().as_str().unwrap_or("kg"));
    let mut written = Vec::new();
    let mut md = String::new();
    let _ = writeln!(md, "# Knowledge graph `{stem}`\n");
    let _ = writeln!(
        md,
        "{} classes, {} predicate nodes (`none` = 0), GloVe {}d.\n",
        kg.n_classes(),
        kg.n_pred_nodes(),
        kg.embedding_dim
    );
    sources_section(&mut md, manifest);
    matrices_section(&mut md, kg, &stem, out_dir, &mut written)?;
    strongest_edges_section(&mut md, kg);
    coverage_section(&mut md, coverage);
    let md_path = out_dir.join(format!("report_{stem}.md"));
    write_atomic(&md_path, md.as_bytes())?;
    written.push(md_path);
    let man_path = out_dir.join(format!("manifest_{stem}.json"));
    let json_err = |source| KgError::JsonWrite { file: man_path.clone(), source };
    let mut json = serde_json::to_value(manifest).map_err(json_err)?;
    json["coverage"] = serde_json::to_value(coverage).map_err(json_err)?;
    write_atomic(&man_path, &serde_json::to_vec_pretty(&json).map_err(json_err)?)?;
    written.push(man_path);
    Ok(written)
}

/// The report's table of the graph's sources.
fn sources_section(md: &mut String, manifest: &KgManifest) {
    let _ =
        writeln!(md, "## Sources\n\n| source | kind | version | bytes | sha256 | note |\n|---|---|---|---|---|---|");
    for s in &manifest.sources {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | `{}` | {} |",
            s.source,
            s.kind,
            s.version,
            s.bytes,
            &s.sha256[..16.min(s.sha256.len())],
            s.note
        );
    }
}

/// One row per block and edge type, with its heatmap (drawn into `out_dir`, added to `written`).
fn matrices_section(
    md: &mut String,
    kg: &KnowledgeGraph,
    stem: &str,
    out_dir: &Path,
    written: &mut Vec<PathBuf>,
) -> Result<()> {
    let l = kg.setting.labels();
    let (classes, preds) = (&l.classes, l.kg_predicate_names());
    let _ = writeln!(md, "\n## Matrices\n\n| block | k | type | source | shape | non-zeros | density | max | symmetric | heatmap |\n|---|---|---|---|---|---|---|---|---|---|");
    for (name, m, types) in kg.blocks() {
        for (t, ty) in types.iter().enumerate() {
            let n = m.rows * m.cols;
            let vals = &m.data[t * n..(t + 1) * n];
            let nnz = vals.iter().filter(|x| **x != 0.0).count();
            let max = vals.iter().copied().fold(0.0f32, f32::max);
            let png = out_dir.join(format!("heatmap_{stem}_{name}_{t}_{}.png", ty.name));
            let pred_names: Vec<String> = preds.iter().map(|p| p.to_string()).collect();
            // The internal graph's weights are all zero until a run learns them: no picture of
            // nothing (a trained run's evaluation draws the learned ones).
            let picture = if kg.variant == crate::KgVariant::Internal {
                "learned in training; drawn by the evaluation of a KSGN internal run".to_string()
            } else {
                let title = format!("{stem} {name} type {t} ({})", ty.name);
                heatmap(m, t, &title, block_axes(name, classes, &pred_names), &png, "edge weight")?;
                written.push(png.clone());
                format!("![]({})", png.file_name().unwrap().to_string_lossy())
            };
            let _ = writeln!(
                md,
                "| {name} | {t} | {} | {:?} | {}×{} | {nnz} | {:.4} | {max:.3} | {} | {picture} |",
                ty.name,
                ty.source,
                m.rows,
                m.cols,
                density(m, t),
                if m.rows == m.cols {
                    if is_symmetric(m, t) {
                        "yes"
                    } else {
                        "no"
                    }
                } else {
                    "–"
                },
            );
        }
    }
    Ok(())
}

/// The three strongest outgoing edges of every class per type.
fn strongest_edges_section(md: &mut String, kg: &KnowledgeGraph) {
    let l = kg.setting.labels();
    let (classes, preds) = (&l.classes, l.kg_predicate_names());
    let _ =
        writeln!(md, "\n## Strongest edges per class (top 3 outgoing per type, object→object and object→predicate)\n");
    for (i, c) in classes.iter().enumerate() {
        let mut parts = Vec::new();
        for (name, m, types) in kg.blocks().into_iter().take(2) {
            for (t, ty) in types.iter().enumerate() {
                let mut e: Vec<(usize, f32)> = (0..m.cols).map(|j| (j, m.get(t, i, j))).filter(|x| x.1 > 0.0).collect();
                e.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                if e.is_empty() {
                    continue;
                }
                let names: Vec<String> = e
                    .iter()
                    .take(3)
                    .map(|&(j, w)| format!("{} {w:.2}", if name == "obj_obj" { classes[j].as_str() } else { preds[j] }))
                    .collect();
                parts.push(format!("{}: {}", ty.name, names.join(", ")));
            }
        }
        let _ = writeln!(md, "- **{c}**: {}", if parts.is_empty() { "no edges".to_string() } else { parts.join("; ") });
    }
}

/// What the sources cover and which names stayed unmapped.
fn coverage_section(md: &mut String, coverage: &CoverageReport) {
    let _ = writeln!(md, "\n## Coverage and unmapped names\n");
    if !coverage.classes.is_empty() {
        let no_vg = coverage.classes_without_vg();
        let no_cn = coverage.classes_without_conceptnet();
        let _ = writeln!(
            md,
            "- Classes with a VG150 label: {} of {}. Without: {}.",
            coverage.classes.len() - no_vg.len(),
            coverage.classes.len(),
            no_vg.join(", ")
        );
        let _ = writeln!(
            md,
            "- ConceptNet RelatedTo pairs: {}; classes without a ConceptNet edge ({}; WordNet fallback, {} pairs): {}.",
            coverage.conceptnet_related_to_edges,
            no_cn.len(),
            coverage.wordnet_fallback_edges,
            no_cn.join(", ")
        );
        let miss: Vec<String> = coverage
            .classes
            .iter()
            .filter(|c| !c.glove_missing_tokens.is_empty())
            .map(|c| format!("{} ({})", c.name, c.glove_missing_tokens.join(" ")))
            .collect();
        let _ = writeln!(
            md,
            "- GloVe tokens missing: {}.",
            if miss.is_empty() { "none".to_string() } else { miss.join(", ") }
        );
        let no_vgp: Vec<&str> =
            coverage.predicates.iter().filter(|p| p.vg50.is_empty()).map(|p| p.name.as_str()).collect();
        let _ = writeln!(md, "- Predicates without a VG50 counterpart: {}.", no_vgp.join(", "));
        let _ = writeln!(md, "\n| class | WordNet | VG150 | match | VG count | ConceptNet | WN fallback |\n|---|---|---|---|---|---|---|");
        for c in &coverage.classes {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:?} | {} | {} | {} |",
                c.name,
                c.wordnet,
                c.vg150.as_deref().unwrap_or("–"),
                c.vg_match,
                c.vg_object_count.map_or("–".into(), |n| n.to_string()),
                c.conceptnet_edges,
                c.wordnet_fallback_edges
            );
        }
        let _ = writeln!(md, "\n| predicate | WordNet | VG50 |\n|---|---|---|");
        for p in &coverage.predicates {
            let _ = writeln!(
                md,
                "| {} | {} | {} |",
                p.name,
                p.wordnet,
                if p.vg50.is_empty() { "–".into() } else { p.vg50.join(", ") }
            );
        }
    }
    if coverage.vg_relationships > 0 {
        let _ = writeln!(
            md,
            "\n- VG dump: {} images, {} relationships, {} mapped.",
            coverage.vg_images, coverage.vg_relationships, coverage.vg_relationships_mapped
        );
        let top: Vec<String> = coverage.unmapped_vg_names.iter().take(30).map(|(n, k)| format!("{n} ({k})")).collect();
        let _ = writeln!(md, "- Most frequent unmapped VG object names: {}.", top.join(", "));
        let top: Vec<String> =
            coverage.unmapped_vg_predicates.iter().take(30).map(|(n, k)| format!("{n} ({k})")).collect();
        let _ = writeln!(md, "- Most frequent unmapped VG predicates: {}.", top.join(", "));
    }
    if let Some(s) = &coverage.conceptnet {
        let _ = writeln!(
            md,
            "- ConceptNet dump: {} lines, {} assertions, {} dirty lines skipped (first: {:?}).",
            s.lines,
            s.assertions,
            s.dirty,
            s.first_dirty.first()
        );
    }
}

/// What an external graph's knowledge actually is, in a few lines for the footnote of a results
/// table: which classes and predicates Visual Genome reaches, how much of the ConceptNet block
/// is ConceptNet and how much WordNet fallback, how sparse the Wu-Palmer block is, and each
/// source's kind (embedded sample, installed, or a user's file).
pub fn declaration(kg: &KnowledgeGraph, manifest: &KgManifest, coverage: &CoverageReport) -> String {
    let l = kg.setting.labels();
    let preds = l.kg_predicate_names();
    let c = kg.obj_obj.rows;
    // A class or predicate "has VG edges" if any VG-typed entry of its row or column is non-zero.
    let vg_layers = |m: &Matrix3, types: &[crate::graph::EdgeType]| -> Vec<usize> {
        (0..m.k).filter(|&t| types[t].source == crate::graph::EdgeSource::VisualGenome).collect()
    };
    let oo = vg_layers(&kg.obj_obj, &kg.obj_obj_types);
    let op = vg_layers(&kg.obj_pred, &kg.obj_pred_types);
    let class_has_vg: Vec<bool> = (0..c)
        .map(|i| {
            oo.iter().any(|&t| (0..c).any(|j| kg.obj_obj.get(t, i, j) > 0.0 || kg.obj_obj.get(t, j, i) > 0.0))
                || op.iter().any(|&t| (0..kg.obj_pred.cols).any(|p| kg.obj_pred.get(t, i, p) > 0.0))
        })
        .collect();
    let without_vg: Vec<&str> = (0..c).filter(|&i| !class_has_vg[i]).map(|i| l.classes[i].as_str()).collect();
    let preds_without_vg: Vec<&str> = (1..kg.obj_pred.cols)
        .filter(|&p| !op.iter().any(|&t| (0..c).any(|i| kg.obj_pred.get(t, i, p) > 0.0)))
        .map(|p| preds[p])
        .collect();
    let list = |names: &[&str], max: usize| {
        let mut s = names.iter().take(max).copied().collect::<Vec<_>>().join(", ");
        if names.len() > max {
            s.push_str(&format!(", … ({} more)", names.len() - max));
        }
        s
    };
    let (cn, fb) = (coverage.conceptnet_related_to_edges, coverage.wordnet_fallback_edges);
    let wup_t = kg.pred_pred_types.iter().position(|t| t.name == "wordnet_wup");
    let kind_of = |source: &str| {
        manifest
            .sources
            .iter()
            .filter(|r| r.source == source)
            .map(|r| format!("{} ({})", r.version, r.kind))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let mut s = String::new();
    let _ = writeln!(s, "Knowledge sources of the external graph ({}):", kg.setting);
    let _ = writeln!(
        s,
        "- Visual Genome, {}: {} of {c} classes have VG edges; none for {} classes ({}). Predicates with no VG edge: {}.",
        kind_of("visual_genome"),
        c - without_vg.len(),
        without_vg.len(),
        list(&without_vg, 12),
        if preds_without_vg.is_empty() { "none".to_string() } else { list(&preds_without_vg, 30) }
    );
    let share = if cn + fb > 0 { 100.0 * fb as f64 / (cn + fb) as f64 } else { 0.0 };
    let _ = writeln!(
        s,
        "- ConceptNet RelatedTo block, {}: {cn} ConceptNet pairs and {fb} WordNet-fallback pairs ({share:.0} % fallback); {} classes have no ConceptNet edge.",
        kind_of("conceptnet"),
        coverage.classes_without_conceptnet().len()
    );
    if let Some(t) = wup_t {
        let _ = writeln!(
            s,
            "- WordNet Wu-Palmer between predicates, {}: each predicate keeps its {} most similar (density {:.2}).",
            kind_of("wordnet"),
            crate::blocks::wordnet::WUP_TOP_K,
            density(&kg.pred_pred, t)
        );
    }
    let _ = writeln!(s, "- Node features: GloVe {}-d, {}.", kg.embedding_dim, kind_of("glove"));
    s
}
