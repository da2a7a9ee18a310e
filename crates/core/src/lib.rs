//! # pinch-core
//!
//! The vocabulary every other pinch crate speaks, and nothing else: SI data types on nalgebra,
//! the frames of the cell, sensor images and point clouds, joint states, and the small device
//! traits that the simulated (`pinch-sim`) and real (`pinch-hw`) backends implement.
//!
//! Conventions (DESIGN.md, "Units and frames"; REP 103): metres, radians, seconds and newtons in
//! every type; a field that carries another unit says so in its name.
//!
//! | frame | meaning |
//! |---|---|
//! | `W` | world, z up, table top at z = 0 |
//! | `F` | Franka flange |
//! | `G` | gripper base (URDF root), z along the approach, y from the right finger to the left |
//! | `T_R`, `T_L` | fingertip frames at the hemisphere centres, +z out of the gel |

pub mod cloud;
pub mod dataset;
pub mod device;
pub mod fs;
pub mod image;
pub mod joint;
pub mod params;

pub use cloud::PointCloud;
pub use device::{
    Arm, Cell, Clock, DepthCamera, DepthFrame, DeviceError, Gripper, GroundTruth, MoveEnd, PinholeIntrinsics,
    TactileFrame, TactileSensor,
};
pub use image::{ImageError, RadialDepth, RgbImage};
pub use joint::{GRIPPER_JOINT_COUNT, GripperJoints, JointState};

/// Re-exported so that users of the core types need not depend on nalgebra's version themselves.
pub use nalgebra;

/// A rigid transform in SI units (metres), e.g. `T_G_TR`: the right fingertip frame in `G`.
pub type Pose = nalgebra::Isometry3<f64>;
