//! Typed errors of the study: every stage's own error, kept as the source.

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Io(#[from] ksgn_plumbing::IoError),
    #[error("dataset")]
    Synth(#[from] ksgn_synth::SynthError),
    #[error("prep")]
    Prep(#[from] ksgn_pointcloud::PrepError),
    #[error("knowledge graph")]
    KnowledgeGraph(#[from] ksgn_kg_build::KgError),
    #[error(transparent)]
    Train(#[from] ksgn_train::TrainError),
    #[error(transparent)]
    RunDir(#[from] ksgn_run::RunError),
    #[error("tables and plots")]
    Eval(#[from] ksgn_eval::EvalError),
    /// A launcher failed to train a run (`run` names setting, run and seed).
    #[error("{run}")]
    Run {
        run: String,
        #[source]
        source: Box<StudyError>,
    },
    /// The committed table could not be compared with the fresh one.
    #[error("comparing with {}: {msg}", path.display())]
    Compare { path: std::path::PathBuf, msg: String },
    /// The knowledge probe was asked for something it does not have.
    #[error("knowledge probe: {0}")]
    Probe(String),
    /// `ksgn table` was given runs it cannot tabulate.
    #[error("ksgn table: {0}")]
    Table(String),
    /// A launched training process failed.
    #[error("{msg}")]
    Launch { msg: String },
}

pub type Result<T> = std::result::Result<T, StudyError>;
