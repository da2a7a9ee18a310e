//! ROBOTIS's official Python SDK (`dynamixel-sdk` from PyPI) against the emulator: proof that
//! the emulator, and so the driver tested against it, speaks the real Protocol 2.0.
//!
//! Skips with a message when Python or the SDK is missing, unless `PINCH_REQUIRE_PYTHON=1`.

use pinch_hw::emulator::Emulator;
use std::path::Path;
use std::process::Command;

#[path = "../../../tests/support/python.rs"]
mod python;
use python::{python, python_has};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/python/check_dynamixel_sdk.py");

#[test]
fn the_official_python_sdk_pings_reads_writes_and_sync_reads_8_emulated_motors() {
    if !python_has(&["dynamixel_sdk"]) {
        return;
    }
    assert!(Path::new(SCRIPT).exists(), "{SCRIPT} is missing");
    let emulator = Emulator::spawn(&[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
    let output = Command::new(python()).arg(SCRIPT).arg(emulator.device_path()).output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "the SDK check failed:\n{stderr}\n{stdout}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(report["stuffed_round_trip"], -131073);
    assert_eq!(report["broadcast_ping"]["8"][0], 1090);
    assert_eq!(report["read_only_error"], 7);
    for id in 1..=8u8 {
        let motor = emulator.motor(id).unwrap();
        let goal = report["goals"][id.to_string()].as_i64().unwrap();
        assert_eq!(i64::from(motor.goal_ticks), goal, "motor {id} got the SDK's sync write");
        assert_eq!(report["sync_read_positions"][id.to_string()].as_i64().unwrap(), goal);
        assert!(!motor.torque_enabled);
        assert_eq!(motor.profile_velocity, 200);
    }
}
