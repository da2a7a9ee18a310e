//! The device traits the pipeline drives, one small trait per device, after openrr's `arci`.
//!
//! Each trait is `Send`, takes `&mut self` (a device is a stateful connection), and returns
//! [`DeviceError`], which backends fill with their own typed cause as `source`.

use crate::{GripperJoints, JointState, Pose, RadialDepth, RgbImage};
use thiserror::Error;

type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why a device call failed.
#[derive(Debug, Error)]
pub enum DeviceError {
    /// The device did not answer in time.
    #[error("{device}: timed out: {detail}")]
    Timeout { device: String, detail: String },
    /// The device answered, but reported a fault (a hardware error bit, a protective stop).
    #[error("{device}: fault: {detail}")]
    Fault {
        device: String,
        detail: String,
        #[source]
        source: Option<Cause>,
    },
    /// The command was refused before anything was sent (outside limits, wrong length).
    #[error("{device}: invalid command: {detail}")]
    InvalidCommand { device: String, detail: String },
    /// The connection is gone, or the device is in its safe state after an earlier fault.
    #[error("{device}: unavailable: {detail}")]
    Unavailable {
        device: String,
        detail: String,
        #[source]
        source: Option<Cause>,
    },
}

/// The 8-DOF gripper: position-controlled joints.
pub trait Gripper: Send {
    /// Measured joint positions (right finger 1–4, left finger 1–4), radians.
    fn joint_state(&mut self) -> Result<JointState, DeviceError>;
    /// Command position targets, radians; returns once the command is sent, not when reached.
    fn set_joint_targets(&mut self, targets_rad: &GripperJoints) -> Result<(), DeviceError>;
    /// Enter the safe state (hold position or torque off, as the backend is configured).
    fn safe_stop(&mut self) -> Result<(), DeviceError>;
}

/// The arm carrying the gripper: Cartesian flange targets in `W`.
pub trait Arm: Send {
    /// The measured flange pose `T_W_F`.
    fn flange_pose(&mut self) -> Result<Pose, DeviceError>;
    /// Move the flange to `T_W_F` and return when it is there (or fail).
    fn move_flange_to(&mut self, target: &Pose) -> Result<(), DeviceError>;
    /// Stop and hold the current pose.
    fn hold(&mut self) -> Result<(), DeviceError>;
    /// Move towards `T_W_F`, stopping early once the tool pushes on something with
    /// `stop_force_n` (a contact reflex, as Franka's collision thresholds give). The default
    /// has no force sensing and makes the plain move.
    fn move_flange_until_contact(&mut self, target: &Pose, stop_force_n: f64) -> Result<MoveEnd, DeviceError> {
        let _ = stop_force_n;
        self.move_flange_to(target).map(|()| MoveEnd::Reached)
    }
}

/// How a guarded move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoveEnd {
    Reached,
    /// Stopped on contact before the target.
    Contact,
}

/// One frame of a DenseTact fingertip.
#[derive(Debug, Clone, PartialEq)]
pub struct TactileFrame {
    pub rgb: RgbImage,
    pub depth: RadialDepth,
    /// Capture time since the backend's epoch, seconds.
    pub stamp_s: f64,
}

/// A DenseTact 2.0 fingertip sensor.
pub trait TactileSensor: Send {
    fn capture(&mut self) -> Result<TactileFrame, DeviceError>;
}

/// Pinhole intrinsics, pixels; distortion-free (a RealSense D435 depth stream is rectified).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PinholeIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// One frame of the wrist depth camera: z-depth along the optical axis, metres, `NaN` where the
/// camera had no return (transparent bowl, shadows, out of range).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    pub intrinsics: PinholeIntrinsics,
    pub depth_m: Vec<f32>,
    /// The camera's optical frame in `W` when the frame was taken (x right, y down, z forward).
    pub pose_w_camera: Pose,
    pub stamp_s: f64,
}

/// The wrist depth camera.
pub trait DepthCamera: Send {
    fn capture(&mut self) -> Result<DepthFrame, DeviceError>;
}

/// What a simulator knows and a pipeline may only record, never act on: the scoring truth.
pub trait GroundTruth: Send {
    /// Labels of the objects between the fingertips right now.
    fn held_labels(&mut self) -> Vec<u8>;
}

/// The cell's clock: real time on hardware, simulated time in the simulator (where waiting
/// advances the physics).
pub trait Clock: Send {
    /// Seconds since the backend's epoch.
    fn now_s(&mut self) -> f64;
    /// Lets `seconds` pass with every device holding its last command.
    fn wait(&mut self, seconds: f64) -> Result<(), DeviceError>;
}

/// The devices of one sorting cell, as the sorting machine (`pinch-pipeline`) drives them: a
/// backend (the simulator's `SimCell::pipeline_cell`, or a real cell's drivers) fills it.
pub struct Cell {
    pub arm: Box<dyn Arm>,
    pub gripper: Box<dyn Gripper>,
    pub camera: Box<dyn DepthCamera>,
    pub right_sensor: Box<dyn TactileSensor>,
    pub left_sensor: Box<dyn TactileSensor>,
    pub clock: Box<dyn Clock>,
    /// Simulation only: scoring information.
    pub ground_truth: Option<Box<dyn GroundTruth>>,
}
