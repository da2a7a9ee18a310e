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
use pinch_core::RadialDepth;
use pinch_core::dataset::{
    DatasetError, DatasetLayout, FORMAT, Manifest, PLANE_LABEL, PressEntry, PressMeta, TWO_SCREWS_LABEL, check_press_id,
};
use pinch_tactile::sensor::{Calibration, SensorError, deepest_deformation_m, read_depth_png_um, read_rgb_png};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use thiserror::Error;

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
        [] => PLANE_LABEL,
        [one] => *one,
        _ => TWO_SCREWS_LABEL,
    }
}

/// Writes the frames of the attempts in `attempts` (all if `None`) of the run whose records
/// are at `records` into a new dataset at `out`, which must not exist yet. Press ids are
/// `{prefix}{attempt:04}`, so harvests of several runs can be told apart. Every frame is read
/// and checked before anything is written, and the dataset is built in `out` + `.partial` and
/// renamed at the end, so a failed harvest leaves no dataset behind.
pub fn harvest_run(
    records: &Path,
    out: &Path,
    calib: &Calibration,
    attempts: Option<Range<usize>>,
    prefix: &str,
) -> Result<HarvestSummary, HarvestError> {
    if !prefix.is_empty() {
        check_press_id(prefix)
            .map_err(|detail| HarvestError::Invalid { path: out.to_owned(), detail: format!("prefix: {detail}") })?;
    }
    let (header, records_read, _) = read_records(records)?;
    if out.exists() {
        return Err(HarvestError::Invalid {
            path: out.to_owned(),
            detail: "already exists; harvest into a new folder".into(),
        });
    }
    let reference = calib.reference_depth();
    let mut summary = HarvestSummary::default();
    let mut presses = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for record in records_read.iter().filter(|r| attempts.as_ref().is_none_or(|a| a.contains(&r.attempt))) {
        if !seen.insert(record.attempt) {
            let detail = format!("attempt {} is recorded twice", record.attempt);
            return Err(HarvestError::Invalid { path: records.to_owned(), detail });
        }
        let Some(views) = saved_views(record, records)? else {
            summary.without_frames += 1;
            continue;
        };
        let Some(held) = &record.ground_truth_labels else {
            summary.without_ground_truth += 1;
            continue;
        };
        if let Some(label) = held.iter().find(|&&l| !(1..TWO_SCREWS_LABEL).contains(&l)) {
            let detail = format!("attempt {}: held label {label} is not a catalogue object 1–20", record.attempt);
            return Err(HarvestError::Invalid { path: records.to_owned(), detail });
        }
        let mut indentation_m = 0.0f64;
        for view in &views {
            let rgb = read_rgb_png(&view.rgb)?;
            calib.check_size(rgb.width(), rgb.height(), &view.rgb.display().to_string())?;
            indentation_m = indentation_m.max(deepest_indentation_m(&view.depth, calib, &reference)?);
        }
        let meta = PressMeta {
            id: format!("{prefix}{:04}", record.attempt),
            label: class_of_held(held),
            object_labels: held.clone(),
            frames: 1,
            press_depths_m: vec![indentation_m],
            seed: record.attempt as u64,
        };
        *summary.presses_per_label.entry(meta.label).or_default() += 1;
        presses.push((meta, views));
    }
    if presses.is_empty() {
        let detail = if summary.without_ground_truth > 0 {
            "the attempts in range that saved frames have no ground truth (a real cell's run: label its frames by hand)"
        } else {
            "no attempt in range saved classification frames (run `pinch demo` with --save-frames N)"
        };
        return Err(HarvestError::Invalid { path: records.to_owned(), detail: detail.into() });
    }
    let io = |path, source| HarvestError::Io { path, source };
    pinch_core::fs::build_folder(out, io, |partial| {
        write_dataset(partial, calib, &presses, records, &header.configuration)
    })?;
    Ok(summary)
}

/// The deepest gel indentation in a saved depth frame, metres.
fn deepest_indentation_m(depth_png: &Path, calib: &Calibration, reference: &RadialDepth) -> Result<f64, HarvestError> {
    let depth = read_depth_png_um(depth_png)?;
    calib.check_size(depth.width(), depth.height(), &depth_png.display().to_string())?;
    Ok(deepest_deformation_m(&depth, reference)?)
}

fn write_dataset(
    dir: &Path,
    calib: &Calibration,
    presses: &[(PressMeta, Vec<SavedView>)],
    records: &Path,
    configuration: &str,
) -> Result<(), HarvestError> {
    let layout = DatasetLayout::new(dir);
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| HarvestError::Io { path, source }
    };
    let calib_path = dir.join("calibration.toml");
    pinch_core::fs::write_atomic(&calib_path, calib.to_toml_string().as_bytes()).map_err(io(&calib_path))?;
    for (meta, views) in presses {
        std::fs::create_dir_all(layout.press_dir(&meta.id)).map_err(io(&layout.press_dir(&meta.id)))?;
        for view in views {
            std::fs::copy(&view.rgb, layout.rgb(&meta.id, view.sensor, 0)).map_err(io(&view.rgb))?;
            std::fs::copy(&view.depth, layout.depth(&meta.id, view.sensor, 0)).map_err(io(&view.depth))?;
        }
        layout.finish_press(meta)?;
    }
    layout.write_manifest(&Manifest {
        format: FORMAT.into(),
        calibration: "calibration.toml".into(),
        sensors: vec!["right".into(), "left".into()],
        presses: presses
            .iter()
            .map(|(m, _)| PressEntry { id: m.id.clone(), label: m.label, frames: m.frames })
            .collect(),
        provenance: vec![
            ("generator".into(), "pinch-pipeline harvest".into()),
            ("records".into(), records.display().to_string()),
            ("configuration".into(), configuration.into()),
        ],
    })?;
    Ok(())
}

/// One sensor's saved frame.
struct SavedView {
    sensor: &'static str,
    rgb: PathBuf,
    depth: PathBuf,
}

/// The record's saved right and left frames (`None` when it saved none). A relative path is
/// taken as written when it exists (the demo records them relative to where it ran), else
/// relative to the records file's folder (a run folder that was moved).
fn saved_views(record: &AttemptRecord, records: &Path) -> Result<Option<Vec<SavedView>>, HarvestError> {
    if record.frames.is_empty() {
        return Ok(None);
    }
    let base = records.parent().unwrap_or(Path::new("."));
    let find = |suffix: &str| -> Result<PathBuf, HarvestError> {
        let written = record.frames.iter().find(|p| p.to_string_lossy().ends_with(suffix)).ok_or_else(|| {
            HarvestError::Invalid {
                path: records.to_owned(),
                detail: format!("attempt {} lists frames but none ending in {suffix}", record.attempt),
            }
        })?;
        let path = if written.is_absolute() || written.exists() { written.clone() } else { base.join(written) };
        if path.is_file() {
            Ok(path)
        } else {
            Err(HarvestError::Invalid {
                path: records.to_owned(),
                detail: format!("attempt {}: frame {} is missing", record.attempt, written.display()),
            })
        }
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
            left_led_control_steps: 0,
            pinch_extent_m: None,
            singulations: 0,
            outcome: Outcome::Rejected { label: 21 },
            frames,
            backend: Default::default(),
        }
    }

    /// The records file of a run made of `attempts`, in `dir`.
    fn write_run(dir: &Path, attempts: &[&AttemptRecord]) -> PathBuf {
        let records = dir.join("records.jsonl");
        let mut writer = RecordWriter::create(&records, &RunHeader::new("test run")).unwrap();
        attempts.iter().for_each(|r| writer.append(r).unwrap());
        records
    }

    #[test]
    fn a_run_with_saved_frames_becomes_a_labelled_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let calib = Calibration::densetact_default();
        let attempts = [
            record(dir.path(), &calib, 0, Some(vec![5]), Some(0.004)),
            record(dir.path(), &calib, 1, Some(vec![]), None),
            record(dir.path(), &calib, 2, Some(vec![3, 8]), Some(0.002)),
            record(dir.path(), &calib, 3, None, Some(0.002)),
            record(dir.path(), &calib, 4, Some(vec![7]), Some(0.003)),
        ];
        let mut attempts = attempts;
        // A run folder that moved: frame paths relative to the records' folder.
        for path in &mut attempts[2].frames {
            *path = path.strip_prefix(dir.path()).unwrap().to_owned();
        }
        let records = write_run(dir.path(), &attempts.iter().collect::<Vec<_>>());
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
        assert!(again.contains("inhand") && again.contains("already exists"), "{again}");
        let none = dir.path().join("none");
        let empty = harvest_run(&records, &none, &calib, Some(1..2), "x").unwrap_err().to_string();
        assert!(empty.contains("records.jsonl") && empty.contains("--save-frames"), "{empty}");
        let unlabelled = harvest_run(&records, &none, &calib, Some(3..4), "x").unwrap_err().to_string();
        assert!(unlabelled.contains("no ground truth"), "{unlabelled}");
        let escaping = harvest_run(&records, &none, &calib, None, "../../evil").unwrap_err().to_string();
        assert!(escaping.contains("prefix") && escaping.contains("../../evil"), "{escaping}");
        assert!(!none.exists(), "a refused harvest writes nothing");
        assert!(!dir.path().join("evil0000").exists() && !dir.path().parent().unwrap().join("evil0000").exists());
    }

    #[test]
    fn a_missing_or_corrupt_frame_is_named_and_nothing_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let calib = Calibration::densetact_default();
        let good = record(dir.path(), &calib, 0, Some(vec![5]), Some(0.004));
        let broken = record(dir.path(), &calib, 1, Some(vec![3]), Some(0.004));
        let gone = record(dir.path(), &calib, 2, Some(vec![3]), Some(0.004));
        let records = write_run(dir.path(), &[&good, &broken, &gone]);
        std::fs::write(&broken.frames[3], b"not a png").unwrap();
        std::fs::remove_file(&gone.frames[2]).unwrap();
        let out = dir.path().join("inhand");
        let err = harvest_run(&records, &out, &calib, Some(0..2), "a").unwrap_err().to_string();
        assert!(err.contains("attempt0001_left_depth_um.png"), "{err}");
        assert!(!out.exists() && !pinch_core::fs::partial_sibling(&out).exists());
        let err = harvest_run(&records, &out, &calib, Some(2..3), "a").unwrap_err().to_string();
        assert!(err.contains("attempt0002_left_rgb.png") && err.contains("missing"), "{err}");
        assert!(!out.exists());
    }

    #[test]
    fn a_repeated_attempt_an_unknown_held_label_or_a_frame_of_another_size_is_refused() {
        let calib = Calibration::densetact_default();
        // Each case is a run of its own folder.
        let refused = |attempt: usize, held: Vec<u8>, twice: bool, edit: fn(&AttemptRecord)| {
            let dir = tempfile::tempdir().unwrap();
            let record = record(dir.path(), &calib, attempt, Some(held), Some(0.004));
            edit(&record);
            let records = write_run(dir.path(), &if twice { vec![&record, &record] } else { vec![&record] });
            let out = dir.path().join("inhand");
            let err = harvest_run(&records, &out, &calib, None, "a").unwrap_err().to_string();
            assert!(!out.exists(), "{err}");
            err
        };
        assert!(refused(0, vec![5], true, |_| {}).contains("attempt 0 is recorded twice"));
        assert!(refused(1, vec![99], false, |_| {}).contains("held label 99"));
        let err = refused(2, vec![5], false, |r| write_rgb_png(&r.frames[0], &RgbImage::zeros(8, 8)).unwrap());
        assert!(err.contains("attempt0002_right_rgb.png") && err.contains("8"), "{err}");
    }

    #[test]
    fn held_objects_map_to_the_papers_classes() {
        assert_eq!(class_of_held(&[]), 22);
        assert_eq!(class_of_held(&[7]), 7);
        assert_eq!(class_of_held(&[3, 8]), 21);
        assert_eq!(class_of_held(&[1, 1, 5]), 21);
    }
}
