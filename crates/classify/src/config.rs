//! Training configurations: the paper's schedule (§III-E.3: Adam, lr 2e-5, weight decay 1e-4,
//! batch 8, 400 epochs, 300×300 input, 12 % of every class held out), a `cpu` schedule that
//! trains on two CPU cores, and user configs from TOML.
//!
//! Deviations of `cpu` from the paper, and why:
//! - `output_px` 96 instead of 300: the crop still covers the paper's 300×300 px of the sensor
//!   image, sampled 3.1× coarser. ResNet18's cost scales with the pixel count, so a step is
//!   ~10× cheaper; thread pitch (the 1↔2, 3↔4 difference) is 0.6–1.1 mm ≈ 6–11 px at 300 px and
//!   2–3.5 px at 96 px, still resolved.
//! - learning rate 1e-3 instead of 2e-5: training from scratch (no ImageNet weights can be
//!   downloaded here) for few epochs; 2e-5 is a fine-tuning rate.
//! - 20 epochs instead of 400, and 10 frames of each press spread through it
//!   (`frames_per_press`; every 5th of the default 50): frames of one press are
//!   near-duplicates, so this loses little and makes an epoch 5× cheaper.
//!   Measured on the 2-core machine (shared, dev profile): 1.3 s per step of 16 at 96 px, and
//!   23 ms to preprocess a frame; the default dataset (22 classes × 10 presses × 50 frames)
//!   then gives ~3 960 training samples, 248 steps per epoch, ~5.4 min per epoch, so 20 epochs
//!   take ~1.8 h, inside the 2-hour budget. Whether 20 epochs reach the accuracy
//!   target has not been measured yet.
//! - batch 16 instead of 8: better throughput per core at this input size.
//! - random 180° turns (`augment_half_turn`): the PCA angle the crop is turned by is defined
//!   only up to π, so both orientations occur at inference.

use crate::preprocess::{MAX_CROP_PX, MAX_OUTPUT_PX};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// Everything that shapes a training run. Stored with the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The config's name (`cpu`, `paper`, or the file it came from).
    #[serde(default = "custom_name")]
    pub name: String,
    /// Side of the sensor-image square each crop covers, pixels. Paper: 300.
    pub crop_px: f64,
    /// Side of the network input, pixels. Paper: 300.
    pub output_px: usize,
    /// How the crop reads the sensor image onto the input grid (`point` when left out).
    #[serde(default)]
    pub crop_sampling: crate::CropSampling,
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    /// Fraction of every class's presses held out for evaluation. Paper: 0.12.
    pub holdout_fraction: f64,
    /// Use this many frames of each press, spread evenly from its first to its last (None:
    /// every frame). Frames of one press are near-duplicates, so a few carry its information.
    #[serde(default)]
    pub frames_per_press: Option<usize>,
    /// Turn each training crop by 180° with probability ½.
    pub augment_half_turn: bool,
    /// Freeze stages 1–3 (when starting from loaded weights).
    pub freeze_stages_1_to_3: bool,
    /// Start the trunk from torchvision-layout ResNet18 weights in this local safetensors file
    /// (see `ClassifierNet::load_torchvision_trunk`); none: from scratch.
    #[serde(default)]
    pub torchvision_weights: Option<std::path::PathBuf>,
    /// Fine-tune: start from this pinch model (its weights and channel statistics) instead of
    /// a fresh network. Its network (channels, classes) must be this config's; its crop and
    /// input size may differ, since the trunk ends in a global average pool. Keeping
    /// `crop_px / output_px` widens or narrows the field of view at the model's scale;
    /// changing it changes the objects' scale, which the fine-tune has to learn.
    #[serde(default)]
    pub init_model: Option<std::path::PathBuf>,
    /// Seed of the split, initialisation order, shuffling and augmentation.
    pub seed: u64,
    /// Stop after this many optimiser steps in total (None: run all epochs). For tests and
    /// smoke runs.
    #[serde(default)]
    pub max_steps: Option<usize>,
}

fn custom_name() -> String {
    "custom".into()
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a training config: {detail}")]
    Parse { path: String, detail: String },
    #[error("{origin}: {field} {problem}")]
    Invalid { origin: String, field: &'static str, problem: String },
}

impl TrainConfig {
    /// The paper's schedule (§III-E.3).
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            crop_px: 300.0,
            output_px: 300,
            crop_sampling: crate::CropSampling::Point,
            epochs: 400,
            batch_size: 8,
            learning_rate: 2e-5,
            weight_decay: 1e-4,
            holdout_fraction: 0.12,
            frames_per_press: None,
            augment_half_turn: false,
            freeze_stages_1_to_3: false,
            torchvision_weights: None,
            init_model: None,
            seed: 0,
            max_steps: None,
        }
    }

    /// The default: sized for two CPU cores (see the module docs for each deviation).
    pub fn cpu() -> Self {
        Self {
            name: "cpu".into(),
            output_px: 96,
            epochs: 20,
            batch_size: 16,
            learning_rate: 1e-3,
            frames_per_press: Some(10),
            augment_half_turn: true,
            ..Self::paper()
        }
    }

    /// `cpu`, `paper`, or the path of a TOML file.
    pub fn named_or_file(spec: &str) -> Result<Self, ConfigError> {
        match spec {
            "cpu" => Ok(Self::cpu()),
            "paper" => Ok(Self::paper()),
            path => Self::from_path(Path::new(path)),
        }
    }

    /// Reads a TOML config; every field is required except `name` and `max_steps`.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: origin.clone(), source })?;
        let mut config: Self =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { path: origin.clone(), detail: e.to_string() })?;
        if config.name == "custom" {
            config.name = origin.clone();
        }
        config.validate(&origin)?;
        Ok(config)
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a training config serialises")
    }

    /// Checks ranges; `origin` names the config in the error.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let invalid =
            |field, problem: &str| Err(ConfigError::Invalid { origin: origin.into(), field, problem: problem.into() });
        if !(self.crop_px.is_finite() && self.crop_px > 0.0 && self.crop_px <= MAX_CROP_PX) {
            return invalid("crop_px", &format!("must be a number of pixels in (0, {MAX_CROP_PX}]"));
        }
        if !(32..=MAX_OUTPUT_PX).contains(&self.output_px) {
            let problem = format!("must be in 32..={MAX_OUTPUT_PX} (ResNet18 downsamples 32×; the paper's is 300)");
            return invalid("output_px", &problem);
        }
        if self.epochs == 0 || self.batch_size == 0 || self.frames_per_press == Some(0) {
            return invalid("epochs, batch_size and frames_per_press", "must be at least 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return invalid("learning_rate", "must be positive");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return invalid("weight_decay", "must be zero or positive");
        }
        if !(self.holdout_fraction > 0.0 && self.holdout_fraction < 1.0) {
            return invalid("holdout_fraction", "must lie strictly between 0 and 1");
        }
        if self.init_model.is_some() && self.torchvision_weights.is_some() {
            return invalid(
                "init_model and torchvision_weights",
                "exclude each other: the torchvision trunk would overwrite the fine-tuned one",
            );
        }
        Ok(())
    }

    pub fn crop(&self) -> crate::CropConfig {
        crate::CropConfig { crop_px: self.crop_px, output_px: self.output_px, sampling: self.crop_sampling }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_configs_and_files() {
        let paper = TrainConfig::named_or_file("paper").unwrap();
        assert_eq!(
            (paper.learning_rate, paper.weight_decay, paper.batch_size, paper.epochs, paper.output_px),
            (2e-5, 1e-4, 8, 400, 300)
        );
        assert_eq!(TrainConfig::named_or_file("cpu").unwrap(), TrainConfig::cpu());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mine.toml");
        let mut mine = TrainConfig::cpu();
        mine.epochs = 3;
        std::fs::write(&path, mine.to_toml_string()).unwrap();
        assert_eq!(TrainConfig::named_or_file(path.to_str().unwrap()).unwrap().epochs, 3);
        std::fs::write(&path, mine.to_toml_string().replace("epochs = 3", "epochs = 0")).unwrap();
        let err = TrainConfig::from_path(&path).unwrap_err().to_string();
        assert!(err.contains("mine.toml") && err.contains("epochs"), "{err}");
        std::fs::write(&path, "learning_rate = 1.0\n").unwrap();
        let err = TrainConfig::from_path(&path).unwrap_err().to_string();
        assert!(err.contains("mine.toml") && err.contains("missing field"), "{err}");
        assert!(TrainConfig::named_or_file("no/such.toml").unwrap_err().to_string().contains("no/such.toml"));
        let both = TrainConfig {
            init_model: Some("tuned.safetensors".into()),
            torchvision_weights: Some("resnet18.safetensors".into()),
            ..TrainConfig::cpu()
        };
        assert!(both.validate("both").unwrap_err().to_string().contains("exclude each other"));
    }
}
