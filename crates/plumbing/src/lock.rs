//! The run-directory lock.

use crate::IoError;
use std::path::Path;

/// Name of the lock file of a run directory.
pub const LOCK_FILE: &str = ".lock";

/// Why a run directory could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("{}: the run directory is in use by another ksgn process (it holds {LOCK_FILE})", dir.display())]
    InUse { dir: std::path::PathBuf },
    #[error(transparent)]
    Io(#[from] IoError),
}

/// Takes the exclusive lock of a run directory for as long as the returned file lives, so two
/// processes never train into the same run (e.g. an orphaned `ksgn train` and a resumed one). The
/// kernel drops the lock when its process dies, so a killed run never leaves it stale.
pub fn lock_run_dir(run_dir: &Path) -> Result<std::fs::File, LockError> {
    let path = run_dir.join(LOCK_FILE);
    let f =
        std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&path).map_err(IoError::at(&path))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(LockError::InUse { dir: run_dir.to_path_buf() }),
        Err(std::fs::TryLockError::Error(e)) => Err(IoError::new(&path, e).into()),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_second_lock_is_refused_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let first = super::lock_run_dir(dir.path()).unwrap();
        assert!(matches!(super::lock_run_dir(dir.path()), Err(super::LockError::InUse { .. })));
        drop(first);
        super::lock_run_dir(dir.path()).unwrap();
    }
}
