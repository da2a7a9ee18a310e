//! Merging datasets: the presses of several pinch-dataset/1 folders in one new folder, each
//! source repeated a given number of times, which is how in-hand frames are weighted against the
//! collection protocol's presses for fine-tuning (the shipped model's `tune-v2` mix).
//!
//! Frame files are hard-linked where the file system allows it and copied otherwise, so a merge
//! costs no space on one disk. Every source is read and checked before anything is written; the
//! merge is built in `OUT.partial` and renamed to `OUT` at the end (removed on a failure), so a
//! failed merge never leaves a folder that loads as a dataset.

use super::{DatasetError, DatasetLayout, FORMAT, Manifest, PressEntry};
use std::path::{Path, PathBuf};

/// The most times one source may be repeated: weighting in-hand frames took 2–8 copies, and
/// each copy is a folder per press.
pub const MAX_COPIES: usize = 1000;

/// One source of a merge.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MergeSource {
    pub dir: PathBuf,
    /// How many times its presses appear in the merge (at least 1). Repeats get ids
    /// `<id>_c<k>`.
    pub copies: usize,
}

impl MergeSource {
    /// Parses `DIR` or `DIR:COPIES`. A trailing `:digits` is always the copy count, so a folder
    /// whose name ends in one is given as `DIR:1`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (dir, copies) = match text.rsplit_once(':') {
            Some((dir, n)) if !dir.is_empty() && n.chars().all(|c| c.is_ascii_digit()) && !n.is_empty() => {
                (dir, n.parse::<usize>().map_err(|e| format!("`{text}`: copies `{n}`: {e}"))?)
            }
            // A signed number is a mistyped count, not the end of a folder name.
            Some((dir, n)) if !dir.is_empty() && n.strip_prefix('-').is_some_and(|d| d.parse::<u64>().is_ok()) => {
                return Err(format!("`{text}`: copies must be in 1..={MAX_COPIES}, got {n}"));
            }
            _ => (text, 1),
        };
        if !(1..=MAX_COPIES).contains(&copies) {
            return Err(format!("`{text}`: copies must be in 1..={MAX_COPIES}, got {copies}"));
        }
        Ok(Self { dir: PathBuf::from(dir), copies })
    }
}

/// What a merge wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MergeSummary {
    pub presses: usize,
    pub frames: usize,
    /// Frame files hard-linked and copied.
    pub linked: usize,
    pub copied: usize,
}

/// Merges `sources` into the new folder `out` (module docs). The sources must share the sensor
/// names and the calibration file's contents; press ids must not collide.
pub fn merge(out: &Path, sources: &[MergeSource]) -> Result<MergeSummary, DatasetError> {
    let invalid = |path: &Path, detail: String| DatasetError::Invalid { path: path.to_owned(), detail };
    if out.exists() {
        return Err(invalid(out, "already exists; merge into a new folder".into()));
    }
    if sources.is_empty() {
        return Err(invalid(out, "no source datasets given".into()));
    }
    let loaded = sources.iter().map(Loaded::read).collect::<Result<Vec<_>, _>>()?;
    let reference = &loaded[0];
    for other in &loaded[1..] {
        other.check_compatible(reference)?;
    }
    let entries = merged_entries(sources, &loaded)?;
    let io = |path, source| DatasetError::Io { path, source };
    crate::fs::build_folder(out, io, |partial| write_merge(partial, sources, reference, &entries))
}

fn write_merge(
    partial: &Path,
    sources: &[MergeSource],
    reference: &Loaded,
    entries: &[(PressEntry, &Loaded, String)],
) -> Result<MergeSummary, DatasetError> {
    let mut summary = MergeSummary { presses: entries.len(), frames: 0, linked: 0, copied: 0 };
    let target = DatasetLayout::new(partial);
    for (entry, from, source_id) in entries {
        summary.frames += entry.frames;
        copy_press(&from.layout, source_id, &target, &entry.id, &mut summary)?;
    }
    let calibration = target.root.join(&reference.manifest.calibration);
    link_or_copy(&reference.layout.root.join(&reference.manifest.calibration), &calibration, &mut summary)?;
    let described: Vec<String> = sources.iter().map(|s| format!("{} ×{}", s.dir.display(), s.copies)).collect();
    let manifest = Manifest {
        format: FORMAT.into(),
        calibration: reference.manifest.calibration.clone(),
        sensors: reference.manifest.sensors.clone(),
        presses: entries.iter().map(|(e, _, _)| e.clone()).collect(),
        provenance: vec![("generator".into(), "pinch dataset merge".into()), ("sources".into(), described.join(", "))],
    };
    target.write_manifest(&manifest)?;
    Ok(summary)
}

/// A source's manifest and calibration text, read and checked.
struct Loaded {
    layout: DatasetLayout,
    manifest: Manifest,
    calibration: Vec<u8>,
}

impl Loaded {
    fn read(source: &MergeSource) -> Result<Self, DatasetError> {
        let layout = DatasetLayout::new(&source.dir);
        let manifest = layout.read_manifest()?;
        if let Some(problem) = layout.check_files(&manifest).into_iter().next() {
            return Err(problem);
        }
        let relative = Path::new(&manifest.calibration);
        let plain = relative.components().all(|c| matches!(c, std::path::Component::Normal(_)));
        if !plain || relative.components().count() != 1 {
            return Err(DatasetError::Invalid {
                path: layout.manifest(),
                detail: format!("calibration `{}`: expected a file name in the dataset folder", manifest.calibration),
            });
        }
        let path = layout.root.join(relative);
        let calibration = std::fs::read(&path).map_err(|source| DatasetError::Io { path, source })?;
        Ok(Self { layout, manifest, calibration })
    }

    fn check_compatible(&self, reference: &Loaded) -> Result<(), DatasetError> {
        let mismatch = |what: &str| DatasetError::Invalid {
            path: self.layout.manifest(),
            detail: format!(
                "its {what} differs from {}'s; merged frames must come from the same sensors",
                reference.layout.root.display()
            ),
        };
        if self.manifest.sensors != reference.manifest.sensors {
            return Err(mismatch("sensor list"));
        }
        if self.calibration != reference.calibration {
            return Err(mismatch("calibration file"));
        }
        Ok(())
    }
}

/// The merged entries with the source and source id each comes from; refuses colliding ids.
fn merged_entries<'a>(
    sources: &[MergeSource],
    loaded: &'a [Loaded],
) -> Result<Vec<(PressEntry, &'a Loaded, String)>, DatasetError> {
    let mut seen = std::collections::HashMap::new();
    let mut entries = Vec::new();
    for (source, from) in sources.iter().zip(loaded) {
        for entry in &from.manifest.presses {
            for k in 0..source.copies {
                let id = if source.copies == 1 { entry.id.clone() } else { format!("{}_c{k}", entry.id) };
                if let Some(other) = seen.insert(id.clone(), &source.dir) {
                    return Err(DatasetError::Invalid {
                        path: from.layout.manifest(),
                        detail: format!("press id `{id}` is also in {}; press ids must be unique", other.display()),
                    });
                }
                entries.push((PressEntry { id, ..entry.clone() }, from, entry.id.clone()));
            }
        }
    }
    Ok(entries)
}

/// The press folder's frames, linked or copied, and its metadata rewritten with the new id.
fn copy_press(
    from: &DatasetLayout,
    source_id: &str,
    to: &DatasetLayout,
    id: &str,
    summary: &mut MergeSummary,
) -> Result<(), DatasetError> {
    let dir = to.press_dir(id);
    std::fs::create_dir_all(&dir).map_err(|source| DatasetError::Io { path: dir.clone(), source })?;
    let source_dir = from.press_dir(source_id);
    let listing =
        std::fs::read_dir(&source_dir).map_err(|source| DatasetError::Io { path: source_dir.clone(), source })?;
    for file in listing {
        let file = file.map_err(|source| DatasetError::Io { path: source_dir.clone(), source })?;
        let name = file.file_name();
        if name != super::PRESS_FILE && file.path().is_file() {
            link_or_copy(&file.path(), &dir.join(&name), summary)?;
        }
    }
    let meta = super::PressMeta { id: id.to_string(), ..from.read_press(source_id)? };
    to.finish_press(&meta)
}

/// Hard-links `from` at `to`, or copies it where links are not possible (another file system).
/// An existing `to` is an error: two presses whose ids differ only in case on a case-insensitive
/// file system.
fn link_or_copy(from: &Path, to: &Path, summary: &mut MergeSummary) -> Result<(), DatasetError> {
    match std::fs::hard_link(from, to) {
        Ok(()) => summary.linked += 1,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            return Err(DatasetError::Io { path: to.to_owned(), source: e });
        }
        Err(_) => {
            std::fs::copy(from, to).map_err(|source| DatasetError::Io { path: to.to_owned(), source })?;
            summary.copied += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::PressMeta;

    /// A dataset with one right-sensor frame per press (the bytes need not be PNGs here).
    fn dataset(root: &Path, ids: &[(&str, u8)], calibration: &str) {
        let layout = DatasetLayout::new(root);
        for &(id, label) in ids {
            std::fs::create_dir_all(layout.press_dir(id)).unwrap();
            std::fs::write(layout.rgb(id, "right", 0), format!("rgb {id}")).unwrap();
            std::fs::write(layout.depth(id, "right", 0), format!("depth {id}")).unwrap();
            let meta = PressMeta {
                id: id.into(),
                label,
                object_labels: vec![label],
                frames: 1,
                press_depths_m: vec![0.004],
                seed: 7,
            };
            layout.finish_press(&meta).unwrap();
        }
        std::fs::create_dir_all(root).unwrap();
        std::fs::write(root.join("calibration.toml"), calibration).unwrap();
        let manifest = Manifest {
            format: FORMAT.into(),
            calibration: "calibration.toml".into(),
            sensors: vec!["right".into()],
            presses: ids.iter().map(|&(id, label)| PressEntry { id: id.into(), label, frames: 1 }).collect(),
            provenance: vec![],
        };
        layout.write_manifest(&manifest).unwrap();
    }

    #[test]
    fn sources_are_merged_with_copies_and_the_result_is_a_complete_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, out) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("out"));
        dataset(&a, &[("p0", 3), ("p1", 6)], "calib");
        dataset(&b, &[("attempt0000", 8)], "calib");
        let sources = [MergeSource { dir: a, copies: 1 }, MergeSource { dir: b.clone(), copies: 3 }];
        let summary = merge(&out, &sources).unwrap();
        assert_eq!((summary.presses, summary.frames), (5, 5));
        assert_eq!(summary.linked + summary.copied, 5 * 2 + 1);
        let layout = DatasetLayout::new(&out);
        let manifest = layout.read_manifest().unwrap();
        assert!(layout.check_files(&manifest).is_empty());
        let ids: Vec<&str> = manifest.presses.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(ids, ["p0", "p1", "attempt0000_c0", "attempt0000_c1", "attempt0000_c2"]);
        assert_eq!(layout.read_press("attempt0000_c2").unwrap().label, 8);
        assert_eq!(std::fs::read(layout.rgb("attempt0000_c1", "right", 0)).unwrap(), b"rgb attempt0000");
        assert!(!crate::fs::partial_sibling(&out).exists());
    }

    #[test]
    fn bad_merges_are_refused_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
        dataset(&a, &[("p0", 3)], "calib");
        dataset(&b, &[("p0", 6)], "calib");
        dataset(&c, &[("q0", 6)], "another calib");
        let out = dir.path().join("out");
        let one = |d: &Path| MergeSource { dir: d.to_owned(), copies: 1 };
        let refused = |sources: &[MergeSource], needle: &str| {
            let err = merge(&out, sources).unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
            assert!(!out.exists() && !crate::fs::partial_sibling(&out).exists());
        };
        refused(&[one(&a), one(&b)], "press id `p0` is also in");
        refused(&[one(&a), one(&c)], "calibration file differs");
        refused(&[], "no source datasets");
        refused(&[one(&dir.path().join("missing"))], "manifest.json");
        std::fs::remove_file(DatasetLayout::new(&c).depth("q0", "right", 0)).unwrap();
        refused(&[one(&c)], "missing frame file");
        let d = dir.path().join("d");
        dataset(&d, &[("r0", 6)], "calib");
        let layout = DatasetLayout::new(&d);
        let mut manifest = layout.read_manifest().unwrap();
        manifest.calibration = "../a/calibration.toml".into();
        layout.write_manifest(&manifest).unwrap();
        refused(&[one(&d)], "expected a file name in the dataset folder");
        std::fs::create_dir(&out).unwrap();
        assert!(merge(&out, &[one(&a)]).unwrap_err().to_string().contains("already exists"));
    }

    #[test]
    fn a_source_without_presses_merges() {
        let dir = tempfile::tempdir().unwrap();
        let (empty, out) = (dir.path().join("empty"), dir.path().join("out.v2"));
        dataset(&empty, &[], "calib");
        let summary = merge(&out, &[MergeSource { dir: empty, copies: 2 }]).unwrap();
        assert_eq!((summary.presses, summary.linked + summary.copied), (0, 1));
        let layout = DatasetLayout::new(&out);
        assert!(layout.check_files(&layout.read_manifest().unwrap()).is_empty());
        assert!(!dir.path().join("out.v2.partial").exists());
    }

    #[test]
    fn sources_parse_with_and_without_copies() {
        assert_eq!(MergeSource::parse("data/a").unwrap(), MergeSource { dir: "data/a".into(), copies: 1 });
        assert_eq!(MergeSource::parse("data/a:3").unwrap(), MergeSource { dir: "data/a".into(), copies: 3 });
        assert_eq!(MergeSource::parse("C:x").unwrap().copies, 1);
        assert!(MergeSource::parse("data/a:0").unwrap_err().contains("1..=1000"));
        assert!(MergeSource::parse("data/a:1001").unwrap_err().contains("got 1001"));
        assert!(MergeSource::parse("data/a:99999999999999999999").is_err());
        assert!(MergeSource::parse("data/a:-1").unwrap_err().contains("got -1"));
    }
}
