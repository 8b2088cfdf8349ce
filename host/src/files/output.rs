//! How every output file and directory is created: never through a symbolic link. A whole
//! file is written into a new temporary file beside it and renamed over the name (so a reader
//! sees the old file or the new one, never half of one); a streamed file is created new
//! (`O_CREAT | O_EXCL`, which refuses anything already at the name, a link included); a
//! symbolic link where an output file or directory would be is refused, not followed.

use std::fs::File;
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// An output file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    /// File.
    pub path: PathBuf,
    /// Cause.
    pub message: String,
}

impl WriteError {
    /// Wraps any error with the path it concerns.
    pub fn at(path: &Path, err: impl std::fmt::Display) -> Self {
        Self {
            path: path.to_path_buf(),
            message: err.to_string(),
        }
    }
}

/// Why a symbolic link is not written through.
const LINK_REFUSED: &str = "a symbolic link: not written through (give the real path)";

/// Refuses a symbolic link at `path`; anything else (or nothing) there is fine.
fn refuse_link(path: &Path) -> Result<(), WriteError> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_symlink() => Err(WriteError::at(path, LINK_REFUSED)),
        _ => Ok(()),
    }
}

/// The directory `path`, created (with its parents) if missing; true if it was created. A
/// symbolic link at `path`, or a file, is refused.
pub fn output_directory(path: &Path) -> Result<bool, WriteError> {
    refuse_link(path)?;
    let created = !path.exists();
    std::fs::create_dir_all(path).map_err(|e| WriteError::at(path, e))?;
    refuse_link(path)?;
    Ok(created)
}

/// Creates the new file `path` to stream into: refused if anything is at `path` already (a
/// symbolic link included, which is never followed).
pub fn create_new(path: &Path) -> Result<File, WriteError> {
    refuse_link(path)?;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| WriteError::at(path, e))
}

/// Opens the existing regular file `path` to append to, never through a symbolic link.
pub fn open_to_append(path: &Path) -> Result<File, WriteError> {
    refuse_link(path)?;
    std::fs::OpenOptions::new()
        .append(true)
        .custom_flags(rustix::fs::OFlags::NOFOLLOW.bits() as i32)
        .open(path)
        .map_err(|e| WriteError::at(path, e))
}

/// Writes `bytes` as the whole of `path`: into a new temporary file in the same directory,
/// flushed, then renamed over `path`. A symbolic link at `path` is refused; on an error the
/// temporary file is removed and `path` is as it was.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    refuse_link(path)?;
    let temporary = temporary_beside(path);
    let written = create_new(&temporary).and_then(|mut file| {
        file.write_all(bytes)
            .and_then(|()| file.flush())
            .map_err(|e| WriteError::at(path, e))
    });
    let renamed = written
        .and_then(|()| std::fs::rename(&temporary, path).map_err(|e| WriteError::at(path, e)));
    if renamed.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    renamed
}

/// A name beside `path` no other writer uses: hidden, with this process's id and a counter.
fn temporary_beside(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link_to_victim(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
        let victim = dir.join("victim");
        std::fs::write(&victim, "keep").unwrap();
        let link = dir.join(name);
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        (link, victim)
    }

    #[test]
    fn a_whole_file_is_not_written_through_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let (link, victim) = link_to_victim(dir.path(), "out.json");
        let e = write_whole(&link, b"new").unwrap_err().to_string();
        assert!(e.contains("a symbolic link: not written through"), "{e}");
        assert_eq!(std::fs::read_to_string(victim).unwrap(), "keep");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            2,
            "no temporary left"
        );
    }

    #[test]
    fn a_whole_file_replaces_the_old_one_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.json");
        write_whole(&path, b"old").unwrap();
        write_whole(&path, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_streamed_file_is_created_new_and_never_through_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let (link, victim) = link_to_victim(dir.path(), "out.csv");
        assert!(create_new(&link).is_err());
        assert!(open_to_append(&link).is_err());
        assert_eq!(std::fs::read_to_string(victim).unwrap(), "keep");
        let path = dir.path().join("new.csv");
        create_new(&path).unwrap();
        assert!(
            create_new(&path).is_err(),
            "an existing file is not truncated"
        );
    }

    #[test]
    fn an_output_directory_that_is_a_link_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real");
        std::fs::create_dir(&real).unwrap();
        let link = dir.path().join("out");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let e = output_directory(&link).unwrap_err().to_string();
        assert!(e.contains("a symbolic link"), "{e}");
        assert!(output_directory(&dir.path().join("new/deeper")).unwrap());
        assert!(!output_directory(&real).unwrap());
    }
}
