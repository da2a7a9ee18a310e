//! In-hand training data from a run: the classification frames a run saved (`pinch demo
//! --save-frames N`), labelled by what was really held, as a tactile dataset
//! ([`pinch_core::dataset`], `pinch-dataset/1`).
//!
//! The paper fine-tuned its classifier on data gathered during demonstrations (§IV-A); the
//! same holds here, because an object grasped out of the pile sits between the fingertips
//! differently from one laid on a sensor for the collection protocol (most screws are held by
//! the head). Each attempt with saved frames and a ground truth becomes one press of one frame
//! per sensor. Its class is the held object's label, 21 for two or more objects (the class
//! the pipeline rejects them by), 22 for nothing. Attempts without ground truth (a real cell)
//! or without saved frames are skipped and counted.

use crate::record::{AttemptRecord, RecordError, read_records};
use pinch_core::dataset::{DatasetError, DatasetLayout, FORMAT, Manifest, PressEntry, PressMeta};
use pinch_tactile::sensor::{Calibration, SensorError, deformation, read_depth_png_um};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Label of two or more objects held together.
pub const SEVERAL_OBJECTS_LABEL: u8 = 21;
/// Label of nothing held.
pub const NOTHING_LABEL: u8 = 22;

#[derive(Debug, Error)]
pub enum HarvestError {
    #[error(transparent)]
    Records(#[from] RecordError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Sensor(#[from] SensorError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {detail}")]
    Invalid { path: PathBuf, detail: String },
}

/// What a harvest wrote and skipped.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct HarvestSummary {
    /// Presses written per class label.
    pub presses_per_label: BTreeMap<u8, usize>,
    /// Attempts in range without saved frames (nothing was classified, or frames were not saved).
    pub without_frames: usize,
    /// Attempts with frames but no ground truth.
    pub without_ground_truth: usize,
}

/// The class of a grasp holding `held` (catalogue labels).
pub fn class_of_held(held: &[u8]) -> u8 {
    match held {
        [] => NOTHING_LABEL,
        [one] => *one,
        _ => SEVERAL_OBJECTS_LABEL,
    }
}

/// Writes the frames of the attempts in `attempts` (all if `None`) of the run whose records
/// are at `records` into a new dataset at `out`, which must not hold one yet. Press ids are
/// `{prefix}{attempt:04}`, so harvests of several runs can be told apart.
pub fn harvest_run(
    records: &Path,
    out: &Path,
    calib: &Calibration,
    attempts: Option<Range<usize>>,
    prefix: &str,
) -> Result<HarvestSummary, HarvestError> {
    let (header, records_read, _) = read_records(records)?;
    let layout = DatasetLayout::new(out);
    if layout.manifest().exists() {
        return Err(HarvestError::Invalid {
            path: layout.manifest(),
            detail: "a dataset is already there; harvest into a new folder".into(),
        });
    }
    std::fs::create_dir_all(out).map_err(|source| HarvestError::Io { path: out.to_owned(), source })?;
    let calib_path = out.join("calibration.toml");
    pinch_core::fs::write_atomic(&calib_path, calib.to_toml_string().as_bytes())
        .map_err(|source| HarvestError::Io { path: calib_path.clone(), source })?;
    let mut manifest = Manifest {
        format: FORMAT.into(),
        calibration: "calibration.toml".into(),
        sensors: vec!["right".into(), "left".into()],
        presses: vec![],
        provenance: vec![
            ("generator".into(), "pinch-pipeline harvest".into()),
            ("records".into(), records.display().to_string()),
            ("configuration".into(), header.configuration.clone()),
        ],
    };
    let reference = calib.reference_depth();
    let mut summary = HarvestSummary::default();
    for record in records_read.iter().filter(|r| attempts.as_ref().is_none_or(|a| a.contains(&r.attempt))) {
        let Some(frames) = saved_views(record, records)? else {
            summary.without_frames += 1;
            continue;
        };
        let Some(held) = &record.ground_truth_labels else {
            summary.without_ground_truth += 1;
            continue;
        };
        let id = format!("{prefix}{:04}", record.attempt);
        let label = class_of_held(held);
        let mut indentation_m = 0.0f64;
        for view in &frames {
            let depth = read_depth_png_um(&view.depth)?;
            let deepest = deformation(&depth, &reference)?.into_iter().filter(|d| d.is_finite()).fold(0.0f32, f32::max);
            indentation_m = indentation_m.max(f64::from(deepest));
            std::fs::create_dir_all(layout.press_dir(&id))
                .map_err(|source| HarvestError::Io { path: layout.press_dir(&id), source })?;
            copy(&view.rgb, &layout.rgb(&id, view.sensor, 0))?;
            copy(&view.depth, &layout.depth(&id, view.sensor, 0))?;
        }
        let meta = PressMeta {
            id: id.clone(),
            label,
            object_labels: held.clone(),
            frames: 1,
            press_depths_m: vec![indentation_m],
            seed: record.attempt as u64,
        };
        layout.finish_press(&meta)?;
        manifest.presses.push(PressEntry { id, label, frames: 1 });
        layout.write_manifest(&manifest)?;
        *summary.presses_per_label.entry(label).or_default() += 1;
    }
    if manifest.presses.is_empty() {
        return Err(HarvestError::Invalid {
            path: records.to_owned(),
            detail: "no attempt in range has saved classification frames with a ground truth (run `pinch demo` with --save-frames N)".into(),
        });
    }
    Ok(summary)
}

/// One sensor's saved frame.
struct SavedView {
    sensor: &'static str,
    rgb: PathBuf,
    depth: PathBuf,
}

/// The record's saved right and left frames (`None` when it saved none). Relative paths are
/// taken from the records file's folder.
fn saved_views(record: &AttemptRecord, records: &Path) -> Result<Option<Vec<SavedView>>, HarvestError> {
    if record.frames.is_empty() {
        return Ok(None);
    }
    let base = records.parent().unwrap_or(Path::new("."));
    let find = |suffix: &str| -> Result<PathBuf, HarvestError> {
        let path = record.frames.iter().find(|p| p.to_string_lossy().ends_with(suffix)).ok_or_else(|| {
            HarvestError::Invalid {
                path: records.to_owned(),
                detail: format!("attempt {} lists frames but none ending in {suffix}", record.attempt),
            }
        })?;
        Ok(if path.is_absolute() { path.clone() } else { base.join(path) })
    };
    ["right", "left"]
        .into_iter()
        .map(|sensor| {
            Ok(SavedView {
                sensor,
                rgb: find(&format!("_{sensor}_rgb.png"))?,
                depth: find(&format!("_{sensor}_depth_um.png"))?,
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

fn copy(from: &Path, to: &Path) -> Result<(), HarvestError> {
    std::fs::copy(from, to).map(|_| ()).map_err(|source| HarvestError::Io { path: from.to_owned(), source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Outcome;
    use crate::record::{RecordWriter, RunHeader};
    use pinch_core::{RadialDepth, RgbImage};
    use pinch_tactile::sensor::{write_depth_png_um, write_rgb_png};

    /// A record of `attempt` holding `held`, with right/left frames saved under `dir` when
    /// `dent_m` is given (a flat dent of that depth in the right sensor's image).
    fn record(
        dir: &Path,
        calib: &Calibration,
        attempt: usize,
        held: Option<Vec<u8>>,
        dent_m: Option<f32>,
    ) -> AttemptRecord {
        let mut frames = Vec::new();
        if let Some(dent) = dent_m {
            let reference = calib.reference_depth();
            for side in ["right", "left"] {
                let mut r = reference.r_m().to_vec();
                if side == "right" {
                    r.iter_mut().skip(200 * 640).take(640).for_each(|x| *x -= dent);
                }
                let depth = RadialDepth::new(reference.width(), reference.height(), r).unwrap();
                let rgb_path = dir.join(format!("frames/attempt{attempt:04}_{side}_rgb.png"));
                let depth_path = dir.join(format!("frames/attempt{attempt:04}_{side}_depth_um.png"));
                std::fs::create_dir_all(rgb_path.parent().unwrap()).unwrap();
                write_rgb_png(&rgb_path, &RgbImage::zeros(depth.width(), depth.height())).unwrap();
                write_depth_png_um(&depth_path, &depth).unwrap();
                frames.extend([rgb_path, depth_path]);
            }
        }
        AttemptRecord {
            attempt,
            states: vec![],
            grasp_sensed: Some(true),
            ground_truth_labels: held,
            prediction: None,
            prediction_right_only: None,
            prediction_both: None,
            control_steps: None,
            outcome: Outcome::Rejected { label: 21 },
            frames,
            backend: Default::default(),
        }
    }

    #[test]
    fn a_run_with_saved_frames_becomes_a_labelled_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let calib = Calibration::densetact_default();
        let records = dir.path().join("records.jsonl");
        let mut writer = RecordWriter::create(&records, &RunHeader::new("test run")).unwrap();
        let attempts = [
            record(dir.path(), &calib, 0, Some(vec![5]), Some(0.004)),
            record(dir.path(), &calib, 1, Some(vec![]), None),
            record(dir.path(), &calib, 2, Some(vec![3, 8]), Some(0.002)),
            record(dir.path(), &calib, 3, None, Some(0.002)),
            record(dir.path(), &calib, 4, Some(vec![7]), Some(0.003)),
        ];
        attempts.iter().for_each(|r| writer.append(r).unwrap());
        let out = dir.path().join("inhand");
        let summary = harvest_run(&records, &out, &calib, Some(0..4), "s7_").unwrap();
        assert_eq!(summary.presses_per_label, BTreeMap::from([(5, 1), (21, 1)]));
        assert_eq!((summary.without_frames, summary.without_ground_truth), (1, 1));
        let layout = DatasetLayout::new(&out);
        let manifest = layout.read_manifest().unwrap();
        assert!(layout.check_files(&manifest).is_empty());
        let ids: Vec<&str> = manifest.presses.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(ids, ["s7_0000", "s7_0002"]);
        let first = layout.read_press("s7_0000").unwrap();
        assert_eq!((first.label, first.object_labels.clone()), (5, vec![5]));
        assert!((first.press_depths_m[0] - 0.004).abs() < 2e-6, "{:?}", first.press_depths_m);
        let again = harvest_run(&records, &out, &calib, None, "s7_").unwrap_err().to_string();
        assert!(again.contains("manifest.json") && again.contains("already"), "{again}");
        let empty = harvest_run(&records, &dir.path().join("none"), &calib, Some(1..2), "x").unwrap_err().to_string();
        assert!(empty.contains("records.jsonl") && empty.contains("--save-frames"), "{empty}");
    }

    #[test]
    fn held_objects_map_to_the_papers_classes() {
        assert_eq!(class_of_held(&[]), 22);
        assert_eq!(class_of_held(&[7]), 7);
        assert_eq!(class_of_held(&[3, 8]), 21);
        assert_eq!(class_of_held(&[1, 1, 5]), 21);
    }
}
