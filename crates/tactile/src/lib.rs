//! # pinch-tactile
//!
//! The DenseTact 2.0 fingertip as pinch sees it: the sensor model (calibration, pixel ↔
//! direction, radial depth ↔ point cloud, depth encodings) and the paper's perception step
//! (§III-B): deformation, DBSCAN, clusters, PCA and the contact estimate.

pub mod cloud_io;
pub mod cluster;
pub mod dbscan;
mod disjoint_sets;
pub mod pca;
pub mod perceive;
pub mod region;
pub mod saddle;
pub mod sensor;

pub use cluster::Cluster;
pub use perceive::{LabelImage, Perceiver, Perception, PerceptionConfig, PerceptionError, perceive, perceive_cloud};
pub use saddle::PieceJoin;
