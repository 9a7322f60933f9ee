//! Atomic file writes, one behaviour everywhere: the bytes go to a temporary sibling (same
//! directory, so the rename cannot cross filesystems), which is fsynced, renamed over the target,
//! and the directory is fsynced so the rename itself survives a power cut. A reader never sees
//! half a file; a write that fails midway (full disk, `ulimit -f`, a kill) leaves the previous
//! file intact and removes its temporary.

use crate::IoError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

fn parent_dir(path: &Path) -> &Path {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// The temporary sibling of `path`: hidden, named after the target and the process, with the
/// target's extension kept last (writers such as plotters' bitmap backend pick the format by it).
fn tmp_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    parent_dir(path).join(format!(".{stem}.tmp{}{ext}", std::process::id()))
}

fn sync_dir(dir: &Path) -> Result<(), IoError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(IoError::at(dir))
}

/// Writes the file through `write(tmp)` (a writer that needs a path, e.g. libtorch's), then
/// fsyncs and renames it into place. The caller's error type only needs to take an [`IoError`].
pub fn write_atomic_via_path<E: From<IoError>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let dir = parent_dir(path);
    std::fs::create_dir_all(dir).map_err(IoError::at(dir))?;
    let tmp = tmp_path(path);
    let result = write(&tmp).and_then(|()| {
        File::open(&tmp).and_then(|f| f.sync_all()).map_err(IoError::at(path))?;
        std::fs::rename(&tmp, path).map_err(IoError::at(path))?;
        Ok(sync_dir(dir)?)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Streams the file through a buffered writer, then makes it current atomically. Errors name
/// the target, not the temporary (which is gone by the time the user reads the message).
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), IoError> {
    write_atomic_via_path(path, |tmp| {
        let file = File::create(tmp).map_err(IoError::at(path))?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        write(&mut w).and_then(|()| w.flush()).map_err(IoError::at(path))
    })
}

/// Writes `bytes` to `path` atomically (creating the parent directories).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// [`write_atomic`], except that a file already holding exactly `bytes` is left alone (so its
/// modification time stays). Returns whether it wrote.
pub fn write_atomic_if_changed(path: &Path, bytes: &[u8]) -> Result<bool, IoError> {
    if std::fs::read(path).is_ok_and(|old| old == bytes) {
        return Ok(false);
    }
    write_atomic(path, bytes).map(|()| true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn writes_and_replaces_without_leaving_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(entries(&dir.path().join("sub")), ["a.txt"]);
    }

    #[test]
    fn a_failing_writer_keeps_the_previous_file_and_removes_its_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"old").unwrap();
        let err = write_atomic_with(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(err.path, p, "the error names the target, not the temporary");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(entries(dir.path()), ["a.txt"]);
    }

    #[test]
    fn unchanged_bytes_are_not_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        assert!(write_atomic_if_changed(&p, b"x").unwrap());
        assert!(!write_atomic_if_changed(&p, b"x").unwrap());
        assert!(write_atomic_if_changed(&p, b"y").unwrap());
        assert_eq!(std::fs::read(&p).unwrap(), b"y");
    }
}
