//! Inference: a loaded model that classifies a frame's clusters, and the pipeline's
//! [`ObjectClassifier`] over it. Softmax is applied here, at inference only.

use crate::checkpoint::ModelMeta;
use crate::checkpoint::{ModelError, ModelFiles, load_model};
use crate::data::{DataError, crop_frame};
use crate::eval::argmax;
use crate::model::{ClassifierNet, probabilities};
use crate::{CHANNELS, ChannelStats, ClusterInput, crop_centre, crop_cluster, half_turn};
use burn::prelude::*;
use pinch_core::{RadialDepth, RgbImage};
use pinch_pipeline::{ClassifierError, ObjectClassifier, Prediction, TactileView};
use pinch_tactile::sensor::{Calibration, deformation};
use pinch_tactile::{Perceiver, PerceptionConfig};
use std::path::Path;

/// The class of one detected object (one cluster), largest cluster first.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ObjectPrediction {
    /// The perception cluster (1 = largest), 0 when perception found none.
    pub cluster: u8,
    pub label: u8,
    pub confidence: f32,
    /// Softmax probability of every class, in the model's class order.
    pub probabilities: Vec<f32>,
}

/// How deep, metres, the shipped model (`models/classifier.safetensors`) saw grasped objects
/// pressed into the gel: its last stages were fine-tuned on in-hand views held at this
/// deformation (models/README.md, "Stages 3 and 4"), so a cell that classifies with it holds
/// the object this deep (`InHandConfig::target_deformation_m`); deeper views it names worse.
pub const SHIPPED_MODEL_HOLD_DEFORMATION_M: f64 = 0.008;

/// A model ready to classify, on the flex CPU device.
pub struct Classifier {
    net: ClassifierNet,
    meta: ModelMeta,
    device: Device,
    perceiver: Perceiver,
    reference: RadialDepth,
    centre_px: [f64; 2],
    average_half_turns: bool,
}

impl Classifier {
    /// Loads a model; `calib` is the sensor calibration (default: the DenseTact 2.0 one).
    pub fn load(files: &ModelFiles, calib: Option<&Calibration>) -> Result<Self, ModelError> {
        let device = Device::flex();
        let (net, meta) = load_model(files, &device)?;
        let calib = calib.cloned().unwrap_or_else(Calibration::densetact_default);
        let perceiver = Perceiver::new(&calib, PerceptionConfig::default())
            .map_err(|e| ModelError::Invalid { path: files.weights.clone(), detail: format!("perception: {e}") })?;
        let average_half_turns = meta.config.augment_half_turn;
        Ok(Self {
            net: net.valid(),
            meta,
            device,
            perceiver,
            reference: calib.reference_depth(),
            centre_px: calib.center_px(),
            average_half_turns,
        })
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    pub fn stats(&self) -> &ChannelStats {
        &self.meta.stats
    }

    /// Whether a crop is scored as the mean of its and its half turn's probabilities; on by
    /// default for a model trained with random half turns (`augment_half_turn`, both shipped
    /// stages), off otherwise. A cluster's PCA axis has no sign, so the crop comes either way
    /// round; the mean gives both the same answer, for twice the network's work.
    pub fn set_average_half_turns(&mut self, on: bool) {
        self.average_half_turns = on;
    }

    pub fn averages_half_turns(&self) -> bool {
        self.average_half_turns
    }

    /// Class probabilities of un-normalised crops (each `CHANNELS × side × side`), each the
    /// mean with its half turn's when [`Self::averages_half_turns`].
    pub fn probabilities(&mut self, mut crops: Vec<Vec<f32>>) -> Vec<Vec<f32>> {
        if crops.is_empty() {
            return vec![];
        }
        crops.iter_mut().for_each(|c| self.meta.stats.apply(c));
        if !self.average_half_turns {
            return self.forward(&crops);
        }
        let turned: Vec<Vec<f32>> = crops.iter().map(|c| half_turn(c)).collect();
        crops.extend(turned);
        let p = self.forward(&crops);
        let (upright, turned) = p.split_at(p.len() / 2);
        upright.iter().zip(turned).map(|(a, b)| mean(&[a, b])).collect()
    }

    /// Softmax of the network on normalised crops.
    fn forward(&self, crops: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let side = self.meta.crop.output_px;
        let data: Vec<f32> = crops.concat();
        let input = Tensor::<4>::from_data(TensorData::new(data, [crops.len(), CHANNELS, side, side]), &self.device);
        let p = probabilities(self.net.forward(input)).into_data();
        let values: Vec<f32> = p.iter::<f32>().collect();
        values.chunks(self.meta.net.num_classes).map(<[f32]>::to_vec).collect()
    }

    fn predictions(&mut self, crops: Vec<Vec<f32>>, clusters: Vec<u8>) -> Vec<ObjectPrediction> {
        let probabilities = self.probabilities(crops);
        clusters
            .into_iter()
            .zip(probabilities)
            .map(|(cluster, p)| {
                let best = argmax(&p);
                ObjectPrediction { cluster, label: self.meta.label(best), confidence: p[best], probabilities: p }
            })
            .collect()
    }

    /// Classifies every cluster perception finds in one frame (up to its `max_clusters`, the
    /// paper's four), or the frame's centre when it finds none. `origin` names the frame in errors.
    pub fn classify_frame(
        &mut self,
        rgb: &RgbImage,
        depth: &RadialDepth,
        origin: &Path,
    ) -> Result<Vec<ObjectPrediction>, DataError> {
        let (clusters, crops) =
            crop_frame(&self.perceiver, &self.reference, self.centre_px, rgb, depth, &self.meta.crop, origin)?
                .into_iter()
                .unzip();
        Ok(self.predictions(crops, clusters))
    }

    /// The crop of a view's largest cluster (or its centre), from the view's own perception.
    fn view_crop(&self, view: &TactileView<'_>) -> Result<Vec<f32>, ClassifierError> {
        let labels = self.perceiver.label_image(&view.frame.depth, view.perception)?;
        let deformation_m = deformation(&view.frame.depth, &self.reference)?;
        let input = ClusterInput { rgb: &view.frame.rgb, deformation_m: &deformation_m, labels: &labels };
        let crop = match view.perception.clusters.iter().find(|c| c.image.is_some()) {
            Some(cluster) => crop_cluster(&input, cluster, &self.meta.crop)?,
            None => crop_centre(&input, self.centre_px, &self.meta.crop)?,
        };
        Ok(crop)
    }
}

/// The element-wise mean of equally long rows of class probabilities (at least one).
fn mean(rows: &[&[f32]]) -> Vec<f32> {
    let mut mean = vec![0f32; rows[0].len()];
    for row in rows {
        mean.iter_mut().zip(*row).for_each(|(m, v)| *m += v / rows.len() as f32);
    }
    mean
}

impl ObjectClassifier for Classifier {
    /// The mean of the views' class probabilities, each from its largest cluster.
    fn classify(&mut self, views: &[TactileView<'_>]) -> Result<Prediction, ClassifierError> {
        if views.is_empty() {
            return Err("no tactile view to classify".into());
        }
        let crops = views.iter().map(|v| self.view_crop(v)).collect::<Result<Vec<_>, _>>()?;
        let probabilities = self.probabilities(crops);
        let mean = mean(&probabilities.iter().map(Vec::as_slice).collect::<Vec<_>>());
        let best = argmax(&mean);
        Ok(Prediction {
            label: self.meta.label(best),
            confidence: mean[best],
            probabilities: self.meta.by_label(&mean),
        })
    }
}
