//! `ksgn kg`: builds the commonsense knowledge graph of a setting (see `ksgn-kg-build`).

use anyhow::Context;
use ksgn_kg_build::{build_external, build_stats_with, write_report, KgSources, KnowledgeGraph};
use ksgn_pointcloud::cache::DatasetRoots;
use ksgn_vocab::formats::Split;
use ksgn_vocab::Setting;
use std::collections::HashSet;
use std::path::PathBuf;

/// Which knowledge graph to write.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum KgVariantArg {
    /// VG + ConceptNet + WordNet (the paper's external graph).
    External,
    /// All-zero adjacencies of the external graph's shapes (learned by the model).
    Internal,
    /// Co-occurrence statistics of 3DSSG training annotations (needs --stats-relationships).
    Stats,
}

/// Where the external graph's sources come from (each defaults to the embedded or installed
/// copy); shared by `ksgn kg` and `ksgn reproduce`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct KgSourceArgs {
    /// Visual Genome relationships.json (v1.2 or v1.4); default: embedded GB-Net VG statistics.
    #[arg(long)]
    pub vg_relationships: Option<PathBuf>,
    /// Visual Genome objects.json (instance counts); only with --vg-relationships.
    #[arg(long, requires = "vg_relationships")]
    pub vg_objects: Option<PathBuf>,
    /// ConceptNet 5.7 assertions (csv.gz or plain); default: the embedded real edge sample.
    #[arg(long)]
    pub conceptnet: Option<PathBuf>,
    /// WordNet 3.0 dict directory; default: $KSGN_WORDNET or /usr/share/wordnet.
    #[arg(long)]
    pub wordnet: Option<PathBuf>,
    /// GloVe text file (any dimension); default: .venv/glove (setup.sh) or the embedded subset.
    #[arg(long, conflicts_with_all = ["glove_npy", "glove_words"])]
    pub glove: Option<PathBuf>,
    /// GloVe float32 .npy matrix [words, D]; needs --glove-words.
    #[arg(long, requires = "glove_words")]
    pub glove_npy: Option<PathBuf>,
    /// Word list of --glove-npy (one word per line, row order).
    #[arg(long, requires = "glove_npy")]
    pub glove_words: Option<PathBuf>,
    /// Leave out the WordNet fallback of the ConceptNet block (links between classes the
    /// ConceptNet source does not cover).
    #[arg(long)]
    pub no_wordnet_fallback: bool,
}

impl KgSourceArgs {
    pub fn to_sources(&self, progress: bool) -> KgSources {
        KgSources {
            vg_relationships: self.vg_relationships.clone(),
            vg_objects: self.vg_objects.clone(),
            conceptnet: self.conceptnet.clone(),
            wordnet: self.wordnet.clone(),
            glove_text: self.glove.clone(),
            glove_npy: self.glove_npy.clone(),
            glove_words: self.glove_words.clone(),
            no_wordnet_fallback: self.no_wordnet_fallback,
            progress,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct KgArgs {
    /// Label setting: o160r26 or o27r7.
    #[arg(long, default_value = "o160r26")]
    pub setting: Setting,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Graph variant.
    #[arg(long, value_enum, default_value = "external")]
    pub variant: KgVariantArg,
    #[command(flatten)]
    pub sources: KgSourceArgs,
    /// 3DSSG relationships json with per-scan objects (for --variant stats). Only the training
    /// split's scans are counted: those the dataset's split lists name (see --scans).
    #[arg(long)]
    pub stats_relationships: Option<PathBuf>,
    /// With --variant stats: the 3RScan root whose split lists (split files, else 3RScan.json)
    /// name the training scans (default: the folder of --stats-relationships, the synthetic
    /// layout); --annotations names the 3DSSG folder when it is another.
    #[arg(long, requires = "stats_relationships")]
    pub scans: Option<PathBuf>,
    /// With --scans: the 3DSSG folder holding the split files (default: --scans).
    #[arg(long, requires = "scans")]
    pub annotations: Option<PathBuf>,
    /// Also export every tensor as .npy into <out>/<setting>-<variant>-npy/.
    #[arg(long)]
    pub npy: bool,
    /// Hide progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Write the knowledge probe's graph instead (o160r26 only): the rules of `ksgn synth
    /// --probe` in the external graph's shapes (GloVe features from the sources above; the
    /// report files are named as the external graph's, so give the probe its own --out).
    #[arg(long, conflicts_with_all = ["variant", "stats_relationships"])]
    pub probe: bool,
}

pub fn run(args: &KgArgs) -> anyhow::Result<()> {
    if args.setting == Setting::ScanNet20 {
        anyhow::bail!("ksgn kg supports o160r26 and o27r7");
    }
    let sources = args.sources.to_sources(!args.quiet);
    if args.probe {
        return write_probe(args, &sources);
    }
    let (kg, manifest, coverage) = match args.variant {
        KgVariantArg::External => {
            build_external(args.setting, &sources).context("building the external knowledge graph")?
        }
        KgVariantArg::Internal => {
            // Zero adjacencies; only the node features (GloVe) come from a source.
            let (ext, ext_manifest, cov) = build_external(args.setting, &sources)
                .context("building the graph whose shapes and features the internal graph reuses")?;
            let kg = KnowledgeGraph::internal(args.setting, &ext)?;
            let glove = ext_manifest.sources.into_iter().filter(|s| s.source == "glove").collect();
            let m = kg.manifest(glove);
            (kg, m, cov)
        }
        KgVariantArg::Stats => {
            let path = args
                .stats_relationships
                .as_ref()
                .context("--variant stats needs --stats-relationships <3DSSG relationships json>")?;
            let train = training_scans(args, path)?;
            let (kg, m) = build_stats_with(args.setting, path, Some(&train), &sources)
                .with_context(|| format!("building statistics from {}", path.display()))?;
            (kg, m, Default::default())
        }
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let stem = format!("{}-{}", args.setting.name(), format!("{:?}", args.variant).to_lowercase());
    let file = args.out.join(format!("{stem}.safetensors"));
    kg.save(&file).with_context(|| format!("writing {}", file.display()))?;
    let written = write_report(&kg, &manifest, &coverage, &args.out).context("writing the report")?;
    if args.npy {
        let dir = args.out.join(format!("{stem}-npy"));
        kg.export_npy(&dir).with_context(|| format!("exporting .npy into {}", dir.display()))?;
    }
    if !args.quiet {
        eprintln!("wrote {} and {} report files to {}", file.display(), written.len(), args.out.display());
    }
    Ok(())
}

/// The training scans of the dataset that `relationships` annotates, from its split lists: the
/// statistics graph must hold nothing of validation or test annotations.
fn training_scans(args: &KgArgs, relationships: &std::path::Path) -> anyhow::Result<HashSet<String>> {
    let beside = relationships.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    let roots = match &args.scans {
        Some(scans) => DatasetRoots::new(scans, args.annotations.as_deref()),
        None => DatasetRoots::new(beside, None),
    };
    let train: HashSet<String> = ksgn_pointcloud::cache::list_scans(&roots)
        .with_context(|| {
            format!(
                "finding the training scans of {} (only they are counted): pass --scans <3RScan root> [--annotations <3DSSG folder>] whose split lists name them",
                relationships.display()
            )
        })?
        .into_iter()
        .filter(|(split, _)| *split == Split::Train)
        .map(|(_, id)| id)
        .collect();
    if train.is_empty() {
        anyhow::bail!("the split lists of {} name no training scan", roots.scans.display());
    }
    Ok(train)
}

/// `ksgn kg --probe`: the probe graph (`ksgn_kg_build::build_probe` of the generator's rules).
fn write_probe(args: &KgArgs, sources: &KgSources) -> anyhow::Result<()> {
    if args.setting != ksgn_study::probe::PROBE_SETTING {
        anyhow::bail!("the knowledge probe is o160r26 only (RIO27 maps its twins cushion and pillow onto one class)");
    }
    let (kg, manifest, coverage) =
        ksgn_kg_build::build_probe(args.setting, &ksgn_study::probe::rule_triplets(), sources)
            .context("building the knowledge probe's graph")?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    // The study's name of the same graph (`<probe out>/kg/probe-external.safetensors`).
    let file = args.out.join("probe-external.safetensors");
    kg.save(&file).with_context(|| format!("writing {}", file.display()))?;
    let written = write_report(&kg, &manifest, &coverage, &args.out).context("writing the report")?;
    if !args.quiet {
        eprintln!("wrote {} and {} report files to {}", file.display(), written.len(), args.out.display());
    }
    Ok(())
}
