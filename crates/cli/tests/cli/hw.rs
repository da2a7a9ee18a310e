//! `pinch hw emulate|scan|gripper` end to end: the emulator in one process, the driver in others,
//! talking over the pty through the `--pty-link` symlink.

use crate::common::*;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const PINCH: &str = env!("CARGO_BIN_EXE_pinch");
const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/gripper_hw.toml");

/// A running `pinch hw emulate`, killed when dropped.
struct EmulatorProcess {
    child: Child,
    port: PathBuf,
}

impl EmulatorProcess {
    fn start(dir: &Path, ids: &str) -> Self {
        let link = dir.join("dxl");
        let mut child = Command::new(PINCH)
            .args(["hw", "emulate", "--ids", ids, "--duration-s", "60", "--pty-link"])
            .arg(&link)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut first_line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut first_line).unwrap();
        assert_eq!(Path::new(first_line.trim()), link, "the emulator prints the port to connect to");
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        Self { child, port: link }
    }
}

impl Drop for EmulatorProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The shipped config with a 200 ms reply timeout instead of 20 ms: the emulator is a process on
/// a shared runner, which a busy machine can deschedule for tens of milliseconds.
fn patient_config(dir: &Path) -> String {
    let shipped = std::fs::read_to_string(CONFIG).unwrap();
    assert!(shipped.contains("reply_timeout_ms = 20.0"), "the shipped config's timeout moved");
    let path = dir.join("gripper_hw.toml");
    std::fs::write(&path, shipped.replace("reply_timeout_ms = 20.0", "reply_timeout_ms = 200.0")).unwrap();
    path.to_str().unwrap().to_owned()
}

fn gripper(port: &Path, config: &str, action: &[&str]) -> Output {
    let mut args = vec!["hw", "gripper", "--port", port.to_str().unwrap(), "--config", config];
    args.extend_from_slice(action);
    pinch(&args)
}

#[test]
fn scan_status_move_and_home_through_the_emulator() {
    let dir = tempfile::tempdir().unwrap();
    let emulator = EmulatorProcess::start(dir.path(), "1-8");
    let config = patient_config(dir.path());

    let scan = pinch(&["hw", "scan", "--port", emulator.port.to_str().unwrap(), "--json"]);
    assert!(scan.status.success(), "{}", text(&scan.stderr));
    let found: serde_json::Value = serde_json::from_slice(&scan.stdout).unwrap();
    let motors = found["motors"].as_array().unwrap();
    assert_eq!(motors.len(), 8);
    assert!(
        motors
            .iter()
            .enumerate()
            .all(|(i, m)| m["id"] == i + 1 && m["model"] == 1090 && m["model_name"] == "2XL430-W250")
    );

    let q = "0.1,-0.5,-0.3,0.2,-0.1,-0.5,-0.3,-0.2";
    let moved = gripper(&emulator.port, &config, &["--json", "move", q]);
    assert!(moved.status.success(), "{}", text(&moved.stderr));
    let reached: serde_json::Value = serde_json::from_slice(&moved.stdout).unwrap();
    let targets: Vec<f64> = q.split(',').map(|v| v.parse().unwrap()).collect();
    for (got, want) in reached["positions_rad"].as_array().unwrap().iter().zip(&targets) {
        assert!((got.as_f64().unwrap() - want).abs() < 0.01, "{got} vs {want}");
    }

    let status = gripper(&emulator.port, &config, &["--json", "status"]);
    assert!(status.status.success(), "{}", text(&status.stderr));
    let status: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    let rows = status["motors"].as_array().unwrap();
    assert_eq!(rows[1]["joint"], "right_joint2");
    assert!((rows[1]["position_rad"].as_f64().unwrap() + 0.5).abs() < 0.01);
    assert_eq!(rows[1]["torque_enabled"], true, "opening the gripper for status keeps torque as it was");

    let home = gripper(&emulator.port, &config, &["home"]);
    assert!(home.status.success(), "{}", text(&home.stderr));
    assert!(text(&home.stdout).contains("right_joint1"));
    let off = gripper(&emulator.port, &config, &["off"]);
    assert!(off.status.success(), "{}", text(&off.stderr));
}

#[test]
fn bad_input_gets_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let emulator = EmulatorProcess::start(dir.path(), "1-8");

    let outside = gripper(&emulator.port, CONFIG, &["move", "0.1,0.5,-0.3,0.2,-0.1,-0.5,-0.3,-0.2"]);
    assert!(!outside.status.success());
    assert!(
        text(&outside.stderr).contains("right_joint2") && text(&outside.stderr).contains("outside its limits"),
        "{}",
        text(&outside.stderr)
    );

    let seven = gripper(&emulator.port, CONFIG, &["move", "0,0,0,0,0,0,0"]);
    assert!(!seven.status.success());
    assert!(text(&seven.stderr).contains("8 joint angles"), "{}", text(&seven.stderr));

    let config = std::fs::read_to_string(CONFIG).unwrap();
    let duplicate = dir.path().join("duplicate.toml");
    std::fs::write(&duplicate, config.replacen("id = 8", "id = 1", 1)).unwrap();
    let out = gripper(&emulator.port, duplicate.to_str().unwrap(), &["status"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("duplicate.toml") && err.contains("motor ID 1"), "{err}");

    let missing = dir.path().join("missing.toml");
    let without_left4 = config.split("[joints.left_joint4]").next().unwrap().to_owned();
    std::fs::write(&missing, without_left4).unwrap();
    let out = gripper(&emulator.port, missing.to_str().unwrap(), &["status"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("left_joint4 is missing"), "{}", text(&out.stderr));

    let out = pinch(&["hw", "scan", "--port", "/dev/ttyPINCH-nonexistent"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("/dev/ttyPINCH-nonexistent"), "{}", text(&out.stderr));

    let out = pinch(&["hw", "emulate", "--ids", "1-300"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("--ids"), "{}", text(&out.stderr));

    // Too slow a baud rate would make every reply timeout hours long; too long a run or delay
    // does not fit a Duration.
    let port = emulator.port.to_str().unwrap();
    assert_fails_naming(&["hw", "scan", "--port", port, "--baud", "0"], &["baud rate 0", "at least 9600"]);
    assert_fails_naming(&["hw", "emulate", "--duration-s", "1e20"], &["--duration-s 1e20", "too long"]);
    assert_fails_naming(&["hw", "emulate", "--delay-ms", "1e300", "--duration-s", "0.1"], &["--delay-ms", "too long"]);
}

#[test]
fn scan_finds_only_the_emulated_ids() {
    let dir = tempfile::tempdir().unwrap();
    let emulator = EmulatorProcess::start(dir.path(), "3,7-8");
    let scan = pinch(&["hw", "scan", "--port", emulator.port.to_str().unwrap()]);
    assert!(scan.status.success(), "{}", text(&scan.stderr));
    let listed: Vec<String> =
        text(&scan.stdout).lines().skip(1).map(|l| l.split_whitespace().next().unwrap().to_owned()).collect();
    assert_eq!(listed, ["3", "7", "8"]);
    // A gripper needs all eight: the first missing motor times out with its ID.
    let out = gripper(&emulator.port, CONFIG, &["status"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("motor 1"), "{}", text(&out.stderr));
}
