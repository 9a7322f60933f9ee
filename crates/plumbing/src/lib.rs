//! Shared plumbing of the ksgn crates, at the floor of the workspace (it depends on no other
//! ksgn crate), in the spirit of ripgrep's `grep-cli`:
//!
//! * [`write_atomic`] and friends: the one way any ksgn crate writes a file;
//! * [`lock_run_dir`]: the exclusive lock of a training run directory;
//! * [`machine`]: the CPU, core count and load average that benchmarks and reports record;
//! * [`numerics`]: flush-to-zero and the allocator setting every ksgn process starts with;
//! * [`interrupt`]: Ctrl-C and SIGTERM as a request to save and stop;
//! * [`check_safetensors_file`]: the one layout check of a safetensors file before it is read.

mod atomic;
pub mod interrupt;
mod lock;
pub mod machine;
pub mod numerics;
mod safetensors_check;

pub use atomic::{write_atomic, write_atomic_if_changed, write_atomic_via_path, write_atomic_with};
pub use lock::{lock_run_dir, LockError, LOCK_FILE};
pub use safetensors_check::{check_safetensors, check_safetensors_file, SafetensorsFileError};

use std::path::{Path, PathBuf};

/// An I/O failure on one path. The OS message is the source, not part of the text, so a
/// reporter that prints the chain (`anyhow`'s `{:#}`) says it once.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
pub struct IoError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl IoError {
    pub fn new(path: impl Into<PathBuf>, source: std::io::Error) -> IoError {
        IoError { path: path.into(), source }
    }

    /// A closure for `map_err` that names `path`.
    pub fn at(path: &Path) -> impl Fn(std::io::Error) -> IoError + Copy + '_ {
        move |source| IoError::new(path, source)
    }
}

/// `std::fs::create_dir_all` naming the directory on failure.
pub fn create_dir_all(path: &Path) -> Result<(), IoError> {
    std::fs::create_dir_all(path).map_err(IoError::at(path))
}

/// `std::fs::read_to_string` naming the file on failure.
pub fn read_to_string(path: &Path) -> Result<String, IoError> {
    std::fs::read_to_string(path).map_err(IoError::at(path))
}

/// For tests whose input `scripts/setup.sh` installs (WordNet, the GloVe vectors) and which
/// cannot run without it: under `scripts/test.sh`, which sets `KSGN_REQUIRE_SETUP` after the
/// set-up, the absence is a failure (the test cannot pass silently); elsewhere (a bare `cargo
/// test` on a machine without the set-up) the test prints SKIPPED and returns.
pub fn setup_missing(test: &str, what: &str) {
    assert!(
        std::env::var_os("KSGN_REQUIRE_SETUP").is_none(),
        "{test}: {what} is absent although scripts/setup.sh ran (KSGN_REQUIRE_SETUP is set)"
    );
    eprintln!("SKIPPED {test}: {what} is absent (scripts/setup.sh installs it)");
}
