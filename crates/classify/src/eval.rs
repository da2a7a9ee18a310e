//! Evaluation (paper §IV-A, Figs. 7 and 8): accuracy overall, per class, for screws (1–9, 21,
//! 22) and for daily objects (10–20), and the confusion matrix (rows: true label, columns:
//! predicted label).
//!
//! On the dataset a model was trained on, only the held-out presses of its split count; on any
//! other dataset (e.g. one generated with an unseen seed) every press does.

use crate::checkpoint::{ModelError, ModelFiles};
use crate::classes::{DAILY_LABELS, SCREW_LABELS, label_name};
use crate::data::{DataError, Dataset, FrameRef, Split};
use crate::infer::Classifier;
use serde::Serialize;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum EvalError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("{path}: {detail}")]
    Invalid { path: String, detail: String },
}

/// Which presses an evaluation used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalSet {
    /// The held-out presses of the model's split (the dataset it was trained on).
    HeldOut,
    /// Every press (a dataset the model did not train on).
    AllPresses,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassAccuracy {
    pub label: u8,
    pub name: &'static str,
    pub samples: usize,
    pub correct: usize,
    pub accuracy: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupAccuracy {
    pub labels: Vec<u8>,
    pub samples: usize,
    pub correct: usize,
    pub accuracy: f64,
}

/// `counts[t][p]`: samples of true label `labels[t]` predicted as `labels[p]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfusionMatrix {
    pub labels: Vec<u8>,
    pub counts: Vec<Vec<usize>>,
}

impl ConfusionMatrix {
    fn new(labels: Vec<u8>) -> Self {
        let n = labels.len();
        Self { labels, counts: vec![vec![0; n]; n] }
    }

    fn add(&mut self, truth: u8, predicted: u8) {
        if let (Some(t), Some(p)) = (self.position(truth), self.position(predicted)) {
            self.counts[t][p] += 1;
        }
    }

    fn position(&self, label: u8) -> Option<usize> {
        self.labels.iter().position(|&l| l == label)
    }

    /// The sub-matrix of `labels` (Fig. 7: screws, Fig. 8: daily objects); predictions outside
    /// the group are dropped from it.
    pub fn restricted(&self, labels: &[u8]) -> Self {
        let mut sub = Self::new(labels.to_vec());
        for (t, &lt) in labels.iter().enumerate() {
            for (p, &lp) in labels.iter().enumerate() {
                if let (Some(i), Some(j)) = (self.position(lt), self.position(lp)) {
                    sub.counts[t][p] = self.counts[i][j];
                }
            }
        }
        sub
    }

    /// CSV: a header `true\predicted,<labels…>`, then one row per true label.
    pub fn to_csv(&self) -> String {
        let mut csv = String::from("true\\predicted");
        self.labels.iter().for_each(|l| write!(csv, ",{l}").expect("string write"));
        csv.push('\n');
        for (label, row) in self.labels.iter().zip(&self.counts) {
            write!(csv, "{label}").expect("string write");
            row.iter().for_each(|c| write!(csv, ",{c}").expect("string write"));
            csv.push('\n');
        }
        csv
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    pub model: String,
    pub dataset: String,
    pub set: EvalSet,
    /// Whether each crop was scored as the mean with its half turn.
    pub average_half_turns: bool,
    pub presses: usize,
    pub samples: usize,
    pub accuracy: f64,
    pub per_class: Vec<ClassAccuracy>,
    pub screws: GroupAccuracy,
    pub daily_objects: GroupAccuracy,
    pub confusion: ConfusionMatrix,
}

fn ratio(correct: usize, samples: usize) -> f64 {
    if samples == 0 { f64::NAN } else { correct as f64 / samples as f64 }
}

fn group(per_class: &[ClassAccuracy], labels: &[u8]) -> GroupAccuracy {
    let members: Vec<&ClassAccuracy> = per_class.iter().filter(|c| labels.contains(&c.label)).collect();
    let samples = members.iter().map(|c| c.samples).sum();
    let correct = members.iter().map(|c| c.correct).sum();
    GroupAccuracy { labels: labels.to_vec(), samples, correct, accuracy: ratio(correct, samples) }
}

/// The presses to evaluate on, and which set they are.
fn presses_to_evaluate(files: &ModelFiles, dataset: &Dataset) -> Result<(BTreeSet<String>, EvalSet), EvalError> {
    let all: BTreeSet<String> = dataset.presses.iter().map(|p| p.id.clone()).collect();
    if files.split().is_file() {
        let split = Split::read(&files.split())?;
        if split.dataset_fingerprint == dataset.fingerprint() {
            return Ok((split.heldout, EvalSet::HeldOut));
        }
    }
    Ok((all, EvalSet::AllPresses))
}

/// How [`evaluate`] scores a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalOptions {
    /// Use every n-th frame of each press.
    pub frame_stride: usize,
    /// Score each crop as the mean with its half turn ([`Classifier::set_average_half_turns`]);
    /// `None`: the model's default.
    pub average_half_turns: Option<bool>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self { frame_stride: 1, average_half_turns: None }
    }
}

/// Evaluates the model at `files` on `data_dir`. `progress(done, total)` is called as samples
/// are classified.
pub fn evaluate(
    files: &ModelFiles,
    data_dir: &Path,
    options: EvalOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<EvalReport, EvalError> {
    let mut classifier = Classifier::load(files, None)?;
    if let Some(on) = options.average_half_turns {
        classifier.set_average_half_turns(on);
    }
    let dataset = Dataset::open(data_dir)?;
    let (presses, set) = presses_to_evaluate(files, &dataset)?;
    let frames: Vec<FrameRef> = dataset.frames(&presses, options.frame_stride);
    let labels = classifier.meta().class_labels.clone();
    if let Some(f) = frames.iter().find(|f| !labels.contains(&f.label)) {
        return Err(EvalError::Invalid {
            path: dataset.layout.press_meta(&f.press).display().to_string(),
            detail: format!("label {} is not a class of the model (its classes: {labels:?})", f.label),
        });
    }
    let crop = classifier.meta().crop;
    let mut confusion = ConfusionMatrix::new(labels.clone());
    let mut done = 0;
    for chunk in frames.chunks(16) {
        let inputs: Result<Vec<Vec<f32>>, DataError> = {
            use rayon::prelude::*;
            chunk.par_iter().map(|f| dataset.load(f, &crop)).collect()
        };
        let probabilities = classifier.probabilities(inputs?);
        for (frame, p) in chunk.iter().zip(probabilities) {
            confusion.add(frame.label, classifier.meta().label(argmax(&p)));
        }
        done += chunk.len();
        progress(done, frames.len());
    }
    let per_class: Vec<ClassAccuracy> = labels
        .iter()
        .enumerate()
        .map(|(i, &label)| {
            let samples: usize = confusion.counts[i].iter().sum();
            let correct = confusion.counts[i][i];
            ClassAccuracy { label, name: label_name(label), samples, correct, accuracy: ratio(correct, samples) }
        })
        .filter(|c| c.samples > 0)
        .collect();
    let samples: usize = per_class.iter().map(|c| c.samples).sum();
    let correct: usize = per_class.iter().map(|c| c.correct).sum();
    Ok(EvalReport {
        model: files.weights.display().to_string(),
        dataset: data_dir.display().to_string(),
        set,
        average_half_turns: classifier.averages_half_turns(),
        presses: presses.len(),
        samples,
        accuracy: ratio(correct, samples),
        screws: group(&per_class, &SCREW_LABELS),
        daily_objects: group(&per_class, &DAILY_LABELS),
        per_class,
        confusion,
    })
}

/// Index of the largest value (0 for an empty slice).
pub fn argmax(values: &[f32]) -> usize {
    values.iter().enumerate().fold((0, f32::NEG_INFINITY), |best, (i, &v)| if v > best.1 { (i, v) } else { best }).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_rows_are_truth_and_groups_restrict() {
        let mut m = ConfusionMatrix::new(vec![1, 2, 10]);
        m.add(1, 1);
        m.add(1, 2);
        m.add(10, 10);
        m.add(10, 1);
        assert_eq!(m.counts, vec![vec![1, 1, 0], vec![0, 0, 0], vec![1, 0, 1]]);
        assert_eq!(m.to_csv(), "true\\predicted,1,2,10\n1,1,1,0\n2,0,0,0\n10,1,0,1\n");
        assert_eq!(m.restricted(&[1, 2]).counts, vec![vec![1, 1], vec![0, 0]]);
        assert_eq!(argmax(&[0.1, 0.7, 0.2]), 1);
    }
}
