//! # pinch-classify
//!
//! Classification of the held object from the tactile image (paper §III-E):
//!
//! - [`preprocess`]: per detected cluster, a crop centred on it and turned by its PCA angle,
//!   with RGB, deformation and the cluster's label mask stacked into 5 channels;
//! - [`model`]: the ResNet18-based network (burn, flex CPU backend; the device is chosen at
//!   run time);
//! - [`config`], [`data`], [`train`]: the `cpu` and `paper` schedules, the press-level split
//!   and the training loop with checkpoints;
//! - [`checkpoint`]: the model's files (safetensors weights and a JSON sidecar);
//! - [`eval`]: accuracy per class and per group, the confusion matrix;
//! - [`infer`]: a loaded [`Classifier`] that implements the pipeline's `ObjectClassifier`.

pub mod checkpoint;
pub mod classes;
pub mod config;
pub mod data;
pub mod eval;
pub mod infer;
pub mod model;
pub mod preprocess;
pub mod train;

pub use checkpoint::{ModelFiles, ModelMeta, StoredPrecision, export_model};
pub use classes::label_name;
pub use config::TrainConfig;
pub use infer::{Classifier, ObjectPrediction, SHIPPED_MODEL_HOLD_DEFORMATION_M};
pub use model::{ClassifierNet, NUM_CLASSES, NetConfig};
pub use preprocess::{
    CHANNELS, ChannelStats, ClusterInput, CropConfig, CropSampling, PreprocessError, crop_centre, crop_cluster,
    crop_clusters, half_turn,
};
