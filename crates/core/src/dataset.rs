//! The on-disk tactile dataset (DESIGN.md, "Files a user touches"), the same for generated and
//! recorded data, so a real dataset in this layout loads with no code change:
//!
//! ```text
//! DIR/manifest.json            Manifest: format, calibration file, sensors, every press
//! DIR/calibration.toml         the sensor calibration the frames were taken with
//! DIR/presses/<id>/press.json  PressMeta: label, objects, press depths, seed
//! DIR/presses/<id>/<sensor>_rgb_<k>.png     8-bit RGB
//! DIR/presses/<id>/<sensor>_depth_<k>.png   16-bit radial depth, micrometres
//! ```
//!
//! A press folder counts only once its `press.json` exists; it is written last and atomically,
//! so an interrupted generation never leaves a half press that loads as good, and resuming
//! re-renders exactly the presses without one.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub mod merge;
pub use merge::{MergeSource, MergeSummary, merge};

pub const FORMAT: &str = "pinch-dataset/1";
pub const MANIFEST_FILE: &str = "manifest.json";
pub const PRESS_FILE: &str = "press.json";

/// Class 21 (DESIGN.md's label table): two screws, or any two or more objects held together.
pub const TWO_SCREWS_LABEL: u8 = 21;
/// Class 22: a plane, or nothing detected.
pub const PLANE_LABEL: u8 = 22;

/// The dataset's table of contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    /// The calibration file, relative to the dataset folder.
    pub calibration: String,
    /// Sensor names used in frame file names, e.g. `["right", "left"]`.
    pub sensors: Vec<String>,
    pub presses: Vec<PressEntry>,
    /// Free-form provenance (generator, seed, command line).
    #[serde(default)]
    pub provenance: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PressEntry {
    pub id: String,
    pub label: u8,
    pub frames: usize,
}

/// One press: an object (or two, or none) between the sensors, frames through the press.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PressMeta {
    pub id: String,
    /// Class label (DESIGN.md's table: 1–20 objects, 21 two screws, 22 plane / nothing).
    pub label: u8,
    /// Catalogue labels of the objects pressed (empty for nothing, `[0]` for a plane).
    pub object_labels: Vec<u8>,
    pub frames: usize,
    /// Gel indentation of each frame, metres.
    pub press_depths_m: Vec<f64>,
    pub seed: u64,
}

#[derive(Debug, Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {detail}")]
    Invalid { path: PathBuf, detail: String },
}

impl DatasetError {
    fn invalid(path: &Path, detail: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_owned(), detail: detail.into() }
    }
}

/// Paths inside a dataset folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetLayout {
    pub root: PathBuf,
}

impl DatasetLayout {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn manifest(&self) -> PathBuf {
        self.root.join(MANIFEST_FILE)
    }

    pub fn press_dir(&self, id: &str) -> PathBuf {
        self.root.join("presses").join(id)
    }

    pub fn press_meta(&self, id: &str) -> PathBuf {
        self.press_dir(id).join(PRESS_FILE)
    }

    pub fn rgb(&self, id: &str, sensor: &str, frame: usize) -> PathBuf {
        self.press_dir(id).join(format!("{sensor}_rgb_{frame:03}.png"))
    }

    pub fn depth(&self, id: &str, sensor: &str, frame: usize) -> PathBuf {
        self.press_dir(id).join(format!("{sensor}_depth_{frame:03}.png"))
    }

    pub fn read_manifest(&self) -> Result<Manifest, DatasetError> {
        let path = self.manifest();
        let manifest: Manifest = read_json(&path)?;
        if manifest.format != FORMAT {
            return Err(DatasetError::invalid(&path, format!("format `{}`, expected `{FORMAT}`", manifest.format)));
        }
        let mut ids = std::collections::HashSet::new();
        for entry in &manifest.presses {
            check_press_id(&entry.id).map_err(|detail| DatasetError::invalid(&path, detail))?;
            if !ids.insert(entry.id.as_str()) {
                return Err(DatasetError::invalid(&path, format!("press id `{}` is listed twice", entry.id)));
            }
        }
        Ok(manifest)
    }

    pub fn write_manifest(&self, manifest: &Manifest) -> Result<(), DatasetError> {
        write_json(&self.manifest(), manifest)
    }

    pub fn read_press(&self, id: &str) -> Result<PressMeta, DatasetError> {
        let path = self.press_meta(id);
        let meta: PressMeta = read_json(&path)?;
        if meta.id != id || meta.press_depths_m.len() != meta.frames {
            return Err(DatasetError::invalid(
                &path,
                format!(
                    "inconsistent press: id `{}`, {} frames, {} depths",
                    meta.id,
                    meta.frames,
                    meta.press_depths_m.len()
                ),
            ));
        }
        Ok(meta)
    }

    /// Writes the press's metadata last, marking the press complete.
    pub fn finish_press(&self, meta: &PressMeta) -> Result<(), DatasetError> {
        write_json(&self.press_meta(&meta.id), meta)
    }

    /// Whether a press is complete (its metadata exists and parses).
    pub fn press_is_complete(&self, id: &str) -> bool {
        self.read_press(id).is_ok()
    }

    /// Checks that every press of the manifest is complete and has every frame file; returns
    /// the problems found (empty when the dataset is intact).
    pub fn check_files(&self, manifest: &Manifest) -> Vec<DatasetError> {
        let mut problems = Vec::new();
        for entry in &manifest.presses {
            match self.read_press(&entry.id) {
                Err(e) => problems.push(e),
                Ok(meta) if meta.label != entry.label || meta.frames != entry.frames => {
                    problems.push(DatasetError::invalid(
                        &self.press_meta(&entry.id),
                        "label or frame count differs from the manifest",
                    ));
                }
                Ok(meta) => {
                    for sensor in &manifest.sensors {
                        for k in 0..meta.frames {
                            for path in [self.rgb(&entry.id, sensor, k), self.depth(&entry.id, sensor, k)] {
                                if !path.is_file() {
                                    problems.push(DatasetError::invalid(&path, "missing frame file"));
                                }
                            }
                        }
                    }
                }
            }
        }
        if !self.root.join(&manifest.calibration).is_file() {
            problems.push(DatasetError::invalid(&self.root.join(&manifest.calibration), "missing calibration file"));
        }
        problems
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io { path: path.to_owned(), source })?;
    serde_json::from_str(&text).map_err(|e| DatasetError::invalid(path, e.to_string()))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DatasetError> {
    let text = serde_json::to_string_pretty(value).expect("dataset metadata serialises");
    crate::fs::write_atomic(path, text.as_bytes()).map_err(|source| DatasetError::Io { path: path.to_owned(), source })
}

/// Whether `id` can name a press folder: one path component of ASCII letters, digits, `_`, `-`
/// and `.`, not starting with `.`, so that no id reaches outside `presses/`.
pub fn check_press_id(id: &str) -> Result<(), String> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if id.is_empty() || id.starts_with('.') || !id.chars().all(allowed) {
        return Err(format!(
            "press id `{id}`: expected ASCII letters, digits, `_`, `-` and `.`, not starting with `.`"
        ));
    }
    Ok(())
}

/// Counts presses and frames per class label.
pub fn counts_per_label(manifest: &Manifest) -> std::collections::BTreeMap<u8, (usize, usize)> {
    let mut counts = std::collections::BTreeMap::new();
    for p in &manifest.presses {
        let entry: &mut (usize, usize) = counts.entry(p.label).or_insert((0, 0));
        // A manifest is user input: a frame count near usize::MAX must not overflow the sum.
        entry.1 = entry.1.saturating_add(p.frames);
        entry.0 += 1;
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_press_counts_once_its_metadata_is_written_and_files_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let layout = DatasetLayout::new(dir.path());
        std::fs::create_dir_all(layout.press_dir("p0")).unwrap();
        assert!(!layout.press_is_complete("p0"));
        let meta = PressMeta {
            id: "p0".into(),
            label: 3,
            object_labels: vec![3],
            frames: 1,
            press_depths_m: vec![0.004],
            seed: 1,
        };
        layout.finish_press(&meta).unwrap();
        assert!(layout.press_is_complete("p0"));
        std::fs::write(dir.path().join("calibration.toml"), "").unwrap();
        let manifest = Manifest {
            format: FORMAT.into(),
            calibration: "calibration.toml".into(),
            sensors: vec!["right".into()],
            presses: vec![
                PressEntry { id: "p0".into(), label: 3, frames: 1 },
                PressEntry { id: "p9".into(), label: 4, frames: 1 },
            ],
            provenance: vec![],
        };
        layout.write_manifest(&manifest).unwrap();
        assert_eq!(layout.read_manifest().unwrap(), manifest);
        let problems: Vec<String> = layout.check_files(&manifest).iter().map(|e| e.to_string()).collect();
        assert_eq!(problems.len(), 3, "{problems:?}");
        assert!(problems.iter().any(|p| p.contains("right_rgb_000.png") && p.contains("missing frame")));
        assert!(problems.iter().any(|p| p.contains("p9") && p.contains("press.json")));
        assert_eq!(counts_per_label(&manifest)[&3], (1, 1));
    }

    #[test]
    fn a_foreign_manifest_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(MANIFEST_FILE),
            r#"{"format":"other/2","calibration":"c","sensors":[],"presses":[]}"#,
        )
        .unwrap();
        let err = DatasetLayout::new(dir.path()).read_manifest().unwrap_err();
        assert!(err.to_string().contains("expected `pinch-dataset/1`"), "{err}");
    }

    #[test]
    fn press_ids_that_leave_the_presses_folder_or_repeat_are_refused() {
        for good in ["p0", "l03_0007", "s7_0001_c2", "a.b-c"] {
            assert!(check_press_id(good).is_ok(), "{good}");
        }
        for bad in ["", "..", "../../evil0000", "a/b", ".hidden", "a b", "é"] {
            assert!(check_press_id(bad).unwrap_err().contains("press id"), "{bad}");
        }
        let dir = tempfile::tempdir().unwrap();
        let layout = DatasetLayout::new(dir.path());
        let entry = |id: &str| PressEntry { id: id.into(), label: 3, frames: 1 };
        let manifest = |presses| Manifest {
            format: FORMAT.into(),
            calibration: "calibration.toml".into(),
            sensors: vec!["right".into()],
            presses,
            provenance: vec![],
        };
        layout.write_manifest(&manifest(vec![entry("p0"), entry("../p1")])).unwrap();
        let err = layout.read_manifest().unwrap_err().to_string();
        assert!(err.contains("manifest.json") && err.contains("../p1"), "{err}");
        layout.write_manifest(&manifest(vec![entry("p0"), entry("p0")])).unwrap();
        let err = layout.read_manifest().unwrap_err().to_string();
        assert!(err.contains("`p0` is listed twice"), "{err}");
    }
}
