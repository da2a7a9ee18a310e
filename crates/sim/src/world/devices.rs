//! The simulated cell behind pinch-core's device traits, so that the pipeline drives the
//! simulation and the hardware through the same interfaces.
//!
//! All devices share one [`SimWorld`] behind a mutex. Simulated time advances where a real
//! device would take time: [`Arm::move_flange_to`] steps the world until the flange is there,
//! and each tactile or depth capture first steps the world by one frame period (the sensor
//! waits for its next frame). Joint targets take effect as the world steps.

use super::SimWorld;
use crate::tactile::RenderOptions;
use pinch_core::{
    Arm, Clock, DepthCamera, DepthFrame, DeviceError, Gripper, GripperJoints, GroundTruth, JointState, MoveEnd, Pose,
    TactileFrame, TactileSensor,
};
use std::sync::{Arc, Mutex, MutexGuard};

/// The shared world and the devices on it.
#[derive(Clone)]
pub struct SimCell {
    world: Arc<Mutex<SimWorld>>,
}

impl SimCell {
    pub fn new(world: SimWorld) -> Self {
        Self { world: Arc::new(Mutex::new(world)) }
    }

    /// Locks the world (for inspection, e.g. ground truth in tests).
    pub fn world(&self) -> MutexGuard<'_, SimWorld> {
        self.world.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn arm(&self) -> SimArm {
        SimArm { cell: self.clone(), timeout_s: 30.0 }
    }

    pub fn gripper(&self) -> SimGripper {
        SimGripper { cell: self.clone() }
    }

    /// Side 0 is the right fingertip, 1 the left.
    pub fn tactile(&self, side: usize) -> SimTactileSensor {
        SimTactileSensor {
            cell: self.clone(),
            side: side.min(1),
            frame_period_s: 1.0 / 30.0,
            options: RenderOptions::default(),
        }
    }

    pub fn depth_camera(&self) -> SimDepthCamera {
        SimDepthCamera { cell: self.clone(), frame_period_s: 1.0 / 30.0 }
    }

    pub fn clock(&self) -> SimClock {
        SimClock { cell: self.clone(), quiescent_speed_m_s: 5e-3, quiescent_hold_s: 0.1 }
    }

    pub fn ground_truth(&self) -> SimGroundTruth {
        SimGroundTruth { cell: self.clone() }
    }

    /// Every device of the cell, with the simulator's ground truth, as the sorting machine
    /// drives them ([`pinch_core::Cell`]; side 0 is the right sensor).
    pub fn pipeline_cell(&self) -> pinch_core::Cell {
        pinch_core::Cell {
            arm: Box::new(self.arm()),
            gripper: Box::new(self.gripper()),
            camera: Box::new(self.depth_camera()),
            right_sensor: Box::new(self.tactile(0)),
            left_sensor: Box::new(self.tactile(1)),
            clock: Box::new(self.clock()),
            ground_truth: Some(Box::new(self.ground_truth())),
        }
    }
}

pub struct SimArm {
    cell: SimCell,
    /// A move that takes longer than this fails with a timeout, seconds.
    pub timeout_s: f64,
}

impl Arm for SimArm {
    fn flange_pose(&mut self) -> Result<Pose, DeviceError> {
        Ok(self.cell.world().gripper().flange())
    }

    fn move_flange_to(&mut self, target: &Pose) -> Result<(), DeviceError> {
        check_finite(target)?;
        if self.cell.world().move_flange_to(target, self.timeout_s) {
            Ok(())
        } else {
            Err(DeviceError::Timeout {
                device: "sim arm".into(),
                detail: format!("flange not at its target after {} s", self.timeout_s),
            })
        }
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        self.cell.world().gripper_mut().hold();
        Ok(())
    }

    /// Stops when the gels push on the pile with `stop_force_n` in total.
    fn move_flange_until_contact(&mut self, target: &Pose, stop_force_n: f64) -> Result<MoveEnd, DeviceError> {
        check_finite(target)?;
        self.cell.world().move_flange_until_contact(target, stop_force_n, self.timeout_s).ok_or_else(|| {
            DeviceError::Timeout {
                device: "sim arm".into(),
                detail: format!("neither at the target nor in contact after {} s", self.timeout_s),
            }
        })
    }
}

fn check_finite(target: &Pose) -> Result<(), DeviceError> {
    let finite = target.translation.vector.iter().chain(target.rotation.coords.iter()).all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(DeviceError::InvalidCommand {
            device: "sim arm".into(),
            detail: format!("non-finite flange target {target:?}"),
        })
    }
}

pub struct SimGripper {
    cell: SimCell,
}

impl Gripper for SimGripper {
    fn joint_state(&mut self) -> Result<JointState, DeviceError> {
        Ok(JointState::from_positions(self.cell.world().gripper().joints().to_vec()))
    }

    fn set_joint_targets(&mut self, targets_rad: &GripperJoints) -> Result<(), DeviceError> {
        if let Some(v) = targets_rad.iter().find(|v| !v.is_finite()) {
            return Err(DeviceError::InvalidCommand {
                device: "sim gripper".into(),
                detail: format!("non-finite joint target {v}"),
            });
        }
        self.cell.world().set_joint_targets(targets_rad);
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), DeviceError> {
        let mut world = self.cell.world();
        let q = world.gripper().joints();
        world.set_joint_targets(&q);
        Ok(())
    }
}

pub struct SimTactileSensor {
    cell: SimCell,
    side: usize,
    pub frame_period_s: f64,
    pub options: RenderOptions,
}

impl TactileSensor for SimTactileSensor {
    fn capture(&mut self) -> Result<TactileFrame, DeviceError> {
        let mut world = self.cell.world();
        world.run_for(self.frame_period_s);
        world.next_capture();
        let render = world.render_fingertip(self.side, &self.options).map_err(|e| DeviceError::Fault {
            device: format!("sim tactile {}", ["right", "left"][self.side]),
            detail: e.to_string(),
            source: None,
        })?;
        Ok(TactileFrame { rgb: render.rgb, depth: render.depth, stamp_s: world.time_s() })
    }
}

pub struct SimDepthCamera {
    cell: SimCell,
    pub frame_period_s: f64,
}

impl DepthCamera for SimDepthCamera {
    fn capture(&mut self) -> Result<DepthFrame, DeviceError> {
        let mut world = self.cell.world();
        world.run_for(self.frame_period_s);
        Ok(world.capture_depth())
    }
}

/// Simulated time: waiting steps the world (the fingers reach their targets, objects settle),
/// and once everything is at rest only the clock advances.
pub struct SimClock {
    cell: SimCell,
    pub quiescent_speed_m_s: f64,
    pub quiescent_hold_s: f64,
}

impl Clock for SimClock {
    fn now_s(&mut self) -> f64 {
        self.cell.world().time_s()
    }

    fn wait(&mut self, seconds: f64) -> Result<(), DeviceError> {
        if !seconds.is_finite() || seconds < 0.0 {
            return Err(DeviceError::InvalidCommand {
                device: "sim clock".into(),
                detail: format!("wait of {seconds} s"),
            });
        }
        let mut world = self.cell.world();
        world.wait_quiescent(seconds, self.quiescent_speed_m_s, self.quiescent_hold_s);
        Ok(())
    }
}

/// The simulator's truth about what the fingertips hold, for scoring.
pub struct SimGroundTruth {
    cell: SimCell,
}

impl GroundTruth for SimGroundTruth {
    fn held_labels(&mut self) -> Vec<u8> {
        let world = self.cell.world();
        world.objects_between_fingertips().into_iter().map(|i| world.objects()[i].label).collect()
    }
}
