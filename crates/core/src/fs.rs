//! Atomic file writes (DESIGN.md, "Files a user touches"): write to a temporary name in the same
//! folder, flush it to disk, then rename, so that an interrupted run never leaves a half file
//! that later loads as good.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically. On error the target is untouched and the temporary file
/// removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let temp = temporary_sibling(path);
    let result = (|| {
        let mut file = std::fs::File::create(&temp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result
}

/// `dir/name.partial`: where a folder that must appear whole (a dataset) is built before it is
/// renamed to `dir/name`. The suffix is appended, not swapped for an extension, so `mix.v2` and
/// `mix.v3` are built apart.
pub fn partial_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!("{name}.partial"))
}

/// `dir/.name.<pid>.tmp`: hidden, in the same folder (so the rename stays on one file system),
/// and distinct per process.
fn temporary_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_siblings_keep_the_whole_name() {
        assert_eq!(partial_sibling(Path::new("data/mix.v2")), Path::new("data/mix.v2.partial"));
        assert_eq!(partial_sibling(Path::new("out")), Path::new("out.partial"));
    }

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = std::env::temp_dir().join(format!("pinch-core-fs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.txt");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        let err = write_atomic(&dir.join("missing/b.txt"), b"x").unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::NotFound);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
