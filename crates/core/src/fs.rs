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

/// Builds a folder that must appear whole (a dataset): `build` writes into the empty folder
/// [`partial_sibling`]`(out)` (a stale one is removed first), which is renamed to `out` once
/// `build` succeeds and removed when `build` or the rename fails. An `out` without a folder
/// name (`/`, `..`) is refused before anything is written. `io_error` names the path of a
/// failed file-system call in the caller's error type.
pub fn build_folder<T, E>(
    out: &Path,
    io_error: impl Fn(PathBuf, std::io::Error) -> E,
    build: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    if out.file_name().is_none() {
        let refused = std::io::Error::new(std::io::ErrorKind::InvalidInput, "has no folder name");
        return Err(io_error(out.to_owned(), refused));
    }
    let partial = partial_sibling(out);
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| io_error(partial.clone(), e))?;
    }
    std::fs::create_dir_all(&partial).map_err(|e| io_error(partial.clone(), e))?;
    let built = build(&partial).and_then(|value| {
        std::fs::rename(&partial, out).map_err(|e| io_error(out.to_owned(), e))?;
        Ok(value)
    });
    if built.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    built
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
    fn a_folder_appears_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("set.v2");
        let io = |path: PathBuf, e: std::io::Error| format!("{}: {e}", path.display());
        let failed: Result<(), String> = build_folder(&out, io, |partial| {
            std::fs::write(partial.join("half"), b"x").unwrap();
            Err("stopped".into())
        });
        assert_eq!(failed.unwrap_err(), "stopped");
        assert!(!out.exists() && !partial_sibling(&out).exists());
        let built = build_folder(&out, io, |partial| {
            std::fs::write(partial.join("whole"), b"x").map_err(|e| e.to_string())?;
            Ok(7)
        });
        assert_eq!(built, Ok(7));
        assert!(out.join("whole").is_file() && !partial_sibling(&out).exists());
    }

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
