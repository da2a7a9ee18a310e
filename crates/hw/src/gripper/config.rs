//! The gripper's hardware configuration file (TOML): which motor drives which URDF joint.
//!
//! ```toml
//! baud = 1000000                 # the motors' Baud Rate item
//! reply_timeout_ms = 20          # wait for each status packet beyond its transfer time
//! safe_state = "torque_off"      # or "hold": what a bus fault leaves the motors in
//! profile_velocity_rad_s = 3.0
//! profile_acceleration_rad_s2 = 0.0   # 0 = no acceleration limit
//! limit_tolerance_rad = 0.02     # slack on the limits when torque is enabled
//!
//! [joints.right_joint1]
//! id = 1
//! direction = 1                  # +1 or -1: motor turns with (or against) the URDF axis
//! zero_offset_rad = 0.0          # motor angle from its centre tick (2048) at joint angle 0
//! min_rad = -0.6
//! max_rad = 0.6
//! home_rad = 0.0                 # optional, default 0
//! ```
//!
//! The motor angle is `zero_offset_rad + direction · q`. All eight joints of
//! `assets/gripper.urdf` (`right_joint1`…`right_joint4`, `left_joint1`…`left_joint4`) must be
//! present, each on its own motor ID, and their limits must map into the motor's 0…4095 range.

use crate::control_table::{self as ct, POSITION_RANGE};
use pinch_core::GRIPPER_JOINT_COUNT;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

/// The URDF joint names, in `GripperJoints` order.
pub const JOINT_NAMES: [&str; GRIPPER_JOINT_COUNT] = [
    "right_joint1",
    "right_joint2",
    "right_joint3",
    "right_joint4",
    "left_joint1",
    "left_joint2",
    "left_joint3",
    "left_joint4",
];

/// What the motors are left in after a bus fault or `safe_stop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SafeState {
    /// Torque off on every motor: the fingers go limp.
    TorqueOff,
    /// Goal = the last measured position on every motor: the fingers hold where they are.
    Hold,
}

impl fmt::Display for SafeState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TorqueOff => "torque off",
            Self::Hold => "hold position",
        })
    }
}

/// One joint's motor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    pub id: u8,
    pub direction: i8,
    #[serde(default)]
    pub zero_offset_rad: f64,
    pub min_rad: f64,
    pub max_rad: f64,
    #[serde(default)]
    pub home_rad: f64,
}

impl JointConfig {
    /// Goal Position ticks for joint angle `q_rad`.
    pub fn joint_to_ticks(&self, q_rad: f64) -> i32 {
        ct::rad_to_ticks(self.zero_offset_rad + f64::from(self.direction) * q_rad)
    }

    /// Joint angle for Present Position ticks.
    pub fn ticks_to_joint(&self, ticks: i32) -> f64 {
        f64::from(self.direction) * (ct::ticks_to_rad(ticks) - self.zero_offset_rad)
    }

    /// Joint velocity for Present Velocity units.
    pub fn velocity_to_joint(&self, raw: i32) -> f64 {
        f64::from(self.direction) * ct::velocity_to_rad_s(raw)
    }
}

/// A validated configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    #[serde(default = "default_baud")]
    pub baud: u32,
    #[serde(default = "default_timeout_ms")]
    pub reply_timeout_ms: f64,
    #[serde(default = "default_safe_state")]
    pub safe_state: SafeState,
    #[serde(default = "default_profile_velocity")]
    pub profile_velocity_rad_s: f64,
    #[serde(default)]
    pub profile_acceleration_rad_s2: f64,
    #[serde(default = "default_tolerance")]
    pub limit_tolerance_rad: f64,
    /// Joint name → motor; exactly the names of [`JOINT_NAMES`].
    pub joints: BTreeMap<String, JointConfig>,
}

fn default_baud() -> u32 {
    57_600
}
fn default_timeout_ms() -> f64 {
    20.0
}
fn default_safe_state() -> SafeState {
    SafeState::TorqueOff
}
fn default_profile_velocity() -> f64 {
    3.0
}
fn default_tolerance() -> f64 {
    0.02
}

/// Why a configuration was rejected.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read gripper config {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("gripper config {path}: {source}")]
    In { path: PathBuf, source: Box<ConfigError> },
    #[error("not a valid gripper config: {0}")]
    Parse(String),
    #[error("joint {0} is missing (expected all of {names})", names = JOINT_NAMES.join(", "))]
    MissingJoint(String),
    #[error("unknown joint {0:?} (expected one of {names})", names = JOINT_NAMES.join(", "))]
    UnknownJoint(String),
    #[error("joints {first} and {second} are both mapped to motor ID {id}; every joint needs its own motor")]
    DuplicateId { id: u8, first: String, second: String },
    #[error("joint {joint}: motor ID {id} is out of range (expected 0..=252)")]
    InvalidId { joint: String, id: u8 },
    #[error("joint {joint}: direction {direction} (expected 1 or -1)")]
    InvalidDirection { joint: String, direction: i8 },
    #[error("joint {joint}: limits [{min_rad}, {max_rad}] rad are not an interval (expected finite min_rad < max_rad)")]
    InvalidLimits { joint: String, min_rad: f64, max_rad: f64 },
    #[error("joint {joint}: zero_offset_rad {zero_offset_rad} (expected a finite angle)")]
    InvalidZeroOffset { joint: String, zero_offset_rad: f64 },
    #[error("joint {joint}: home_rad {home_rad} is outside its limits [{min_rad}, {max_rad}]")]
    HomeOutsideLimits { joint: String, home_rad: f64, min_rad: f64, max_rad: f64 },
    #[error(
        "joint {joint}: {bound_rad} rad maps to motor tick {ticks}, outside the motor's 0..=4095 (check zero_offset_rad)"
    )]
    OutsideMotorRange { joint: String, bound_rad: f64, ticks: i32 },
    #[error("{name} = {value} is invalid (expected {expected})")]
    InvalidSetting { name: &'static str, value: String, expected: &'static str },
}

impl GripperConfig {
    /// Read and validate a config file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_owned(), source })?;
        Self::from_toml_str(&text).map_err(|e| ConfigError::In { path: path.to_owned(), source: Box::new(e) })
    }

    /// Parse and validate TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a gripper config always serialises")
    }

    /// The standard wiring: IDs 1–8 in joint order, no offsets, the URDF's limits, 1 Mbit/s.
    pub fn standard() -> Self {
        let limits = [(-0.6, 0.6), (-1.75, 0.0), (-1.35, 1.1), (-1.2, 1.2)];
        let joints = JOINT_NAMES
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let (min_rad, max_rad) = limits[i % 4];
                let joint = JointConfig {
                    id: i as u8 + 1,
                    direction: 1,
                    zero_offset_rad: 0.0,
                    min_rad,
                    max_rad,
                    home_rad: 0.0,
                };
                (name.to_string(), joint)
            })
            .collect();
        Self {
            baud: 1_000_000,
            reply_timeout_ms: default_timeout_ms(),
            safe_state: SafeState::TorqueOff,
            profile_velocity_rad_s: default_profile_velocity(),
            profile_acceleration_rad_s2: 0.0,
            limit_tolerance_rad: default_tolerance(),
            joints,
        }
    }

    /// The joints in `GripperJoints` order.
    pub fn ordered_joints(&self) -> [(&'static str, &JointConfig); GRIPPER_JOINT_COUNT] {
        JOINT_NAMES.map(|name| (name, &self.joints[name]))
    }

    /// Motor IDs in `GripperJoints` order.
    pub fn ids(&self) -> [u8; GRIPPER_JOINT_COUNT] {
        JOINT_NAMES.map(|name| self.joints[name].id)
    }

    pub fn reply_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.reply_timeout_ms / 1000.0)
    }

    /// Check everything a running gripper relies on.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_settings()?;
        if let Some(name) = self.joints.keys().find(|name| !JOINT_NAMES.contains(&name.as_str())) {
            return Err(ConfigError::UnknownJoint(name.clone()));
        }
        if let Some(name) = JOINT_NAMES.iter().find(|name| !self.joints.contains_key(**name)) {
            return Err(ConfigError::MissingJoint(name.to_string()));
        }
        let mut owners: BTreeMap<u8, &str> = BTreeMap::new();
        for (name, joint) in self.ordered_joints() {
            validate_joint(name, joint)?;
            if let Some(first) = owners.insert(joint.id, name) {
                return Err(ConfigError::DuplicateId { id: joint.id, first: first.into(), second: name.into() });
            }
        }
        Ok(())
    }

    fn validate_settings(&self) -> Result<(), ConfigError> {
        let invalid = |name, value: String, expected| Err(ConfigError::InvalidSetting { name, value, expected });
        if ct::baud_rate_register(self.baud).is_none() {
            return invalid(
                "baud",
                self.baud.to_string(),
                "one of 9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000, 4500000",
            );
        }
        if !(self.reply_timeout_ms.is_finite() && self.reply_timeout_ms > 0.0 && self.reply_timeout_ms <= 10_000.0) {
            return invalid("reply_timeout_ms", self.reply_timeout_ms.to_string(), "a duration in (0, 10000] ms");
        }
        let max_velocity = ct::velocity_to_rad_s(32767);
        if !(self.profile_velocity_rad_s.is_finite()
            && self.profile_velocity_rad_s > 0.0
            && self.profile_velocity_rad_s <= max_velocity)
        {
            return invalid(
                "profile_velocity_rad_s",
                self.profile_velocity_rad_s.to_string(),
                "a speed in (0, 785] rad/s",
            );
        }
        let max_acceleration = ct::acceleration_to_rad_s2(32767);
        if !(self.profile_acceleration_rad_s2.is_finite()
            && (0.0..=max_acceleration).contains(&self.profile_acceleration_rad_s2))
        {
            return invalid(
                "profile_acceleration_rad_s2",
                self.profile_acceleration_rad_s2.to_string(),
                "0 (no limit) or up to 12271 rad/s²",
            );
        }
        if !(self.limit_tolerance_rad.is_finite() && (0.0..=0.5).contains(&self.limit_tolerance_rad)) {
            return invalid("limit_tolerance_rad", self.limit_tolerance_rad.to_string(), "a tolerance in [0, 0.5] rad");
        }
        Ok(())
    }
}

fn validate_joint(name: &str, joint: &JointConfig) -> Result<(), ConfigError> {
    if joint.id > crate::protocol::MAX_MOTOR_ID {
        return Err(ConfigError::InvalidId { joint: name.into(), id: joint.id });
    }
    if joint.direction != 1 && joint.direction != -1 {
        return Err(ConfigError::InvalidDirection { joint: name.into(), direction: joint.direction });
    }
    let (min_rad, max_rad) = (joint.min_rad, joint.max_rad);
    if !(min_rad.is_finite() && max_rad.is_finite() && min_rad < max_rad) {
        return Err(ConfigError::InvalidLimits { joint: name.into(), min_rad, max_rad });
    }
    if !joint.zero_offset_rad.is_finite() {
        return Err(ConfigError::InvalidZeroOffset { joint: name.into(), zero_offset_rad: joint.zero_offset_rad });
    }
    if !(min_rad..=max_rad).contains(&joint.home_rad) {
        return Err(ConfigError::HomeOutsideLimits { joint: name.into(), home_rad: joint.home_rad, min_rad, max_rad });
    }
    for bound_rad in [min_rad, max_rad] {
        let ticks = joint.joint_to_ticks(bound_rad);
        if !POSITION_RANGE.contains(&ticks) {
            return Err(ConfigError::OutsideMotorRange { joint: name.into(), bound_rad, ticks });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_config_round_trips_through_toml() {
        let config = GripperConfig::standard();
        config.validate().unwrap();
        let parsed = GripperConfig::from_toml_str(&config.to_toml_string()).unwrap();
        assert_eq!(parsed, config);
        assert_eq!(parsed.ids(), [1, 2, 3, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn the_shipped_example_is_the_standard_config() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gripper_hw.toml");
        assert_eq!(GripperConfig::load(&path).unwrap(), GripperConfig::standard());
    }

    fn with_joint(edit: impl FnOnce(&mut GripperConfig)) -> Result<GripperConfig, ConfigError> {
        let mut config = GripperConfig::standard();
        edit(&mut config);
        GripperConfig::from_toml_str(&config.to_toml_string())
    }

    #[test]
    fn two_joints_on_one_id_are_refused() {
        let err = with_joint(|c| c.joints.get_mut("left_joint2").unwrap().id = 3).unwrap_err();
        assert!(matches!(&err, ConfigError::DuplicateId { id: 3, .. }), "{err}");
        assert!(err.to_string().contains("right_joint3") && err.to_string().contains("left_joint2"), "{err}");
    }

    #[test]
    fn a_missing_or_unknown_joint_is_refused() {
        let err = with_joint(|c| {
            c.joints.remove("left_joint4");
        })
        .unwrap_err();
        assert!(matches!(&err, ConfigError::MissingJoint(name) if name == "left_joint4"), "{err}");
        let err = with_joint(|c| {
            let joint = c.joints.remove("left_joint4").unwrap();
            c.joints.insert("left_jiont4".into(), joint);
        })
        .unwrap_err();
        assert!(matches!(&err, ConfigError::UnknownJoint(name) if name == "left_jiont4"), "{err}");
    }

    #[test]
    fn bad_values_are_refused_with_the_joint_named() {
        let err = with_joint(|c| c.joints.get_mut("right_joint4").unwrap().direction = 2).unwrap_err();
        assert!(err.to_string().contains("right_joint4"), "{err}");
        let err = with_joint(|c| c.joints.get_mut("right_joint1").unwrap().zero_offset_rad = f64::NAN).unwrap_err();
        assert!(matches!(err, ConfigError::InvalidZeroOffset { .. }), "{err}");
        let err = with_joint(|c| c.joints.get_mut("right_joint1").unwrap().zero_offset_rad = 3.0).unwrap_err();
        assert!(matches!(err, ConfigError::OutsideMotorRange { .. }), "{err}");
        let err = with_joint(|c| c.joints.get_mut("left_joint1").unwrap().home_rad = 1.0).unwrap_err();
        assert!(matches!(err, ConfigError::HomeOutsideLimits { .. }), "{err}");
        let err = with_joint(|c| c.baud = 12345).unwrap_err();
        assert!(err.to_string().contains("baud"), "{err}");
        let err = GripperConfig::from_toml_str("baud = 57600\nbogus = 1\n[joints]\n").unwrap_err();
        assert!(err.to_string().contains("bogus"), "{err}");
    }

    #[test]
    fn direction_and_offset_map_joint_angles_to_ticks() {
        let joint =
            JointConfig { id: 1, direction: -1, zero_offset_rad: 0.5, min_rad: -1.0, max_rad: 1.0, home_rad: 0.0 };
        assert_eq!(joint.joint_to_ticks(0.0), ct::rad_to_ticks(0.5));
        assert_eq!(joint.joint_to_ticks(0.5), 2048);
        assert!((joint.ticks_to_joint(joint.joint_to_ticks(0.3)) - 0.3).abs() < 1e-3);
    }

    #[test]
    fn a_missing_file_names_the_path() {
        let err = GripperConfig::load("/nonexistent/gripper_hw.toml").unwrap_err();
        assert!(err.to_string().contains("/nonexistent/gripper_hw.toml"), "{err}");
    }
}
