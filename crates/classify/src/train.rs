//! Training (paper §III-E.3): class-weighted cross-entropy on logits, Adam with L2 weight decay
//! (PyTorch's `Adam(weight_decay=…)`, as the authors used), mini-batches, a press-level split,
//! and a checkpoint after every epoch that a resumed run continues from.
//!
//! Class weights are `w_c = N / (K · n_c)` over the training split's `N` samples, its `K`
//! classes present and `n_c` samples of class `c` (scikit-learn's "balanced" weights); a class
//! without training samples gets 1, which no target ever selects (burn requires positive weights).

use crate::checkpoint::{
    EpochSummary, MODEL_FORMAT, ModelError, ModelFiles, ModelMeta, TrainProgress, load_checkpoint, load_model,
    read_meta, save_checkpoint, save_model,
};
use crate::config::{ConfigError, TrainConfig};
use crate::data::{DataError, Dataset, FrameRef, Split};
use crate::model::{ClassifierNet, NetConfig};
use crate::{CHANNELS, ChannelStats, half_turn};
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::Path;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum TrainError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}")]
    Resume(String),
    #[error("{0}: already exists; resume that run (`pinch train --resume`) or write the new model elsewhere")]
    WouldOverwrite(std::path::PathBuf),
    #[error("torchvision weights: {0}")]
    Weights(String),
}

/// What training reports while it runs.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainEvent {
    /// Training samples preprocessed so far.
    Loading { done: usize, total: usize },
    /// One optimiser step done.
    Step { epoch: usize, step: usize, steps_per_epoch: usize, loss: f64 },
    /// One epoch done and saved.
    Epoch(EpochSummary),
}

/// What a finished run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    pub progress: TrainProgress,
    pub split: Split,
    pub train_samples: usize,
    /// The presses whose frames were read for training.
    pub presses_read: BTreeSet<String>,
    pub resumed_from_epoch: Option<usize>,
}

/// Network inputs in memory, normalised, with their class indices.
struct Samples {
    inputs: Vec<Vec<f32>>,
    classes: Vec<usize>,
    side: usize,
}

fn load_samples(
    dataset: &Dataset,
    frames: &[FrameRef],
    config: &TrainConfig,
    observer: &mut impl FnMut(TrainEvent),
) -> Result<Vec<Vec<f32>>, DataError> {
    let crop = config.crop();
    let mut inputs = Vec::with_capacity(frames.len());
    for chunk in frames.chunks(32) {
        let loaded: Result<Vec<_>, _> = chunk.par_iter().map(|f| dataset.load(f, &crop)).collect();
        inputs.extend(loaded?);
        observer(TrainEvent::Loading { done: inputs.len(), total: frames.len() });
    }
    Ok(inputs)
}

/// `w_c = N / (K · n_c)`; 1 (unused) for classes absent from `classes`.
pub fn class_weights(classes: &[usize], num_classes: usize) -> Vec<f32> {
    let mut counts = vec![0usize; num_classes];
    classes.iter().for_each(|&c| counts[c] += 1);
    let present = counts.iter().filter(|&&n| n > 0).count().max(1);
    counts.iter().map(|&n| if n == 0 { 1.0 } else { classes.len() as f32 / (present as f32 * n as f32) }).collect()
}

fn batch_tensor(samples: &Samples, indices: &[usize], turn: &[bool], device: &Device) -> (Tensor<4>, Tensor<1, Int>) {
    let n = samples.side;
    let mut data = Vec::with_capacity(indices.len() * CHANNELS * n * n);
    for (&i, &t) in indices.iter().zip(turn) {
        if t {
            data.extend(half_turn(&samples.inputs[i]));
        } else {
            data.extend_from_slice(&samples.inputs[i]);
        }
    }
    let targets: Vec<i64> = indices.iter().map(|&i| samples.classes[i] as i64).collect();
    let input = Tensor::<4>::from_data(TensorData::new(data, [indices.len(), CHANNELS, n, n]), device);
    let targets = Tensor::<1, Int>::from_data(TensorData::new(targets, [indices.len()]), device);
    (input, targets)
}

fn check_resumable(stored: &TrainConfig, given: &TrainConfig, origin: &Path) -> Result<(), TrainError> {
    let comparable = |c: &TrainConfig| TrainConfig { epochs: 0, max_steps: None, name: String::new(), ..c.clone() };
    if comparable(stored) != comparable(given) {
        return Err(TrainError::Resume(format!(
            "{}: the model was trained with config `{}`, which differs from `{}` in {} (only epochs and max_steps may change); resume with the same config",
            origin.display(),
            stored.name,
            given.name,
            differing_fields(&comparable(stored), &comparable(given)).join(", ")
        )));
    }
    Ok(())
}

/// The top-level fields whose values differ between two configs, as `field a → b`.
fn differing_fields(a: &TrainConfig, b: &TrainConfig) -> Vec<String> {
    let table = |c: &TrainConfig| match toml::Value::try_from(c) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let (a, b) = (table(a), table(b));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let shown = |v: Option<&toml::Value>| v.map_or_else(|| "(absent)".to_owned(), ToString::to_string);
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| format!("{k} {} → {}", shown(a.get(k)), shown(b.get(k))))
        .collect()
}

/// The model a fine-tuning run starts from, checked against the config's network. The crop
/// (`crop_px`) and the input size (`output_px`) may differ from the model's: the same ratio of
/// the two shows the model's scale over a wider or narrower field of view, another ratio a new
/// scale, which the fine-tune has to learn.
fn initial_model(path: &Path, device: &Device) -> Result<(ClassifierNet, ModelMeta), TrainError> {
    let files = ModelFiles::new(path);
    let (net, meta) = load_model(&files, device)?;
    // The trunk ends in a global average pool, so the weights take any input size.
    if meta.net != NetConfig::default() {
        return Err(TrainError::Config(ConfigError::Invalid {
            origin: files.meta().display().to_string(),
            field: "init_model",
            problem: format!(
                "is a network of {} input channels and {} classes; the config trains {} and {}",
                meta.net.in_channels,
                meta.net.num_classes,
                NetConfig::default().in_channels,
                NetConfig::default().num_classes
            ),
        }));
    }
    Ok((net, meta))
}

/// A fresh run must not replace a model (or a run in progress) without being asked to.
fn refuse_to_overwrite(files: &ModelFiles) -> Result<(), TrainError> {
    match [files.weights.clone(), files.meta()].into_iter().find(|path| path.exists()) {
        Some(existing) => Err(TrainError::WouldOverwrite(existing)),
        None => Ok(()),
    }
}

/// Trains a model on `data_dir` into `files` (or continues the one there with `resume`). A
/// fresh run refuses to write over an existing model.
pub fn train(
    data_dir: &Path,
    files: &ModelFiles,
    config: &TrainConfig,
    resume: bool,
    mut observer: impl FnMut(TrainEvent),
) -> Result<TrainReport, TrainError> {
    config.validate(&config.name)?;
    if !resume {
        refuse_to_overwrite(files)?;
    }
    let dataset = Dataset::open(data_dir)?;
    let previous = if resume {
        let meta = read_meta(files)?;
        check_resumable(&meta.config, config, &files.meta())?;
        Some(meta)
    } else {
        None
    };
    let split = match &previous {
        Some(_) => {
            let split = Split::read(&files.split())?;
            split.check_against(&dataset, &files.split())?;
            if split.dataset_fingerprint != dataset.fingerprint() {
                return Err(TrainError::Resume(format!(
                    "{}: the model was trained on another dataset than {} (fingerprints differ)",
                    files.split().display(),
                    data_dir.display()
                )));
            }
            split
        }
        None => Split::by_press(&dataset, config.holdout_fraction, config.seed)?,
    };
    let frames = dataset.frames_spread(&split.train, config.frames_per_press);
    let presses_read: BTreeSet<String> = frames.iter().map(|f| f.press.clone()).collect();
    let net_config = NetConfig::default();
    let class_labels: Vec<u8> = (1..=net_config.num_classes as u8).collect();
    let classes = frames
        .iter()
        .map(|f| {
            class_labels.iter().position(|&l| l == f.label).ok_or_else(|| DataError::Invalid {
                path: dataset.layout.press_meta(&f.press),
                detail: format!("label {} is not one of the classes 1–22", f.label),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let device = Device::flex().autodiff();
    device.seed(config.seed);
    let init = match (&config.init_model, &previous) {
        (Some(path), None) => Some(initial_model(path, &device)?),
        _ => None,
    };
    let mut inputs = load_samples(&dataset, &frames, config, &mut observer)?;
    let stats = match (&previous, &init) {
        (Some(meta), _) => meta.stats,
        (None, Some((_, meta))) => meta.stats,
        (None, None) => ChannelStats::measure(&inputs),
    };
    inputs.iter_mut().for_each(|t| stats.apply(t));
    let samples = Samples { inputs, classes, side: config.output_px };

    let mut net = match init {
        Some((net, _)) => net,
        None => ClassifierNet::new(&net_config, &device),
    };
    if let (Some(path), None) = (&config.torchvision_weights, &previous) {
        net.load_torchvision_trunk(path).map_err(TrainError::Weights)?;
    }
    if config.freeze_stages_1_to_3 {
        net = net.freeze_stages_1_to_3();
    }
    let mut optimizer = optimizer(config);
    let mut progress = TrainProgress::default();
    if let Some(meta) = &previous {
        (net, optimizer) = load_checkpoint(files, net, optimizer)?;
        progress = meta.progress.clone();
    } else {
        split.write(&files.split())?;
    }
    let resumed_from_epoch = previous.as_ref().map(|m| m.progress.epochs_done);
    let loss_fn = CrossEntropyLossConfig::new()
        .with_logits(true)
        .with_weights(Some(class_weights(&samples.classes, net_config.num_classes)))
        .init(&device);

    let meta_for = |progress: &TrainProgress| ModelMeta {
        format: MODEL_FORMAT.into(),
        net: net_config,
        input_shape: [CHANNELS, config.output_px, config.output_px],
        class_labels: class_labels.clone(),
        crop: config.crop(),
        stats,
        config: config.clone(),
        dataset: data_dir.display().to_string(),
        progress: progress.clone(),
        weights_bytes: 0,
        weights_fnv1a: String::new(),
    };
    let batch = config.batch_size.min(samples.inputs.len()).max(1);
    // A last batch of one sample has no batch statistics; it joins the next epoch's shuffle.
    let steps_per_epoch = if samples.inputs.len() % batch == 1 && batch > 1 {
        samples.inputs.len() / batch
    } else {
        samples.inputs.len().div_ceil(batch)
    };
    while progress.epochs_done < config.epochs && !reached(config, &progress) {
        let epoch = progress.epochs_done;
        let started = Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ (epoch as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut order: Vec<usize> = (0..samples.inputs.len()).collect();
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct, mut seen) = (0.0, 0usize, 0usize);
        for (step, indices) in order.chunks(batch).take(steps_per_epoch).enumerate() {
            let turn: Vec<bool> = indices.iter().map(|_| config.augment_half_turn && rng.random_bool(0.5)).collect();
            let (input, targets) = batch_tensor(&samples, indices, &turn, &device);
            let logits = net.forward(input);
            let loss = loss_fn.forward(logits.clone(), targets);
            let loss_value = f64::from(loss.clone().into_scalar::<f32>());
            let predicted = logits.argmax(1).into_data();
            correct += predicted.iter::<i64>().zip(indices).filter(|&(p, &i)| p as usize == samples.classes[i]).count();
            seen += indices.len();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optimizer.step(config.learning_rate, net, grads);
            loss_sum += loss_value * indices.len() as f64;
            progress.steps += 1;
            observer(TrainEvent::Step { epoch, step, steps_per_epoch, loss: loss_value });
            if reached(config, &progress) {
                progress.stopped_at_max_steps = true;
                break;
            }
        }
        progress.epochs_done += 1;
        let summary = EpochSummary {
            epoch,
            mean_loss: loss_sum / seen.max(1) as f64,
            train_accuracy: correct as f64 / seen.max(1) as f64,
            seconds: started.elapsed().as_secs_f64(),
        };
        progress.history.push(summary.clone());
        save_checkpoint(files, &net, &optimizer)?;
        save_model(files, &net.valid(), &meta_for(&progress))?;
        observer(TrainEvent::Epoch(summary));
    }
    Ok(TrainReport { progress, split, train_samples: samples.inputs.len(), presses_read, resumed_from_epoch })
}

fn reached(config: &TrainConfig, progress: &TrainProgress) -> bool {
    config.max_steps.is_some_and(|m| progress.steps >= m)
}

/// The optimiser of a config (exposed for benchmarks).
pub fn optimizer(config: &TrainConfig) -> ModuleOptimizer {
    AdamConfig::new().with_weight_decay(Some(WeightDecayConfig::new(config.weight_decay as f32))).init()
}

/// One optimiser step on a batch, returning the loss (exposed for benchmarks).
pub fn train_step(
    net: ClassifierNet,
    optimizer: &mut ModuleOptimizer,
    input: Tensor<4>,
    targets: Tensor<1, Int>,
    learning_rate: f64,
) -> (ClassifierNet, f32) {
    let loss =
        CrossEntropyLossConfig::new().with_logits(true).init(&input.device()).forward(net.forward(input), targets);
    let value = loss.clone().into_scalar::<f32>();
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    (optimizer.step(learning_rate, net, grads), value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balanced_class_weights() {
        let w = class_weights(&[0, 0, 0, 1], 3);
        assert!((w[0] - 4.0 / 6.0).abs() < 1e-6 && (w[1] - 2.0).abs() < 1e-6 && w[2] == 1.0);
    }
}
