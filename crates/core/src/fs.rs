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

/// Writes a set of files into the folder `dir` (created if missing) so that it gains all of them
/// or none: `write` puts them into an empty staging folder inside `dir`, and only when it
/// succeeds, and no staged name is taken by a folder in `dir`, are they moved in (replacing
/// files of the same names). The staging folder is removed in every case, and a `dir` this call
/// created is removed again when nothing was moved into it. `io_error` names the path of a failed
/// file-system call in the caller's error type. The one gap: a rename that fails after others
/// succeeded (a disk error within one folder) leaves the files moved so far.
pub fn write_files_together<T, E>(
    dir: &Path,
    io_error: impl Fn(PathBuf, std::io::Error) -> E,
    write: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    let existed = dir.is_dir();
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir.to_owned(), e))?;
    let staging = dir.join(format!(".staging.{}", std::process::id()));
    let result = (|| {
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| io_error(staging.clone(), e))?;
        }
        std::fs::create_dir(&staging).map_err(|e| io_error(staging.clone(), e))?;
        let value = write(&staging)?;
        move_into(&staging, dir, &io_error)?;
        Ok(value)
    })();
    let _ = std::fs::remove_dir_all(&staging);
    if result.is_err() && !existed {
        // Only removes it while it is still empty.
        let _ = std::fs::remove_dir(dir);
    }
    result
}

/// Moves every file of `staging` into `dir`, after checking that no folder there takes one of
/// their names (the one failure of a rename within a folder that can be foreseen).
fn move_into<E>(staging: &Path, dir: &Path, io_error: &impl Fn(PathBuf, std::io::Error) -> E) -> Result<(), E> {
    let entries = std::fs::read_dir(staging).map_err(|e| io_error(staging.to_owned(), e))?;
    let names = entries
        .map(|entry| entry.map(|e| e.file_name()))
        .collect::<std::io::Result<Vec<_>>>()
        .map_err(|e| io_error(staging.to_owned(), e))?;
    if let Some(taken) = names.iter().map(|name| dir.join(name)).find(|target| target.is_dir()) {
        let refused = std::io::Error::new(std::io::ErrorKind::AlreadyExists, "is a folder, so no file was written");
        return Err(io_error(taken, refused));
    }
    for name in &names {
        std::fs::rename(staging.join(name), dir.join(name)).map_err(|e| io_error(dir.join(name), e))?;
    }
    Ok(())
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
    fn a_set_of_files_arrives_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let io = |path: PathBuf, e: std::io::Error| format!("{}: {e}", path.display());
        let write_two = |stage: &Path| -> Result<(), String> {
            write_atomic(&stage.join("a.txt"), b"new a").map_err(|e| e.to_string())?;
            write_atomic(&stage.join("b.txt"), b"new b").map_err(|e| e.to_string())
        };
        // A failed write leaves no trace, not even the folder it created.
        let failed: Result<(), String> = write_files_together(&out, io, |stage| {
            write_atomic(&stage.join("a.txt"), b"x").unwrap();
            Err("stopped".into())
        });
        assert_eq!(failed.unwrap_err(), "stopped");
        assert!(!out.exists());
        write_files_together(&out, io, write_two).unwrap();
        assert_eq!(std::fs::read(out.join("b.txt")).unwrap(), b"new b");
        // A folder where one file goes: nothing is moved in, the old files stay.
        std::fs::write(out.join("a.txt"), b"old a").unwrap();
        std::fs::remove_file(out.join("b.txt")).unwrap();
        std::fs::create_dir(out.join("b.txt")).unwrap();
        let err = write_files_together(&out, io, write_two).unwrap_err();
        assert!(err.contains("b.txt") && err.contains("is a folder"), "{err}");
        assert_eq!(std::fs::read(out.join("a.txt")).unwrap(), b"old a");
        let left: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "no staging folder left: {left:?}");
    }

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
