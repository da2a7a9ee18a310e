//! Training, evaluation and inference end to end on a tiny generated dataset (3 classes × 2
//! presses × 2 frames), and every kind of bad input the issue names.

use pinch_classify::checkpoint::{ModelMeta, load_model, read_meta};
use pinch_classify::data::{Dataset, Split};
use pinch_classify::eval::{EvalOptions, EvalSet, evaluate};
use pinch_classify::train::{TrainEvent, TrainReport, train};
use pinch_classify::{Classifier, ModelFiles, TrainConfig};
use pinch_core::dataset::DatasetLayout;
use pinch_sim::dataset::{DatasetSpec, generate};
use pinch_tactile::sensor::{Calibration, read_depth_png_um, read_rgb_png};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const LABELS: [u8; 3] = [10, 16, 20];

fn tiny_config() -> TrainConfig {
    TrainConfig {
        name: "tiny".into(),
        output_px: 32,
        epochs: 16,
        batch_size: 12,
        learning_rate: 1e-3,
        frames_per_press: None,
        augment_half_turn: false,
        ..TrainConfig::cpu()
    }
}

/// The generated dataset, shared by the tests of this file.
fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let spec = DatasetSpec {
            presses_per_class: 2,
            frames_per_press: 2,
            seed: 7,
            labels: LABELS.to_vec(),
            ..DatasetSpec::default()
        };
        generate(dir.path(), &Calibration::densetact_default(), &spec, |_, _| {}).unwrap();
        dir
    })
    .path()
}

struct Trained {
    _dir: tempfile::TempDir,
    files: ModelFiles,
    report: TrainReport,
    losses: Vec<f64>,
}

/// One model trained with the tiny config, shared by the tests of this file.
fn trained() -> &'static Trained {
    static MODEL: OnceLock<Trained> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let files = ModelFiles::new(dir.path().join("tiny.safetensors"));
        let mut losses = vec![];
        let report = train(dataset(), &files, &tiny_config(), false, |e| {
            if let TrainEvent::Epoch(s) = e {
                losses.push(s.mean_loss);
            }
        })
        .unwrap();
        Trained { _dir: dir, files, report, losses }
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

fn copy_model(files: &ModelFiles, dir: &Path) -> ModelFiles {
    let copy = ModelFiles::new(dir.join("tiny.safetensors"));
    for (a, b) in
        [(files.weights.clone(), copy.weights.clone()), (files.meta(), copy.meta()), (files.split(), copy.split())]
    {
        std::fs::copy(a, b).unwrap();
    }
    copy
}

#[test]
fn training_lowers_the_loss_and_beats_chance() {
    let t = trained();
    assert_eq!(t.losses.len(), 16);
    let (first, last) = (t.losses[0], *t.losses.last().unwrap());
    assert!(last < 0.7 * first, "loss should fall: {:?}", t.losses);
    let final_epoch = t.report.progress.history.last().unwrap();
    assert!(final_epoch.train_accuracy > 1.0 / 3.0 + 0.2, "training accuracy {}", final_epoch.train_accuracy);
    // The held-out presses (one per class) score above chance too.
    let report = evaluate(&t.files, dataset(), EvalOptions::default(), |_, _| {}).unwrap();
    assert_eq!(report.set, EvalSet::HeldOut);
    assert_eq!((report.presses, report.samples), (3, 3 * 2 * 2));
    eprintln!(
        "held-out accuracy {} ({:?}), losses {:?}",
        report.accuracy,
        report.confusion.restricted(&LABELS),
        t.losses
    );
    assert!(
        report.accuracy > 1.0 / 3.0,
        "held-out accuracy {} ({:?}) history {:?}",
        report.accuracy,
        report.confusion.restricted(&LABELS),
        t.report.progress.history
    );
    assert_eq!(report.daily_objects.samples, 12);
    assert_eq!(report.screws.samples, 0);
    // The sidecar describes the model, and the weights load back.
    let meta = read_meta(&t.files).unwrap();
    assert_eq!((meta.net.num_classes, meta.input_shape), (22, [5, 32, 32]));
    let (_, loaded) = load_model(&t.files, &burn::prelude::Device::flex()).unwrap();
    assert_eq!(loaded, meta);
}

#[test]
fn training_never_reads_frames_of_held_out_presses() {
    let t = trained();
    assert!(t.report.presses_read.is_disjoint(&t.report.split.heldout));
    assert_eq!((t.report.split.train.len(), t.report.split.heldout.len()), (3, 3));
    // With every held-out frame deleted, training still runs: it never opens them.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(dataset(), &data);
    let layout = DatasetLayout::new(&data);
    let opened = Dataset::open(&data).unwrap();
    let split = Split::by_press(&opened, tiny_config().holdout_fraction, tiny_config().seed).unwrap();
    assert_eq!(split, t.report.split, "the split is a function of the dataset and the seed");
    for id in &split.heldout {
        for entry in std::fs::read_dir(layout.press_dir(id)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "png") {
                std::fs::remove_file(path).unwrap();
            }
        }
    }
    let files = ModelFiles::new(dir.path().join("m.safetensors"));
    let config = TrainConfig { epochs: 1, max_steps: Some(1), ..tiny_config() };
    let report = train(&data, &files, &config, false, |_| {}).unwrap();
    assert_eq!(report.split, split);
    // Evaluation does read them, and says which file is missing.
    let err = evaluate(&files, &data, EvalOptions::default(), |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("presses/l") && err.contains(".png"), "{err}");
}

#[test]
fn fine_tuning_starts_from_the_given_model() {
    let t = trained();
    let dir = tempfile::tempdir().unwrap();
    let files = ModelFiles::new(dir.path().join("tuned.safetensors"));
    // A learning rate too small to move the weights: the first epoch scores the initial model.
    let config =
        TrainConfig { epochs: 1, learning_rate: 1e-9, init_model: Some(t.files.weights.clone()), ..tiny_config() };
    let report = train(dataset(), &files, &config, false, |_| {}).unwrap();
    let tuned_first = report.progress.history[0].mean_loss;
    let (fresh_first, trained_last) = (t.losses[0], *t.losses.last().unwrap());
    assert!(
        tuned_first < 0.5 * (fresh_first + trained_last),
        "{tuned_first} vs fresh {fresh_first}, trained {trained_last}"
    );
    assert_eq!(read_meta(&files).unwrap().stats, read_meta(&t.files).unwrap().stats);
    // A crop over more of the sensor image keeps the input's shape: the fine-tune starts from
    // the model and records the new crop.
    let wider = TrainConfig { crop_px: 1.6 * config.crop_px, ..config.clone() };
    let rescaled = ModelFiles::new(dir.path().join("wider.safetensors"));
    train(dataset(), &rescaled, &wider, false, |_| {}).unwrap();
    assert_eq!(read_meta(&rescaled).unwrap().crop, wider.crop());
    // Another input size too, since the trunk ends in a global average pool: the crop at the
    // model's scale over a field of view half as wide again. The tiny model has not seen the
    // wider margins, so its loss there lies between its own and a fresh network's (measured:
    // 1.74 against 3.05 fresh).
    let wider_field = TrainConfig { crop_px: 1.5 * config.crop_px, output_px: 48, ..config };
    let larger = ModelFiles::new(dir.path().join("larger.safetensors"));
    let report = train(dataset(), &larger, &wider_field, false, |_| {}).unwrap();
    assert_eq!(read_meta(&larger).unwrap().input_shape, [5, 48, 48]);
    let larger_first = report.progress.history[0].mean_loss;
    assert!(larger_first < 0.8 * fresh_first, "{larger_first} vs fresh {fresh_first}");
}

#[test]
fn resume_continues_from_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let files = ModelFiles::new(dir.path().join("r.safetensors"));
    let one = TrainConfig { epochs: 1, ..tiny_config() };
    let first = train(dataset(), &files, &one, false, |_| {}).unwrap();
    assert_eq!(first.progress.epochs_done, 1);
    // A fresh run over it is refused, and the model is left as it was.
    let weights = std::fs::read(&files.weights).unwrap();
    let err = train(dataset(), &files, &one, false, |_| {}).unwrap_err().to_string();
    assert!(err.contains("r.safetensors") && err.contains("already exists"), "{err}");
    assert_eq!(std::fs::read(&files.weights).unwrap(), weights);
    let two = TrainConfig { epochs: 2, ..tiny_config() };
    let second = train(dataset(), &files, &two, true, |_| {}).unwrap();
    assert_eq!(second.resumed_from_epoch, Some(1));
    assert_eq!(second.progress.epochs_done, 2);
    assert_eq!(second.progress.steps, 2 * first.progress.steps);
    assert_eq!(second.progress.history[0], first.progress.history[0]);
    // A different schedule is refused rather than mixed in.
    let other = TrainConfig { learning_rate: 1.0, epochs: 3, ..tiny_config() };
    let err = train(dataset(), &files, &other, true, |_| {}).unwrap_err().to_string();
    assert!(
        err.contains("r.json") && err.contains("same config") && err.contains("learning_rate 0.001 → 1.0"),
        "{err}"
    );
    // Resuming where nothing was saved names the missing sidecar.
    let none = ModelFiles::new(dir.path().join("none.safetensors"));
    let err = train(dataset(), &none, &two, true, |_| {}).unwrap_err().to_string();
    assert!(err.contains("none.json"), "{err}");
}

#[test]
fn classify_a_frame_and_the_pipeline_trait() {
    use pinch_pipeline::{ObjectClassifier, TactileView};
    let t = trained();
    let layout = DatasetLayout::new(dataset());
    let id = t.report.split.heldout.iter().next().unwrap();
    let rgb = read_rgb_png(&layout.rgb(id, "right", 1)).unwrap();
    let depth = read_depth_png_um(&layout.depth(id, "right", 1)).unwrap();
    let mut classifier = Classifier::load(&t.files, None).unwrap();
    let predictions = classifier.classify_frame(&rgb, &depth, Path::new("frame")).unwrap();
    assert!(!predictions.is_empty() && predictions.len() <= 4);
    for p in &predictions {
        assert!((p.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert!(p.confidence > 0.0 && p.confidence <= 1.0 && (1..=22).contains(&p.label));
    }
    let frame = pinch_core::TactileFrame { rgb, depth, stamp_s: 0.0 };
    let calib = Calibration::densetact_default();
    let perceiver = pinch_tactile::Perceiver::new(&calib, Default::default()).unwrap();
    let perception = perceiver.perceive_depth(&frame.depth).unwrap();
    let view = TactileView { frame: &frame, perception: &perception };
    let prediction = classifier.classify(&[view]).unwrap();
    assert_eq!(prediction.label, predictions[0].label, "the same crop, the same class");
    assert!(classifier.classify(&[]).is_err());
}

#[test]
fn a_crop_and_its_half_turn_score_alike_when_averaged() {
    let t = trained();
    let data = Dataset::open(dataset()).unwrap();
    let mut classifier = Classifier::load(&t.files, None).unwrap();
    assert!(!classifier.averages_half_turns(), "the default follows augment_half_turn, off in this training");
    let frame = &data.frames(&t.report.split.heldout, 1)[0];
    let crop = data.load(frame, &classifier.meta().crop).unwrap();
    let pair = vec![crop.clone(), pinch_classify::half_turn(&crop)];
    classifier.set_average_half_turns(false);
    let single = classifier.probabilities(pair.clone());
    assert_ne!(single[0], single[1], "an asymmetric crop scores differently upright and turned");
    classifier.set_average_half_turns(true);
    let averaged = classifier.probabilities(pair);
    for k in 0..single[0].len() {
        let mean = 0.5 * (single[0][k] + single[1][k]);
        assert!((averaged[0][k] - mean).abs() < 1e-5 && (averaged[1][k] - mean).abs() < 1e-5, "class {k}");
    }
}

fn edit_meta(files: &ModelFiles, edit: impl FnOnce(&mut ModelMeta)) {
    let mut meta: ModelMeta = serde_json::from_str(&std::fs::read_to_string(files.meta()).unwrap()).unwrap();
    edit(&mut meta);
    std::fs::write(files.meta(), serde_json::to_string(&meta).unwrap()).unwrap();
}

fn load_error(files: &ModelFiles) -> String {
    match Classifier::load(files, None) {
        Ok(_) => panic!("{} loaded", files.weights.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_model_files_are_refused_with_the_file_named() {
    let t = trained();
    let dir = tempfile::tempdir().unwrap();
    // Wrong class count: the sidecar says 21, the weights have 22.
    let files = copy_model(&t.files, dir.path());
    edit_meta(&files, |m| {
        m.net.num_classes = 21;
        m.class_labels.pop();
    });
    let err = load_error(&files);
    assert!(err.contains("tiny.safetensors") && err.contains("21 classes"), "{err}");
    // Wrong input shape: 3 channels, or a shape that contradicts the crop.
    let files = copy_model(&t.files, dir.path());
    edit_meta(&files, |m| m.input_shape = [3, 32, 32]);
    let err = load_error(&files);
    assert!(err.contains("tiny.json") && err.contains("channels"), "{err}");
    let files = copy_model(&t.files, dir.path());
    edit_meta(&files, |m| m.input_shape = [5, 64, 64]);
    let err = load_error(&files);
    assert!(err.contains("tiny.json") && err.contains("input shape"), "{err}");
    // A half-written weights file (as a kill during a non-atomic write would leave).
    let files = copy_model(&t.files, dir.path());
    let bytes = std::fs::read(&files.weights).unwrap();
    std::fs::write(&files.weights, &bytes[..bytes.len() / 2]).unwrap();
    let err = load_error(&files);
    assert!(err.contains("tiny.safetensors") && err.contains("interrupted"), "{err}");
    // The same length but other content (weights of another save).
    let mut other = bytes.clone();
    let last = other.len() - 1;
    other[last] ^= 0xff;
    std::fs::write(&files.weights, &other).unwrap();
    assert!(load_error(&files).contains("different saves"));
    // A sidecar cut short, or missing.
    let files = copy_model(&t.files, dir.path());
    let text = std::fs::read_to_string(files.meta()).unwrap();
    std::fs::write(files.meta(), &text[..text.len() / 2]).unwrap();
    let err = load_error(&files);
    assert!(err.contains("tiny.json") && err.contains("not a pinch model sidecar"), "{err}");
    std::fs::remove_file(files.meta()).unwrap();
    assert!(load_error(&files).contains("tiny.json"));
}

fn train_error(data: &Path) -> String {
    let dir = tempfile::tempdir().unwrap();
    let files = ModelFiles::new(dir.path().join("m.safetensors"));
    let config = TrainConfig { epochs: 1, max_steps: Some(1), ..tiny_config() };
    train(data, &files, &config, false, |_| {}).unwrap_err().to_string()
}

fn fresh_copy(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    copy_dir(dataset(), &data);
    data
}

#[test]
fn bad_datasets_are_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let t = trained();
    let train_press = t.report.split.train.iter().next().unwrap().clone();
    // A missing image.
    let data = fresh_copy(&dir.path().join("missing"));
    let missing = DatasetLayout::new(&data).rgb(&train_press, "left", 1);
    std::fs::remove_file(&missing).unwrap();
    let err = train_error(&data);
    assert!(err.contains(&missing.display().to_string()), "{err}");
    // A corrupt image.
    let data = fresh_copy(&dir.path().join("corrupt"));
    let corrupt = DatasetLayout::new(&data).depth(&train_press, "right", 0);
    std::fs::write(&corrupt, b"not a png").unwrap();
    let err = train_error(&data);
    assert!(err.contains(&corrupt.display().to_string()), "{err}");
    // A manifest that names a press that is not there.
    let data = fresh_copy(&dir.path().join("ghost"));
    let layout = DatasetLayout::new(&data);
    let mut manifest = layout.read_manifest().unwrap();
    manifest.presses.push(pinch_core::dataset::PressEntry { id: "ghost_0001".into(), label: 10, frames: 2 });
    layout.write_manifest(&manifest).unwrap();
    let err = train_error(&data);
    assert!(err.contains("ghost_0001") && err.contains("missing"), "{err}");
    // A class with a single press cannot be split; an empty manifest has no classes at all.
    let data = fresh_copy(&dir.path().join("single"));
    let layout = DatasetLayout::new(&data);
    let mut manifest = layout.read_manifest().unwrap();
    let drop = manifest.presses.iter().position(|p| p.label == 20).unwrap();
    manifest.presses.remove(drop);
    layout.write_manifest(&manifest).unwrap();
    let err = train_error(&data);
    assert!(err.contains("manifest.json") && err.contains("class 20 has 1 press"), "{err}");
    manifest.presses.clear();
    layout.write_manifest(&manifest).unwrap();
    let err = train_error(&data);
    assert!(err.contains("manifest.json") && err.contains("no presses"), "{err}");
    // No dataset at all.
    let err = train_error(&dir.path().join("nowhere"));
    assert!(err.contains("nowhere/manifest.json"), "{err}");
}

#[test]
fn an_f16_export_is_half_the_size_and_predicts_as_the_f32_model() {
    let t = trained();
    let dir = tempfile::tempdir().unwrap();
    let half = ModelFiles::new(dir.path().join("half.safetensors"));
    let meta = pinch_classify::export_model(&t.files, &half, pinch_classify::StoredPrecision::F16).unwrap();
    let full_bytes = std::fs::metadata(&t.files.weights).unwrap().len();
    assert!(meta.weights_bytes < full_bytes * 6 / 10, "{} vs {full_bytes} bytes", meta.weights_bytes);
    assert!(half.split().exists(), "the split travels with the copy");
    let again = pinch_classify::export_model(&t.files, &half, pinch_classify::StoredPrecision::F16).unwrap_err();
    assert!(again.to_string().contains("half.safetensors") && again.to_string().contains("already exists"), "{again}");
    let onto_itself = pinch_classify::export_model(&half, &half, pinch_classify::StoredPrecision::F32).unwrap_err();
    assert!(onto_itself.to_string().contains("already exists"), "{onto_itself}");
    let layout = DatasetLayout::new(dataset());
    let id = t.report.split.heldout.iter().next().unwrap();
    let rgb = read_rgb_png(&layout.rgb(id, "right", 1)).unwrap();
    let depth = read_depth_png_um(&layout.depth(id, "right", 1)).unwrap();
    let predict = |files: &ModelFiles| {
        Classifier::load(files, None).unwrap().classify_frame(&rgb, &depth, Path::new("frame")).unwrap()
    };
    for (a, b) in predict(&t.files).iter().zip(predict(&half).iter()) {
        assert_eq!(a.label, b.label);
        let largest = a.probabilities.iter().zip(&b.probabilities).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(largest < 0.02, "f16 storage moves a probability by {largest}");
    }
}
