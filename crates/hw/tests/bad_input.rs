//! Bad input gets a clear error before anything is sent to the motors.

mod common;

use pinch_hw::DxlError;
use pinch_hw::gripper::{ConfigError, GripperConfig, GripperError, HwGripper, SafeState};
use std::time::Duration;

const POSE: [f64; 8] = [0.1, -0.4, -0.2, 0.3, -0.1, -0.4, -0.2, -0.3];

#[test]
fn an_unknown_port_is_named_in_the_error() {
    let err = HwGripper::open("/dev/ttyPINCH-nonexistent", common::config(SafeState::TorqueOff)).unwrap_err();
    assert!(matches!(err.bus_error(), Some(DxlError::Open { .. })), "{err}");
    assert!(err.to_string().contains("/dev/ttyPINCH-nonexistent"), "{err}");
}

#[test]
fn a_move_outside_the_limits_sends_nothing() {
    let emulator = common::emulator();
    let mut gripper = common::gripper(&emulator, SafeState::TorqueOff);
    gripper.move_to(&POSE, 0.002, Duration::from_secs(2)).unwrap();
    let sent_before = emulator.instructions_received();
    let goals_before: Vec<i32> = (1..=8).map(|id| emulator.motor(id).unwrap().goal_ticks).collect();

    let mut outside = POSE;
    outside[5] = 0.2; // left_joint2 is limited to [-1.75, 0.0]
    let err = gripper.command(&outside).unwrap_err();
    assert!(matches!(err, GripperError::OutsideLimits { joint: "left_joint2", .. }), "{err}");
    assert!(err.to_string().contains("left_joint2") && err.to_string().contains("[-1.75, 0]"), "{err}");
    let mut not_a_number = POSE;
    not_a_number[0] = f64::NAN;
    assert!(matches!(gripper.command(&not_a_number), Err(GripperError::NotFinite { joint: "right_joint1", .. })));

    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(emulator.instructions_received(), sent_before, "nothing reached the bus");
    let goals_after: Vec<i32> = (1..=8).map(|id| emulator.motor(id).unwrap().goal_ticks).collect();
    assert_eq!(goals_after, goals_before);
    // A refused command is not a bus fault: the gripper goes on.
    gripper.command(&POSE).unwrap();
    assert!(gripper.fault().is_none());
}

#[test]
fn torque_is_refused_while_a_joint_reads_outside_its_limits() {
    let emulator = common::emulator();
    // Someone turned right_joint2 to +0.3 rad by hand; its limits are [-1.75, 0].
    emulator.set_position(2, pinch_hw::control_table::rad_to_ticks(0.3));
    let mut gripper = HwGripper::open(emulator.device_path(), common::config(SafeState::TorqueOff)).unwrap();
    let err = gripper.enable_torque().unwrap_err();
    assert!(matches!(err, GripperError::TorqueRefused { joint: "right_joint2", .. }), "{err}");
    for id in 1..=8 {
        assert!(!emulator.motor(id).unwrap().torque_enabled);
    }
    assert!(matches!(gripper.command(&POSE), Err(GripperError::TorqueOff)));
}

#[test]
fn a_config_with_two_joints_on_one_id_or_a_missing_joint_is_refused_before_opening() {
    let mut config = GripperConfig::standard();
    config.joints.get_mut("left_joint1").unwrap().id = 1;
    let err = config.validate().unwrap_err();
    assert!(matches!(err, ConfigError::DuplicateId { id: 1, .. }), "{err}");
    // Opening with it fails before the port is touched, even for a port that exists.
    let emulator = common::emulator();
    let err = HwGripper::open(emulator.device_path(), config).unwrap_err();
    assert!(matches!(&err, GripperError::Config(e) if matches!(**e, ConfigError::DuplicateId { id: 1, .. })), "{err}");
    assert_eq!(emulator.instructions_received(), 0);

    let mut config = GripperConfig::standard();
    config.joints.remove("right_joint3");
    assert!(matches!(config.validate(), Err(ConfigError::MissingJoint(name)) if name == "right_joint3"));
    // On a bus the caller opened, too: the config is checked before the motors are asked.
    let bus = pinch_hw::DxlBus::open(emulator.device_path(), 1_000_000, Duration::from_millis(20)).unwrap();
    let err = HwGripper::with_bus(bus, config).unwrap_err();
    assert!(matches!(&err, GripperError::Config(e) if matches!(&**e, ConfigError::MissingJoint(_))), "{err}");
    assert_eq!(emulator.instructions_received(), 0);
}

#[test]
fn a_wrong_motor_model_is_refused() {
    let mut emulated = pinch_hw::emulator::EmulatorConfig::new(&common::IDS);
    emulated.model_number = 1200; // an XL330-M288
    let emulator = pinch_hw::Emulator::with_config(emulated).unwrap();
    let err = HwGripper::open(emulator.device_path(), common::config(SafeState::TorqueOff)).unwrap_err();
    assert!(matches!(err, GripperError::WrongModel { id: 1, model: 1200, .. }), "{err}");
}
