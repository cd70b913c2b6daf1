//! Snapshot files, written so that a crash at any moment leaves either the old file or the
//! new one whole, never a mixture.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The extension of snapshot files.
pub const EXTENSION: &str = "swpsnap";

/// Why a snapshot file was not written.
#[derive(Debug, thiserror::Error)]
#[error("writing the snapshot {path}: {source}")]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it, flushed to the disk,
/// renamed over `path`, and the folder flushed so the rename itself survives a power cut. A
/// failure removes the temporary file and leaves `path` as it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let fail = |source| WriteError { path: path.to_path_buf(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| fail(std::io::Error::other("the path names no file")))?;
    let temp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&temp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&temp, path)?;
        std::fs::File::open(dir)?.sync_all()
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    written.map_err(fail)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_file_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene-1.swpsnap");
        write_atomically(&path, b"first").unwrap();
        write_atomically(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("scene-1.swpsnap")], "a temporary file was left");
        let e = write_atomically(&dir.path().join("missing").join("x.swpsnap"), b"x").unwrap_err();
        assert!(e.to_string().contains("missing"), "{e}");
    }
}
