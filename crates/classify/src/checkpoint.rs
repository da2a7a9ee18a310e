//! A trained model on disk, and the checkpoint a resumed training continues from.
//!
//! For `--out DIR/NAME.safetensors`:
//!
//! ```text
//! NAME.safetensors     the weights (safetensors, burn-store; tensor names as in `model`)
//! NAME.json            ModelMeta: classes, input shape, crop, channel statistics, config,
//!                      progress, and the length and FNV-1a hash of the weights file
//! NAME.split.json      the press-level split (data::Split)
//! NAME.ckpt.bpk        resume only: the weights with their parameter ids (burnpack)
//! NAME.optim.bpk       resume only: Adam's moments (burnpack)
//! ```
//!
//! Every file is written atomically (temporary name, then rename), the sidecar last. A model
//! loads only if its sidecar parses, the weights file has the length and hash the sidecar
//! records, and the weights have the shapes the sidecar declares, so a save interrupted at any
//! point never leaves a pair that loads as valid but differs from what was saved.

use crate::config::TrainConfig;
use crate::model::{ClassifierNet, NUM_CLASSES, NetConfig};
use crate::preprocess::{MAX_CROP_PX, MAX_OUTPUT_PX};
use crate::{CHANNELS, ChannelStats, CropConfig};
use burn::prelude::*;
use burn::store::{FloatCastAdapter, HalfPrecisionAdapter, ModuleSnapshot, SafetensorsStore};
use burn::tensor::DType;
use pinch_core::dataset::PLANE_LABEL;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const MODEL_FORMAT: &str = "pinch-classifier/1";

#[derive(Debug, Error)]
pub enum ModelError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {detail}")]
    Invalid { path: PathBuf, detail: String },
}

fn invalid(path: &Path, detail: impl Into<String>) -> ModelError {
    ModelError::Invalid { path: path.to_owned(), detail: detail.into() }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io { path: path.to_owned(), source }
}

/// One epoch's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochSummary {
    pub epoch: usize,
    pub mean_loss: f64,
    pub train_accuracy: f64,
    pub seconds: f64,
}

/// How far training got.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainProgress {
    pub epochs_done: usize,
    pub steps: usize,
    pub history: Vec<EpochSummary>,
    /// The config's `max_steps` was reached.
    #[serde(default)]
    pub stopped_at_max_steps: bool,
}

/// The JSON sidecar of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    pub format: String,
    pub net: NetConfig,
    /// `[channels, height, width]` of one input.
    pub input_shape: [usize; 3],
    /// Class index i is label `class_labels[i]` (1–22 for the paper's classes).
    pub class_labels: Vec<u8>,
    pub crop: CropConfig,
    pub stats: ChannelStats,
    pub config: TrainConfig,
    /// The dataset it was trained on, as given.
    pub dataset: String,
    pub progress: TrainProgress,
    pub weights_bytes: u64,
    /// FNV-1a 64 of the weights file, hex.
    pub weights_fnv1a: String,
}

impl ModelMeta {
    /// The label of class index `index`.
    pub fn label(&self, index: usize) -> u8 {
        self.class_labels.get(index).copied().unwrap_or(0)
    }

    /// Class probabilities in the model's class order, keyed by label instead.
    pub fn by_label(&self, probabilities: &[f32]) -> std::collections::BTreeMap<u8, f32> {
        probabilities.iter().enumerate().map(|(i, &p)| (self.label(i), p)).collect()
    }

    /// The class index of `label`, if the model has that class.
    pub fn index(&self, label: u8) -> Option<usize> {
        self.class_labels.iter().position(|&l| l == label)
    }

    fn check(&self, path: &Path) -> Result<(), ModelError> {
        if self.format != MODEL_FORMAT {
            return Err(invalid(path, format!("format `{}`, expected `{MODEL_FORMAT}`", self.format)));
        }
        if self.net.in_channels != CHANNELS || self.input_shape[0] != CHANNELS {
            return Err(invalid(
                path,
                format!(
                    "input shape {:?} and network input of {} channels; pinch's inputs have {CHANNELS} channels",
                    self.input_shape, self.net.in_channels
                ),
            ));
        }
        if self.input_shape[1..] != [self.crop.output_px, self.crop.output_px]
            || !(32..=MAX_OUTPUT_PX).contains(&self.crop.output_px)
        {
            return Err(invalid(
                path,
                format!(
                    "input shape {:?} does not match the crop's {} px (32..={MAX_OUTPUT_PX})",
                    self.input_shape, self.crop.output_px
                ),
            ));
        }
        if !(self.crop.crop_px.is_finite() && self.crop.crop_px > 0.0 && self.crop.crop_px <= MAX_CROP_PX) {
            return Err(invalid(
                path,
                format!("crop.crop_px {} must be a number of pixels in (0, {MAX_CROP_PX}]", self.crop.crop_px),
            ));
        }
        let stats = self.stats.mean.iter().zip(&self.stats.std);
        if let Some((c, (mean, std))) =
            stats.enumerate().find(|(_, (m, s))| !(m.is_finite() && s.is_finite() && **s > 0.0))
        {
            return Err(invalid(
                path,
                format!("stats of channel {c}: mean {mean}, std {std}; expected finite values and std > 0"),
            ));
        }
        let mut seen = [false; 256];
        for &label in &self.class_labels {
            if !(1..=PLANE_LABEL).contains(&label) || std::mem::replace(&mut seen[label as usize], true) {
                return Err(invalid(
                    path,
                    format!("class_labels {:?}: expected distinct labels in 1..={PLANE_LABEL}", self.class_labels),
                ));
            }
        }
        if self.net.num_classes != self.class_labels.len() || self.net.num_classes == 0 {
            return Err(invalid(
                path,
                format!("{} classes but {} class labels", self.net.num_classes, self.class_labels.len()),
            ));
        }
        Ok(())
    }
}

/// The paths of a model's files (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelFiles {
    pub weights: PathBuf,
}

impl ModelFiles {
    pub fn new(weights: impl Into<PathBuf>) -> Self {
        Self { weights: weights.into() }
    }

    fn sibling(&self, suffix: &str) -> PathBuf {
        let stem = self.weights.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into());
        self.weights.with_file_name(format!("{stem}{suffix}"))
    }

    pub fn meta(&self) -> PathBuf {
        self.sibling(".json")
    }

    pub fn split(&self) -> PathBuf {
        self.sibling(".split.json")
    }

    pub fn checkpoint(&self) -> PathBuf {
        self.sibling(".ckpt.bpk")
    }

    pub fn optimizer(&self) -> PathBuf {
        self.sibling(".optim.bpk")
    }
}

/// FNV-1a, 64 bit (a fingerprint against mixing files of two saves, not a security hash).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    pinch_core::fs::write_atomic(path, bytes).map_err(io(path))
}

/// How the weights are stored on disk; they are always computed in f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredPrecision {
    F32,
    /// Convolutions and linear layers in f16 (half the file); batch norms stay f32, since
    /// their running variances underflow in f16 (burn-store's `HalfPrecisionAdapter`).
    F16,
}

/// Saves the weights in f32, then the sidecar (with the weights' fingerprint).
pub fn save_model(files: &ModelFiles, net: &ClassifierNet, meta: &ModelMeta) -> Result<(), ModelError> {
    save_model_as(files, net, meta, StoredPrecision::F32)
}

/// Saves the weights at `precision`, then the sidecar.
pub fn save_model_as(
    files: &ModelFiles,
    net: &ClassifierNet,
    meta: &ModelMeta,
    precision: StoredPrecision,
) -> Result<(), ModelError> {
    let mut store = SafetensorsStore::from_bytes(None).metadata("format", MODEL_FORMAT);
    if precision == StoredPrecision::F16 {
        store = store.with_to_adapter(HalfPrecisionAdapter::new());
    }
    net.save_into(&mut store).map_err(|e| invalid(&files.weights, format!("cannot serialise the weights: {e}")))?;
    let bytes = store.get_bytes().map_err(|e| invalid(&files.weights, format!("cannot serialise the weights: {e}")))?;
    let meta = ModelMeta {
        weights_bytes: bytes.len() as u64,
        weights_fnv1a: format!("{:016x}", fnv1a64(&bytes)),
        ..meta.clone()
    };
    meta.check(&files.meta())?;
    // Serialised before anything is written: it fails only on a config path that is not UTF-8.
    let sidecar = serde_json::to_string_pretty(&meta).map_err(|e| {
        invalid(&files.meta(), format!("cannot be written as JSON (is a path in the config not UTF-8?): {e}"))
    })?;
    write(&files.weights, &bytes)?;
    write(&files.meta(), sidecar.as_bytes())
}

/// Reads and checks a sidecar.
pub fn read_meta(files: &ModelFiles) -> Result<ModelMeta, ModelError> {
    let path = files.meta();
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let meta: ModelMeta =
        serde_json::from_str(&text).map_err(|e| invalid(&path, format!("not a pinch model sidecar: {e}")))?;
    meta.check(&path)?;
    Ok(meta)
}

/// Loads a model onto `device`, checking its files against each other (see the module docs).
pub fn load_model(files: &ModelFiles, device: &Device) -> Result<(ClassifierNet, ModelMeta), ModelError> {
    // The weights first: they are the file the user named.
    let bytes = std::fs::read(&files.weights).map_err(io(&files.weights))?;
    let meta = read_meta(files)?;
    if bytes.len() as u64 != meta.weights_bytes || format!("{:016x}", fnv1a64(&bytes)) != meta.weights_fnv1a {
        return Err(invalid(
            &files.weights,
            format!(
                "{} bytes, not the {} bytes (FNV-1a {}) that {} records: the files are from different saves, or the save was interrupted",
                bytes.len(),
                meta.weights_bytes,
                meta.weights_fnv1a,
                files.meta().display()
            ),
        ));
    }
    let mut net = ClassifierNet::new(&meta.net, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes)).with_from_adapter(FloatCastAdapter::to(DType::F32));
    net.load_from(&mut store).map_err(|e| {
        invalid(
            &files.weights,
            format!(
                "weights do not fit the network of {} classes and {} input channels that the sidecar declares: {e}",
                meta.net.num_classes, meta.net.in_channels
            ),
        )
    })?;
    if let Some(module) = first_non_finite_parameter(&net) {
        return Err(invalid(&files.weights, format!("parameters of `{module}` hold NaN or infinite values")));
    }
    if net.config() != meta.net {
        return Err(invalid(
            &files.weights,
            format!("weights are of a {:?} network, the sidecar says {:?}", net.config(), meta.net),
        ));
    }
    Ok((net, meta))
}

/// The module path of the first float parameter with a NaN or infinite value: such a model
/// would classify everything with confidence NaN.
fn first_non_finite_parameter(net: &ClassifierNet) -> Option<String> {
    #[derive(Default)]
    struct Finder {
        path: Vec<String>,
        found: Option<String>,
    }
    impl burn::module::ModuleVisitor for Finder {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_owned());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            if self.found.is_none() && !param.val().is_finite().all().into_scalar::<bool>() {
                self.found = Some(self.path.join("."));
            }
        }
    }
    let mut finder = Finder::default();
    net.visit(&mut finder);
    finder.found
}

/// Copies the model at `from` to `to` with its weights stored at `precision`, together with its
/// split (so that evaluating the copy uses the same held-out presses). `to` must not hold a
/// model yet.
pub fn export_model(from: &ModelFiles, to: &ModelFiles, precision: StoredPrecision) -> Result<ModelMeta, ModelError> {
    // A copy never replaces a model: not its source, and not one already at `to`.
    if let Some(existing) = [to.weights.clone(), to.meta(), to.split()].into_iter().find(|path| path.exists()) {
        return Err(invalid(&existing, "already exists; export to a new name"));
    }
    let (net, meta) = load_model(from, &Device::flex())?;
    let Some(name) = to.weights.file_name() else {
        return Err(invalid(&to.weights, "has no file name"));
    };
    let dir = match to.weights.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    // The weights, the sidecar and the split arrive together or not at all.
    let io_error = |path: PathBuf, source| ModelError::Io { path, source };
    pinch_core::fs::write_files_together(dir, io_error, |stage| {
        let staged = ModelFiles::new(stage.join(name));
        save_model_as(&staged, &net, &meta, precision)?;
        if from.split().exists() {
            let split = std::fs::read(from.split()).map_err(io(&from.split()))?;
            write(&staged.split(), &split)?;
        }
        Ok(())
    })?;
    read_meta(to)
}

/// Checks that a model has the paper's 22 classes, labels 1–22.
pub fn require_paper_classes(meta: &ModelMeta, origin: &Path) -> Result<(), ModelError> {
    let expected: Vec<u8> = (1..=NUM_CLASSES as u8).collect();
    if meta.class_labels != expected {
        return Err(invalid(
            origin,
            format!(
                "the model has {} classes {:?}; expected the {NUM_CLASSES} labels 1–22",
                meta.net.num_classes, meta.class_labels
            ),
        ));
    }
    Ok(())
}

/// Writes the resume checkpoint: weights with parameter ids, and the optimiser's state.
pub fn save_checkpoint(
    files: &ModelFiles,
    net: &ClassifierNet,
    optimizer: &burn::optim::ModuleOptimizer,
) -> Result<(), ModelError> {
    let record = net.clone().into_record().into_bytes().map_err(|e| invalid(&files.checkpoint(), e.to_string()))?;
    let optim = optimizer.into_bytes().map_err(|e| invalid(&files.optimizer(), e.to_string()))?;
    write(&files.optimizer(), &optim)?;
    write(&files.checkpoint(), &record)
}

/// Restores what [`save_checkpoint`] wrote into a network of the same shape and an optimiser.
pub fn load_checkpoint(
    files: &ModelFiles,
    net: ClassifierNet,
    optimizer: burn::optim::ModuleOptimizer,
) -> Result<(ClassifierNet, burn::optim::ModuleOptimizer), ModelError> {
    let read = |path: &Path| std::fs::read(path).map_err(io(path));
    let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(read(&files.checkpoint())?))
        .map_err(|e| invalid(&files.checkpoint(), format!("not a checkpoint: {e}")))?;
    let net = net
        .try_load_record(record)
        .map_err(|e| invalid(&files.checkpoint(), format!("does not fit the network: {e}")))?;
    let optimizer = optimizer
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(read(&files.optimizer())?))
        .map_err(|e| invalid(&files.optimizer(), format!("not an optimiser state: {e}")))?;
    Ok((net, optimizer))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Turns every float parameter whose module path contains `target` into NaN.
    struct Poison {
        target: &'static str,
        path: Vec<String>,
    }

    impl burn::module::ModuleMapper for Poison {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_owned());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn map_float<const D: usize>(
            &mut self,
            param: burn::module::Param<Tensor<D>>,
        ) -> burn::module::Param<Tensor<D>> {
            if self.path.iter().any(|p| p == self.target) { param.map(|t| t.mul_scalar(f32::NAN)) } else { param }
        }
    }

    #[test]
    fn a_parameter_with_nan_is_found_by_its_module() {
        let net = ClassifierNet::new(&NetConfig::default(), &Device::flex());
        assert_eq!(first_non_finite_parameter(&net), None);
        let poisoned = net.map(&mut Poison { target: "fc2", path: Vec::new() });
        let found = first_non_finite_parameter(&poisoned).expect("fc2 holds NaN");
        assert!(found.contains("fc2"), "{found}");
    }

    #[test]
    fn a_batch_norm_running_statistic_with_nan_is_found_too() {
        // Running statistics are buffers, not trainable parameters, but burn's visitor sees them
        // as floats, so the same check covers a file whose running variance is NaN.
        let net = ClassifierNet::new(&NetConfig::default(), &Device::flex());
        let poisoned = net.map(&mut Poison { target: "running_var", path: Vec::new() });
        let found = first_non_finite_parameter(&poisoned).expect("a running variance holds NaN");
        assert!(found.ends_with("running_var"), "{found}");
    }
}
