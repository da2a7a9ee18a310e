//! From a dataset folder (DESIGN.md "Files a user touches", [`pinch_core::dataset`]) to network
//! inputs: the press-level split, the list of frames, and each frame's 5-channel crop.
//!
//! One sample is one frame of one sensor. Perception (paper §III-B) runs on its depth image;
//! the crop is centred on the largest cluster and turned by its PCA angle (paper §III-E.2).
//! A frame where perception finds nothing is cropped at the image centre with an empty mask,
//! which is what label 22 ("plane or nothing detected") looks like at inference too.
//!
//! The split holds out whole presses: frames of one press are near-duplicates, so splitting
//! frames would leak the test set into training.

use crate::{ClusterInput, CropConfig, PreprocessError, crop_centre, crop_cluster};
use pinch_core::dataset::{DatasetError, DatasetLayout, Manifest, PressMeta};
use pinch_core::{RadialDepth, RgbImage};
use pinch_tactile::sensor::{Calibration, SensorError, deformation, read_depth_png_um, read_rgb_png};
use pinch_tactile::{Perceiver, PerceptionConfig, PerceptionError};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The format tag of a split file.
pub const SPLIT_FORMAT: &str = "pinch-split/1";

#[derive(Debug, Error)]
pub enum DataError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Sensor(#[from] SensorError),
    #[error("{path}: perception failed: {source}")]
    Perception { path: PathBuf, source: PerceptionError },
    #[error("{path}: {source}")]
    Preprocess { path: PathBuf, source: PreprocessError },
    #[error("{path}: {detail}")]
    Invalid { path: PathBuf, detail: String },
}

fn invalid(path: &Path, detail: impl Into<String>) -> DataError {
    DataError::Invalid { path: path.to_owned(), detail: detail.into() }
}

/// One sample: a frame of one sensor in one press.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FrameRef {
    pub press: String,
    pub label: u8,
    pub sensor: String,
    pub frame: usize,
}

/// An opened, checked dataset folder.
pub struct Dataset {
    pub layout: DatasetLayout,
    pub manifest: Manifest,
    pub presses: Vec<PressMeta>,
    perceiver: Perceiver,
    reference: RadialDepth,
    centre_px: [f64; 2],
}

impl Dataset {
    /// Opens `dir`: reads the manifest, its calibration and every press's metadata, and refuses
    /// a dataset with a missing press, a press without frames, or no presses at all.
    pub fn open(dir: &Path) -> Result<Self, DataError> {
        let layout = DatasetLayout::new(dir);
        let manifest = layout.read_manifest()?;
        if manifest.presses.is_empty() {
            return Err(invalid(&layout.manifest(), "the manifest lists no presses"));
        }
        if manifest.sensors.is_empty() {
            return Err(invalid(&layout.manifest(), "the manifest lists no sensors"));
        }
        let calib = Calibration::from_path(&dir.join(&manifest.calibration))?;
        let mut presses = Vec::with_capacity(manifest.presses.len());
        for entry in &manifest.presses {
            let path = layout.press_meta(&entry.id);
            if !layout.press_dir(&entry.id).is_dir() {
                return Err(invalid(
                    &layout.press_dir(&entry.id),
                    format!("press `{}` named in the manifest is missing", entry.id),
                ));
            }
            let meta = layout.read_press(&entry.id)?;
            if meta.label != entry.label || meta.frames != entry.frames {
                return Err(invalid(
                    &path,
                    format!(
                        "label {} / {} frames differ from the manifest's {} / {}",
                        meta.label, meta.frames, entry.label, entry.frames
                    ),
                ));
            }
            if meta.frames == 0 {
                return Err(invalid(&path, "press has no frames"));
            }
            presses.push(meta);
        }
        let perceiver = Perceiver::new(&calib, PerceptionConfig::default())
            .map_err(|source| DataError::Perception { path: dir.join(&manifest.calibration), source })?;
        Ok(Self {
            reference: calib.reference_depth(),
            centre_px: calib.center_px(),
            perceiver,
            layout,
            manifest,
            presses,
        })
    }

    /// FNV-1a 64 (hex) over every press's id, label, frame count and seed.
    pub fn fingerprint(&self) -> String {
        let text: String =
            self.presses.iter().map(|p| format!("{}:{}:{}:{};", p.id, p.label, p.frames, p.seed)).collect();
        format!("{:016x}", crate::checkpoint::fnv1a64(text.as_bytes()))
    }

    /// Press ids per class label.
    pub fn presses_by_label(&self) -> BTreeMap<u8, Vec<String>> {
        let mut by_label: BTreeMap<u8, Vec<String>> = BTreeMap::new();
        for p in &self.presses {
            by_label.entry(p.label).or_default().push(p.id.clone());
        }
        by_label
    }

    /// Every `stride`-th frame of each sensor of the given presses, in manifest order.
    pub fn frames(&self, presses: &BTreeSet<String>, stride: usize) -> Vec<FrameRef> {
        self.frames_where(presses, |count| (0..count).step_by(stride.max(1)).collect())
    }

    /// Up to `per_press` frames of every press in `presses`, spread evenly from its first frame
    /// to its last (None: every frame), for each sensor.
    pub fn frames_spread(&self, presses: &BTreeSet<String>, per_press: Option<usize>) -> Vec<FrameRef> {
        self.frames_where(presses, |count| spread(count, per_press.unwrap_or(count)))
    }

    fn frames_where(&self, presses: &BTreeSet<String>, pick: impl Fn(usize) -> Vec<usize>) -> Vec<FrameRef> {
        let mut frames = Vec::new();
        for p in self.presses.iter().filter(|p| presses.contains(&p.id)) {
            for sensor in &self.manifest.sensors {
                for frame in pick(p.frames) {
                    frames.push(FrameRef { press: p.id.clone(), label: p.label, sensor: sensor.clone(), frame });
                }
            }
        }
        frames
    }

    /// The un-normalised crop of one sample.
    pub fn load(&self, frame: &FrameRef, crop: &CropConfig) -> Result<Vec<f32>, DataError> {
        let rgb_path = self.layout.rgb(&frame.press, &frame.sensor, frame.frame);
        let depth_path = self.layout.depth(&frame.press, &frame.sensor, frame.frame);
        let rgb = read_rgb_png(&rgb_path)?;
        let depth = read_depth_png_um(&depth_path)?;
        self.crop(&rgb, &depth, &depth_path, crop)
    }

    fn crop(
        &self,
        rgb: &RgbImage,
        depth: &RadialDepth,
        depth_path: &Path,
        crop: &CropConfig,
    ) -> Result<Vec<f32>, DataError> {
        crop_frame(&self.perceiver, &self.reference, self.centre_px, rgb, depth, crop, depth_path)
            .map(|mut crops| crops.swap_remove(0).1)
    }
}

/// Crops of one frame with their cluster labels, largest cluster first (up to perception's
/// `max_clusters`, the paper's four); a single centred, unmasked crop labelled 0 when
/// perception finds nothing. `origin` names the depth image in errors.
pub fn crop_frame(
    perceiver: &Perceiver,
    reference: &RadialDepth,
    centre_px: [f64; 2],
    rgb: &RgbImage,
    depth: &RadialDepth,
    crop: &CropConfig,
    origin: &Path,
) -> Result<Vec<(u8, Vec<f32>)>, DataError> {
    let perception_error = |source| DataError::Perception { path: origin.to_owned(), source };
    let perception = perceiver.perceive_depth(depth).map_err(perception_error)?;
    let labels = perceiver.label_image(depth, &perception).map_err(perception_error)?;
    let deformation_m = deformation(depth, reference)?;
    let input = ClusterInput { rgb, deformation_m: &deformation_m, labels: &labels };
    let preprocess_error = |source| DataError::Preprocess { path: origin.to_owned(), source };
    let posed: Vec<_> = perception.clusters.iter().filter(|c| c.image.is_some()).collect();
    if posed.is_empty() {
        return Ok(vec![(0, crop_centre(&input, centre_px, crop).map_err(preprocess_error)?)]);
    }
    posed.into_iter().map(|c| Ok((c.label, crop_cluster(&input, c, crop).map_err(preprocess_error)?))).collect()
}

/// Which presses train and which are held out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    pub format: String,
    pub seed: u64,
    pub holdout_fraction: f64,
    pub train: BTreeSet<String>,
    pub heldout: BTreeSet<String>,
    /// [`Dataset::fingerprint`] of the dataset split, to tell it from another with the same
    /// press names (e.g. one generated with another seed).
    pub dataset_fingerprint: String,
}

impl Split {
    /// Holds out `round(fraction · n)` (at least one) of each class's n presses, chosen with
    /// `seed`. Every class needs two presses, so that both sides have one.
    pub fn by_press(dataset: &Dataset, fraction: f64, seed: u64) -> Result<Self, DataError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut split = Self {
            format: SPLIT_FORMAT.into(),
            seed,
            holdout_fraction: fraction,
            train: BTreeSet::new(),
            heldout: BTreeSet::new(),
            dataset_fingerprint: dataset.fingerprint(),
        };
        for (label, mut ids) in dataset.presses_by_label() {
            if ids.len() < 2 {
                return Err(invalid(
                    &dataset.layout.manifest(),
                    format!("class {label} has {} press(es); at least 2 are needed to hold one out", ids.len()),
                ));
            }
            ids.shuffle(&mut rng);
            let held = ((fraction * ids.len() as f64).round() as usize).clamp(1, ids.len() - 1);
            split.heldout.extend(ids.drain(..held));
            split.train.extend(ids);
        }
        Ok(split)
    }

    pub fn read(path: &Path) -> Result<Self, DataError> {
        let text = std::fs::read_to_string(path).map_err(|e| invalid(path, format!("cannot read the split: {e}")))?;
        let split: Self = serde_json::from_str(&text).map_err(|e| invalid(path, format!("not a split file: {e}")))?;
        if split.format != SPLIT_FORMAT {
            return Err(invalid(path, format!("format `{}`, expected `{SPLIT_FORMAT}`", split.format)));
        }
        if let Some(both) = split.train.intersection(&split.heldout).next() {
            return Err(invalid(path, format!("press `{both}` is both in training and held out")));
        }
        Ok(split)
    }

    pub fn write(&self, path: &Path) -> Result<(), DataError> {
        let text = serde_json::to_string_pretty(self).expect("a split serialises");
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| invalid(dir, format!("cannot create the model folder: {e}")))?;
        }
        pinch_core::fs::write_atomic(path, text.as_bytes())
            .map_err(|e| invalid(path, format!("cannot write the split: {e}")))
    }

    /// Refuses a split whose presses are not all in `dataset`.
    pub fn check_against(&self, dataset: &Dataset, origin: &Path) -> Result<(), DataError> {
        let known: BTreeSet<&String> = dataset.presses.iter().map(|p| &p.id).collect();
        match self.train.iter().chain(&self.heldout).find(|id| !known.contains(id)) {
            Some(id) => {
                Err(invalid(origin, format!("press `{id}` of the split is not in {}", dataset.layout.root.display())))
            }
            None => Ok(()),
        }
    }
}

/// `n` indices spread evenly over `0..count`, first and last included (all when `n ≥ count`).
fn spread(count: usize, n: usize) -> Vec<usize> {
    match n {
        _ if n >= count => (0..count).collect(),
        0 => Vec::new(),
        1 => vec![count / 2],
        _ => (0..n).map(|i| (i * (count - 1) + (n - 1) / 2) / (n - 1)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::spread;

    #[test]
    fn spread_takes_evenly_spaced_frames_including_both_ends() {
        assert_eq!(spread(50, 10), vec![0, 5, 11, 16, 22, 27, 33, 38, 44, 49]);
        assert_eq!(spread(10, 10), (0..10).collect::<Vec<_>>());
        assert_eq!(spread(4, 10), vec![0, 1, 2, 3]);
        assert_eq!(spread(9, 1), vec![4]);
        assert_eq!(spread(9, 0), Vec::<usize>::new());
    }
}
