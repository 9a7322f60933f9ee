//! `ksgn train --print-config`: a run's config as a commented TOML template, every key with a
//! one-line comment and its value in the chosen preset, optional keys as commented-out examples.

use crate::config::TrainConfig;

/// `(table.key, comment)` of every key a [`TrainConfig`] serialises (a test keeps it complete).
const KEY_DOCS: &[(&str, &str)] = &[
    ("preset", "recipe the other values came from: quick (synthetic default, 2-core CPU) or paper"),
    ("setting", "label setting: o160r26 (160 classes, 26 predicates) or o27r7"),
    ("data", "a dataset root (3RScan/3DSSG layout) or a prep cache folder (`ksgn prep` prints it)"),
    ("seed", "fixes every random choice of the run (initialisation, sub-graphs, dropout)"),
    ("threads", "libtorch intra-op threads"),
    ("out", "run directory: config.toml, metrics.csv, train.jsonl, checkpoints/, eval-test/"),
    ("knowledge_graph", "KSGN with kg_mode internal or external: the graph file (`ksgn kg` writes it)"),
    ("model.model", "sgpn, sgfn or ksgn; the keys below depend on it"),
    ("model.point_widths", "hidden widths of the PointNets' per-point MLPs"),
    ("model.object_dim", "object feature width (object PointNet output)"),
    ("model.edge_dim", "edge feature width"),
    ("model.gcn_hidden", "TripletGCN hidden width"),
    ("model.gcn_layers", "number of TripletGCN layers"),
    ("model.classifier_widths", "hidden widths of the two-layer classifier heads"),
    ("model.classifier_dropout", "dropout inside the classifier heads"),
    (
        "model.mask_encoding",
        "SGPN: the union mask as value (one channel: 1 subject, 2 object, the reference) or one_hot (two indicators)",
    ),
    ("model.node_dim", "node feature width (PointNet output + 8 context features)"),
    ("model.edge_widths", "hidden widths of the edge-descriptor encoder (11 -> widths -> edge_dim)"),
    ("model.atten_dim", "attention (value) width"),
    ("model.heads", "attention heads (node_dim, edge_dim, atten_dim divisible by it)"),
    ("model.gnn_layers", "number of feature-wise attention layers"),
    ("model.atten_dropout", "dropout inside the attention MLP"),
    ("model.gnn_dropout", "dropout on node and edge features between layers"),
    ("model.point_dim", "PointNet output width (before the projection to hidden)"),
    ("model.hidden", "node state width H (messages H/4; divisible by 4)"),
    ("model.steps", "message-passing steps T"),
    ("model.top_k", "bridge entries kept per scene node (top-k of the softmax)"),
    ("model.kg_mode", "commonsense graph: none, internal (learned), external (fixed) or stats"),
    ("model.shared_send_mlp", "one send MLP for all four node types (the paper); false = one per type"),
    (
        "model.drop_sources",
        "ablation: leave out graph edges from these sources (visual_genome, concept_net, word_net, manual)",
    ),
    ("model.dropout", "dropout on the initial scene node states"),
    ("model.readout", "mlp (the paper: two-layer MLP heads on the scene states) or dot (GB-Net)"),
    (
        "model.deep_supervision",
        "KSGN: also supervise every readout that builds a bridge (the initial one, each step before the last)",
    ),
    ("optim.iterations", "training iterations (one scene each)"),
    ("optim.learning_rate", "Adam learning rate"),
    ("optim.lambda_obj", "weight of the object loss against the predicate loss (the paper's lambda)"),
    ("optim.class_weighting", "none, or reference (the 3DSSG reference's class weights)"),
    ("validation.interval", "validate and checkpoint every this many iterations, and at the end"),
    ("validation.best_metric", "validation metric that picks the best checkpoint (re, re_single, obj_at_1, ...)"),
    ("validation.patience", "stop after this many validations without a new best"),
    ("validation.checkpoint_interval", "also checkpoint (without validating) every this many iterations"),
    ("subgraph.enabled", "train on sampled sub-graphs of each scan (3DSSG reference)"),
    ("subgraph.sampler.seeds", "seed nodes drawn with replacement"),
    ("subgraph.sampler.hops", "neighbourhood hops from the seeds"),
    ("subgraph.sampler.max_nodes", "cap on nodes (a random subset beyond it)"),
    ("subgraph.sampler.max_edges", "cap on directed edges after dropping"),
    ("subgraph.sampler.drop_edge", "edges keep a random fraction U(1 - drop_edge, 1); 0 keeps all"),
    ("prep.points_per_object", "points sampled per object (when data is a dataset root)"),
    ("prep.points_per_union", "points sampled per object pair's union box"),
    ("prep.use_rgb", "six point channels (xyz + rgb) instead of three"),
    ("prep.max_edges_per_scan", "cap on directed candidate edges per scan (ground-truth pairs kept first)"),
    (
        "prep.edge_rule.rule",
        "candidate edges: distance (closest points within max_m, the paper) or bbox (boxes grown by margin_m overlap)",
    ),
    ("prep.edge_rule.max_m", "distance rule: metres"),
    ("prep.edge_rule.margin_m", "bbox rule: metres"),
];

/// Optional keys the presets leave unset: `(table, example line)`, written commented out.
const OPTIONAL: &[(&str, &str)] = &[
    ("", "knowledge_graph = \"results/kg/o160r26-external.safetensors\""),
    ("validation", "patience = 5"),
    ("validation", "checkpoint_interval = 1000"),
    ("prep", "max_edges_per_scan = 4096"),
];

fn doc(path: &str) -> Option<&'static str> {
    KEY_DOCS.iter().find(|(p, _)| *p == path).map(|(_, d)| *d)
}

/// The key of a `key = value` line, if it is one.
fn key_of(line: &str) -> Option<&str> {
    let (k, _) = line.split_once(" = ")?;
    (!k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')).then_some(k)
}

/// `cfg` as TOML with a comment before every key (`None` when a key has no comment: a test
/// keeps [`KEY_DOCS`] complete) and the unset optional keys commented out in their tables.
pub fn commented(cfg: &TrainConfig) -> Option<String> {
    let text = toml::to_string(cfg).ok()?;
    let mut out = String::from(
        "# ksgn train config (TOML): every key with its value in this preset. Lines starting with\n\
         # `# key =` are optional keys left unset. Train with `ksgn train --config FILE`.\n\n",
    );
    let mut table = String::new();
    let optional_here = |table: &str, out: &mut String, text: &str| {
        for (t, line) in OPTIONAL.iter().filter(|(t, _)| *t == table) {
            let key = key_of(line).expect("example lines are key = value");
            let present = text.lines().any(|l| key_of(l) == Some(key) && l.starts_with(key));
            if !present && !out.contains(&format!("# {line}")) {
                let path = if t.is_empty() { key.to_string() } else { format!("{t}.{key}") };
                out.push_str(&format!("# {}\n# {line}\n", doc(&path)?));
            }
        }
        Some(())
    };
    for line in text.lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            optional_here(&table, &mut out, &text)?;
            table = name.to_string();
        } else if let Some(key) = key_of(line) {
            let path = if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
            out.push_str(&format!("# {}\n", doc(&path)?));
        }
        out.push_str(line);
        out.push('\n');
    }
    optional_here(&table, &mut out, &text)?;
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Preset;
    use ksgn_model::{KgMode, ModelKind};

    /// Every key of every model and preset has its comment, and the template reads back as the
    /// same config (the comments and commented-out keys are ignored by TOML).
    #[test]
    fn every_key_is_commented_and_the_template_reads_back() {
        for preset in [Preset::Quick, Preset::Paper] {
            for kind in ModelKind::ALL {
                let kg = (kind == ModelKind::Ksgn).then_some(KgMode::External);
                let cfg = TrainConfig::preset(preset, kind, kg, ksgn_vocab::Setting::O160R26);
                let t = commented(&cfg).unwrap_or_else(|| panic!("a key of {kind:?} has no comment"));
                let back: TrainConfig = toml::from_str(&t).unwrap();
                assert_eq!(back, cfg);
                let keys = t.lines().filter(|l| key_of(l).is_some()).count();
                let comments = t.lines().filter(|l| l.starts_with("# ") && key_of(&l[2..]).is_none()).count();
                assert!(comments >= keys, "{t}");
                // Unset optional keys appear commented out, set ones as values (paper: 1000).
                assert!(t.contains("checkpoint_interval = 1000") && t.contains("\n# patience = 5\n"), "{t}");
                assert_eq!(t.contains("# checkpoint_interval"), cfg.validation.checkpoint_interval.is_none(), "{t}");
            }
        }
        // The bbox rule's key is documented too.
        let mut cfg = TrainConfig::preset(Preset::Quick, ModelKind::Sgfn, None, ksgn_vocab::Setting::O27R7);
        cfg.prep.edge_rule = ksgn_pointcloud::config::EdgeRule::BBoxOverlap { margin_m: 0.5 };
        assert!(commented(&cfg).unwrap().contains("# bbox rule: metres\nmargin_m = 0.5"));
        // SGPN's mask encoding is written either way (the quick preset's indicators, the
        // reference's value), so a saved config says which the run trained with.
        let mut cfg = TrainConfig::preset(Preset::Quick, ModelKind::Sgpn, None, ksgn_vocab::Setting::O160R26);
        assert!(commented(&cfg).unwrap().contains("mask_encoding = \"one_hot\""));
        if let ksgn_model::ModelConfig::Sgpn(c) = &mut cfg.model {
            c.mask_encoding = ksgn_model::sgpn::MaskEncoding::Value;
        }
        let t = commented(&cfg).expect("every key commented");
        assert!(t.contains("mask_encoding = \"value\""), "{t}");
        assert_eq!(toml::from_str::<TrainConfig>(&t).unwrap(), cfg);
    }
}
