//! The real 8-DOF gripper: `pinch_core::Gripper` over a Dynamixel bus of four 2XL430-W250-T
//! dual motors (eight IDs).
//!
//! One control cycle is one Sync Write of the eight Goal Positions and one Sync Read of the
//! eight Present Velocity + Present Position pairs (e-manual addresses 116 and 128–135).
//! Targets are checked against the configured joint limits before anything is sent. Torque is
//! only enabled when every joint reads inside its limits (with `limit_tolerance_rad` of slack).
//!
//! On any bus fault — timeout, CRC error, a status error, a hardware error bit, a lost port —
//! the gripper puts the motors in the configured [`SafeState`] (torque off, or hold the last
//! measured position) with one Sync Write, remembers the cause, and every later call fails with
//! [`GripperError::InSafeState`] carrying it, until [`HwGripper::recover`].

pub mod config;

pub use config::{ConfigError, GripperConfig, JOINT_NAMES, JointConfig, SafeState};

use crate::control_table::{self as ct, HardwareErrorBits, OperatingMode};
use crate::dynamixel::{DxlBus, DxlError, Reply};
use pinch_core::{DeviceError, GRIPPER_JOINT_COUNT, Gripper, GripperJoints, JointState};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a gripper call failed.
#[derive(Debug, Clone, Error)]
pub enum GripperError {
    #[error(transparent)]
    Bus(Arc<DxlError>),
    #[error(transparent)]
    Config(Arc<ConfigError>),
    #[error("{joint}: target {value_rad} rad is outside its limits [{min_rad}, {max_rad}] rad; nothing was sent")]
    OutsideLimits { joint: &'static str, value_rad: f64, min_rad: f64, max_rad: f64 },
    #[error("{joint}: target is {value_rad}, not a finite angle; nothing was sent")]
    NotFinite { joint: &'static str, value_rad: f64 },
    #[error(
        "refusing to enable torque: {joint} reads {value_rad:.4} rad, outside its limits [{min_rad}, {max_rad}] rad (turn it into range by hand, or fix zero_offset_rad)"
    )]
    TorqueRefused { joint: &'static str, value_rad: f64, min_rad: f64, max_rad: f64 },
    #[error("motor {id} ({joint}) is model {model}, expected a 2XL430-W250 (1090) or XL430-W250 (1060)")]
    WrongModel { joint: &'static str, id: u8, model: u16 },
    #[error("torque is off: enable it (HwGripper::enable_torque, or `pinch hw gripper … home`) before sending targets")]
    TorqueOff,
    #[error("{joint} did not reach its target within {waited:?}: {error_rad:.4} rad away")]
    NotReached { joint: &'static str, error_rad: f64, waited: Duration },
    #[error("safe_stop was requested")]
    SafeStopRequested,
    #[error("gripper is in its safe state ({safe_state}{sent}) after: {cause}", sent = if *.command_sent { "" } else { ", but the safe-state command could not be sent" })]
    InSafeState { safe_state: SafeState, command_sent: bool, cause: Arc<GripperError> },
}

impl From<DxlError> for GripperError {
    fn from(error: DxlError) -> Self {
        Self::Bus(Arc::new(error))
    }
}

impl GripperError {
    /// The bus error behind this error, if any (looking through `InSafeState`).
    pub fn bus_error(&self) -> Option<&DxlError> {
        match self {
            Self::Bus(error) => Some(error),
            Self::InSafeState { cause, .. } => cause.bus_error(),
            _ => None,
        }
    }
}

/// Telemetry of one joint's motor.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorStatus {
    pub joint: &'static str,
    pub id: u8,
    pub position_rad: f64,
    pub velocity_rad_s: f64,
    /// Present Load as a signed fraction of the maximum torque.
    pub load_fraction: f64,
    pub voltage_v: f64,
    pub temperature_c: f64,
    pub torque_enabled: bool,
    pub moving: bool,
    pub hardware_error: HardwareErrorBits,
}

/// The gripper on a Dynamixel bus.
#[derive(Debug)]
pub struct HwGripper {
    bus: DxlBus,
    config: GripperConfig,
    ids: [u8; GRIPPER_JOINT_COUNT],
    fault: Option<Arc<GripperError>>,
    torque_enabled: bool,
    last_ticks: Option<[i32; GRIPPER_JOINT_COUNT]>,
}

impl HwGripper {
    /// Open the port, check that the eight motors answer with the right model and no latched
    /// hardware error, and configure them (position mode, profile). Commands need
    /// [`HwGripper::enable_torque`] first, which checks the joint limits.
    pub fn open(port: impl AsRef<Path>, config: GripperConfig) -> Result<Self, GripperError> {
        // Checked before the port is opened, so a bad config never touches the bus.
        config.validate().map_err(|e| GripperError::Config(Arc::new(e)))?;
        let bus = DxlBus::open(port, config.baud, config.reply_timeout())?;
        Self::with_bus(bus, config)
    }

    /// As [`HwGripper::open`] on an already open bus. The config is checked here too: a
    /// hand-built one may lack a joint, which the motor table below would index.
    pub fn with_bus(bus: DxlBus, config: GripperConfig) -> Result<Self, GripperError> {
        config.validate().map_err(|e| GripperError::Config(Arc::new(e)))?;
        let ids = config.ids();
        let mut gripper = Self { bus, config, ids, fault: None, torque_enabled: false, last_ticks: None };
        gripper.check_motors()?;
        gripper.configure()?;
        Ok(gripper)
    }

    pub fn config(&self) -> &GripperConfig {
        &self.config
    }

    pub fn bus(&mut self) -> &mut DxlBus {
        &mut self.bus
    }

    /// The latched fault, if the gripper is in its safe state.
    pub fn fault(&self) -> Option<&GripperError> {
        self.fault.as_deref()
    }

    pub fn torque_enabled(&self) -> bool {
        self.torque_enabled
    }

    fn check_motors(&mut self) -> Result<(), GripperError> {
        for (name, joint) in self.config.ordered_joints() {
            let info = self.bus.ping(joint.id)?;
            if info.model != ct::MODEL_2XL430_W250 && info.model != ct::MODEL_XL430_W250 {
                return Err(GripperError::WrongModel { joint: name, id: joint.id, model: info.model });
            }
            let bits = self.bus.hardware_error(joint.id)?;
            if !bits.is_empty() {
                return Err(DxlError::Hardware { port: self.bus.port_name().into(), id: joint.id, bits }.into());
            }
        }
        Ok(())
    }

    /// Position mode and the profile. Torque is left as it is unless a motor has to change its
    /// operating mode (an EEPROM item, writable only with torque off), so that opening the
    /// gripper to look at it does not drop what it holds.
    fn configure(&mut self) -> Result<(), GripperError> {
        for id in self.ids {
            let mode = self.bus.read(id, ct::OPERATING_MODE.address, 1)?;
            if mode.data[0] != OperatingMode::Position as u8 {
                self.bus.write(id, ct::TORQUE_ENABLE.address, &[0])?;
                self.bus.write(id, ct::OPERATING_MODE.address, &[OperatingMode::Position as u8])?;
            }
        }
        let velocity = ct::rad_s_to_velocity(self.config.profile_velocity_rad_s).max(1);
        let acceleration = ct::rad_s2_to_acceleration(self.config.profile_acceleration_rad_s2);
        self.sync_write_all(ct::PROFILE_ACCELERATION, |_, _| acceleration)?;
        self.sync_write_all(ct::PROFILE_VELOCITY, |_, _| velocity)?;
        Ok(())
    }

    /// Enable torque, holding the present position, if every joint reads inside its limits.
    pub fn enable_torque(&mut self) -> Result<(), GripperError> {
        self.check_fault()?;
        let ticks = self.guard(|g| g.read_ticks())?.0;
        let tolerance = self.config.limit_tolerance_rad;
        for ((name, joint), &tick) in self.config.ordered_joints().into_iter().zip(&ticks) {
            let q = joint.ticks_to_joint(tick);
            if q < joint.min_rad - tolerance || q > joint.max_rad + tolerance {
                return Err(GripperError::TorqueRefused {
                    joint: name,
                    value_rad: q,
                    min_rad: joint.min_rad,
                    max_rad: joint.max_rad,
                });
            }
        }
        self.guard(|g| {
            g.sync_write_all(ct::GOAL_POSITION, |i, _| ticks[i])?;
            g.sync_write_all(ct::TORQUE_ENABLE, |_, _| 1)
        })?;
        self.torque_enabled = true;
        Ok(())
    }

    /// Turn torque off on every motor (the fingers go limp).
    pub fn disable_torque(&mut self) -> Result<(), GripperError> {
        self.check_fault()?;
        self.guard(|g| g.sync_write_all(ct::TORQUE_ENABLE, |_, _| 0))?;
        self.torque_enabled = false;
        Ok(())
    }

    /// Check `targets_rad` against the joint limits without sending anything.
    pub fn check_targets(&self, targets_rad: &GripperJoints) -> Result<(), GripperError> {
        self.targets_to_ticks(targets_rad).map(drop)
    }

    /// Check `targets_rad` against the limits, then send them in one Sync Write.
    pub fn command(&mut self, targets_rad: &GripperJoints) -> Result<(), GripperError> {
        self.check_fault()?;
        let ticks = self.targets_to_ticks(targets_rad)?;
        if !self.torque_enabled {
            return Err(GripperError::TorqueOff);
        }
        self.guard(|g| g.sync_write_all(ct::GOAL_POSITION, |i, _| ticks[i]))
    }

    /// Measured positions and velocities in one Sync Read.
    pub fn read_state(&mut self) -> Result<JointState, GripperError> {
        self.check_fault()?;
        let (ticks, velocities) = self.guard(|g| g.read_ticks())?;
        let joints = self.config.ordered_joints();
        let positions = joints.iter().zip(ticks).map(|((_, joint), t)| joint.ticks_to_joint(t)).collect();
        let velocities = joints.iter().zip(velocities).map(|((_, joint), v)| joint.velocity_to_joint(v)).collect();
        Ok(JointState { positions_rad: positions, velocities_rad_s: velocities })
    }

    /// Command `targets_rad` and wait until every joint is within `tolerance_rad` of it.
    pub fn move_to(
        &mut self,
        targets_rad: &GripperJoints,
        tolerance_rad: f64,
        timeout: Duration,
    ) -> Result<JointState, GripperError> {
        self.command(targets_rad)?;
        let start = Instant::now();
        loop {
            let state = self.read_state()?;
            let (worst, error) = worst_error(&state.positions_rad, targets_rad);
            if error <= tolerance_rad {
                return Ok(state);
            }
            if start.elapsed() >= timeout {
                return Err(GripperError::NotReached { joint: JOINT_NAMES[worst], error_rad: error, waited: timeout });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The configured home posture (`home_rad` of every joint).
    pub fn home_targets(&self) -> GripperJoints {
        self.config.ordered_joints().map(|(_, joint)| joint.home_rad)
    }

    /// Telemetry of every motor: one Sync Read of 122–146 and one of 64–70.
    pub fn status(&mut self) -> Result<Vec<MotorStatus>, GripperError> {
        self.check_fault()?;
        let ids = self.ids;
        let (present, flags) = self.guard(|g| {
            let present = g.bus.sync_read(&ids, ct::MOVING.address, 25)?;
            let flags = g.bus.sync_read(&ids, ct::TORQUE_ENABLE.address, 7)?;
            Ok((present, flags))
        })?;
        let statuses = self
            .config
            .ordered_joints()
            .into_iter()
            .zip(present.iter().zip(&flags))
            .map(|((name, joint), (p, f))| motor_status(name, joint, &p.data, &f.data))
            .collect();
        Ok(statuses)
    }

    /// Clear a latched fault: reboot motors with a hardware error, re-check and re-configure
    /// them. Call [`HwGripper::enable_torque`] to go on.
    pub fn recover(&mut self) -> Result<(), GripperError> {
        for id in self.ids {
            if !self.bus.hardware_error(id)?.is_empty() {
                self.bus.reboot(id)?;
                std::thread::sleep(Duration::from_millis(50));
            }
        }
        self.check_motors()?;
        self.configure()?;
        self.fault = None;
        self.torque_enabled = false;
        Ok(())
    }

    /// Put the motors in the safe state and latch `cause`; returns `cause`.
    pub fn enter_safe_state(&mut self, cause: GripperError) -> GripperError {
        let command_sent = self.send_safe_state().is_ok();
        let safe_state = self.config.safe_state;
        self.torque_enabled = self.torque_enabled && safe_state == SafeState::Hold && command_sent;
        let cause = Arc::new(cause);
        self.fault = Some(Arc::new(GripperError::InSafeState { safe_state, command_sent, cause: Arc::clone(&cause) }));
        Arc::unwrap_or_clone(cause)
    }

    fn send_safe_state(&mut self) -> Result<(), GripperError> {
        match (self.config.safe_state, self.last_ticks) {
            (SafeState::Hold, Some(ticks)) => self.sync_write_all(ct::GOAL_POSITION, |i, _| ticks[i]),
            _ => self.sync_write_all(ct::TORQUE_ENABLE, |_, _| 0),
        }
    }

    fn check_fault(&self) -> Result<(), GripperError> {
        match &self.fault {
            Some(fault) => Err(GripperError::clone(fault)),
            None => Ok(()),
        }
    }

    /// Run a bus operation; a bus error sends the gripper to its safe state.
    fn guard<T>(&mut self, op: impl FnOnce(&mut Self) -> Result<T, GripperError>) -> Result<T, GripperError> {
        op(self).map_err(|error| match error {
            GripperError::Bus(_) => self.enter_safe_state(error),
            other => other,
        })
    }

    fn targets_to_ticks(&self, targets_rad: &GripperJoints) -> Result<[i32; GRIPPER_JOINT_COUNT], GripperError> {
        let mut ticks = [0; GRIPPER_JOINT_COUNT];
        for (i, ((name, joint), &q)) in self.config.ordered_joints().into_iter().zip(targets_rad).enumerate() {
            if !q.is_finite() {
                return Err(GripperError::NotFinite { joint: name, value_rad: q });
            }
            if q < joint.min_rad || q > joint.max_rad {
                return Err(GripperError::OutsideLimits {
                    joint: name,
                    value_rad: q,
                    min_rad: joint.min_rad,
                    max_rad: joint.max_rad,
                });
            }
            ticks[i] = joint.joint_to_ticks(q);
        }
        Ok(ticks)
    }

    /// One Sync Read of Present Velocity and Present Position; a reply with the alert bit set
    /// becomes the motor's hardware error.
    fn read_ticks(&mut self) -> Result<([i32; GRIPPER_JOINT_COUNT], [i32; GRIPPER_JOINT_COUNT]), GripperError> {
        let replies = self.bus.sync_read(&self.ids, ct::PRESENT_VELOCITY.address, 8)?;
        self.check_alerts(&replies)?;
        let mut ticks = [0; GRIPPER_JOINT_COUNT];
        let mut velocities = [0; GRIPPER_JOINT_COUNT];
        for (i, reply) in replies.iter().enumerate() {
            velocities[i] = i32::from_le_bytes(reply.data[0..4].try_into().expect("length checked by sync_read"));
            ticks[i] = i32::from_le_bytes(reply.data[4..8].try_into().expect("length checked by sync_read"));
        }
        self.last_ticks = Some(ticks);
        Ok((ticks, velocities))
    }

    fn check_alerts(&mut self, replies: &[Reply]) -> Result<(), GripperError> {
        if let Some(reply) = replies.iter().find(|reply| reply.alert) {
            let bits = self.bus.hardware_error(reply.id)?;
            return Err(DxlError::Hardware { port: self.bus.port_name().into(), id: reply.id, bits }.into());
        }
        Ok(())
    }

    /// Sync Write a 4-byte or 1-byte item to all eight motors; `value(i, id)` per joint.
    fn sync_write_all(&mut self, item: ct::Item, value: impl Fn(usize, u8) -> i32) -> Result<(), GripperError> {
        let size = usize::from(item.size);
        let data: Vec<(u8, Vec<u8>)> =
            self.ids.iter().enumerate().map(|(i, &id)| (id, value(i, id).to_le_bytes()[..size].to_vec())).collect();
        Ok(self.bus.sync_write(item.address, item.size, &data)?)
    }

    fn device_name(&self) -> String {
        format!("hw gripper on {}", self.bus.port_name())
    }

    fn to_device_error(&self, error: GripperError) -> DeviceError {
        let device = self.device_name();
        let detail = error.to_string();
        match &error {
            GripperError::OutsideLimits { .. } | GripperError::NotFinite { .. } | GripperError::TorqueOff => {
                DeviceError::InvalidCommand { device, detail }
            }
            GripperError::Bus(bus) if matches!(**bus, DxlError::Timeout { .. }) => {
                DeviceError::Timeout { device, detail }
            }
            GripperError::Bus(bus) if matches!(**bus, DxlError::Hardware { .. } | DxlError::Status { .. }) => {
                DeviceError::Fault { device, detail, source: Some(Box::new(error)) }
            }
            GripperError::TorqueRefused { .. }
            | GripperError::WrongModel { .. }
            | GripperError::NotReached { .. }
            | GripperError::Config(_) => DeviceError::Fault { device, detail, source: Some(Box::new(error)) },
            _ => DeviceError::Unavailable { device, detail, source: Some(Box::new(error)) },
        }
    }
}

fn worst_error(measured: &[f64], targets: &GripperJoints) -> (usize, f64) {
    measured
        .iter()
        .zip(targets)
        .map(|(q, t)| (q - t).abs())
        .enumerate()
        .fold((0, 0.0), |best, (i, e)| if e > best.1 { (i, e) } else { best })
}

fn motor_status(joint_name: &'static str, joint: &JointConfig, present: &[u8], flags: &[u8]) -> MotorStatus {
    let i32_at = |offset: usize| i32::from_le_bytes(present[offset..offset + 4].try_into().expect("25 bytes"));
    let u16_at = |offset: usize| u16::from_le_bytes([present[offset], present[offset + 1]]);
    // Offsets relative to Moving (122).
    MotorStatus {
        joint: joint_name,
        id: joint.id,
        moving: present[0] != 0,
        load_fraction: f64::from(joint.direction) * ct::load_to_fraction(u16_at(4)),
        velocity_rad_s: joint.velocity_to_joint(i32_at(6)),
        position_rad: joint.ticks_to_joint(i32_at(10)),
        voltage_v: ct::voltage_to_volts(u16_at(22)),
        temperature_c: f64::from(present[24]),
        // Offsets relative to Torque Enable (64).
        torque_enabled: flags[0] != 0,
        hardware_error: HardwareErrorBits(flags[6]),
    }
}

impl Gripper for HwGripper {
    fn joint_state(&mut self) -> Result<JointState, DeviceError> {
        self.read_state().map_err(|e| self.to_device_error(e))
    }

    fn set_joint_targets(&mut self, targets_rad: &GripperJoints) -> Result<(), DeviceError> {
        self.command(targets_rad).map_err(|e| self.to_device_error(e))
    }

    fn safe_stop(&mut self) -> Result<(), DeviceError> {
        if self.fault.is_some() {
            return Ok(());
        }
        self.enter_safe_state(GripperError::SafeStopRequested);
        match &self.fault {
            Some(fault) => match &**fault {
                GripperError::InSafeState { command_sent: false, .. } => {
                    Err(self.to_device_error(GripperError::clone(fault)))
                }
                _ => Ok(()),
            },
            None => Ok(()),
        }
    }
}
