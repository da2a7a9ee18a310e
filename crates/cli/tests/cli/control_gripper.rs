//! `pinch control …` and `pinch gripper …` as a user runs them.

use crate::common::*;

#[test]
fn control_simulate_prints_one_json_object() {
    let out = pinch(&["control", "simulate", "--trials", "30", "--seed", "4", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["trials"], 30);
    assert!(report["fraction_converged"].as_f64().unwrap() >= 0.9);
    assert_eq!(report["limits_violated"], false);
}

#[test]
fn control_rejects_a_negative_gain_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "null_space_gain = -2.0\n").unwrap();
    let out = pinch(&["control", "simulate", "--trials", "3", "--config", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let msg = stderr(&out);
    assert!(msg.contains("bad.toml") && msg.contains("null_space_gain"), "{msg}");
}

#[test]
fn gripper_fk_json_gives_mirror_image_fingertips() {
    let out = pinch(&["gripper", "fk", "--q", "0.1,-1.1,-0.4,0.2,0.1,-1.1,-0.4,0.2", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &v["right_fingertip"]["position_m"];
    let l = &v["left_fingertip"]["position_m"];
    assert!((r[1].as_f64().unwrap() + l[1].as_f64().unwrap()).abs() < 1e-12);
    assert_eq!(v["right_fingertip"]["quaternion_xyzw"].as_array().unwrap().len(), 4);
}

#[test]
fn gripper_fk_rejects_a_wrong_length_and_a_bad_urdf() {
    let out = pinch(&["gripper", "fk", "--q", "0,0,0"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("8 joint angles"), "{}", stderr(&out));
    let dir = tempfile::tempdir().unwrap();
    let urdf = dir.path().join("broken.urdf");
    std::fs::write(&urdf, "<robot name='x'><link name='a'>").unwrap();
    let out = pinch(&["gripper", "--urdf", urdf.to_str().unwrap(), "fk", "--q", "0,0,0,0,0,0,0,0"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("broken.urdf"), "{}", stderr(&out));
    let out = pinch(&["gripper", "fk", "--q", "0,0,0,0,0,0,nan,0"]);
    assert!(!out.status.success(), "a NaN joint value must be refused");
}

#[test]
fn gripper_fk_refuses_angles_beyond_the_joint_limits_unless_told_to_ignore_them() {
    // Joint 2 of the left finger is limited to [-1.75, 0] rad; 45 reads like degrees.
    let q = "0.1,-1.1,-0.4,0.2,0.1,45,-0.4,0.2";
    assert_fails_naming(&["gripper", "fk", "--q", q], &["left finger joint 2", "[-1.75, 0]", "radians"]);
    let out = pinch(&["gripper", "fk", "--q", q, "--ignore-limits", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn gripper_workspace_writes_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("ws.png");
    let out = pinch(&["gripper", "workspace", "--out", png.to_str().unwrap(), "--samples", "50000"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let bad = pinch(&["gripper", "workspace", "--out", "/nonexistent-dir/ws.png", "--samples", "50000"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("/nonexistent-dir/ws.png"), "{}", stderr(&bad));
}

#[test]
fn the_shipped_hardware_config_uses_the_urdf_joint_limits() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let hw = pinch_hw::gripper::GripperConfig::load(root.join("assets/gripper_hw.toml")).unwrap();
    let gripper = pinch_kinematics::GripperModel::pinch().unwrap();
    let names = pinch_hw::gripper::JOINT_NAMES;
    let urdf_names: Vec<String> = [pinch_kinematics::Side::Right, pinch_kinematics::Side::Left]
        .iter()
        .flat_map(|&side| gripper.chain(side).movable_joints().map(|j| j.name.clone()).collect::<Vec<_>>())
        .collect();
    assert_eq!(urdf_names, names);
    for (name, (lo, hi)) in names.iter().zip(gripper.limits()) {
        let joint = &hw.joints[*name];
        assert_eq!((joint.min_rad, joint.max_rad), (*lo, *hi), "{name}");
    }
    for (name, joint) in &pinch_hw::gripper::GripperConfig::standard().joints {
        let i = names.iter().position(|n| n == name).unwrap();
        assert_eq!((joint.min_rad, joint.max_rad), gripper.limits()[i], "standard() {name}");
    }
}
