//! Our FK against an independent URDF library (Python's yourdfpy) on random configurations.
//!
//! Skips with a message when Python or yourdfpy is missing, unless `PINCH_REQUIRE_PYTHON=1`
//! (set by `.ci/run`), where it fails instead.

use pinch_kinematics::{GripperModel, Side};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;
use std::process::Command;

#[path = "../../../tests/support/python.rs"]
mod python;
use python::{python, python_has};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn fk_matches_yourdfpy_on_random_configurations() {
    if !python_has(&["yourdfpy"]) {
        return;
    }
    let gripper = GripperModel::pinch().unwrap();
    let names: Vec<String> = [Side::Right, Side::Left]
        .iter()
        .flat_map(|&s| gripper.chain(s).movable_joints().map(|j| j.name.clone()).collect::<Vec<_>>())
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let configs: Vec<Vec<f64>> =
        (0..25).map(|_| gripper.limits().iter().map(|&(lo, hi)| rng.random_range(lo..=hi)).collect()).collect();
    let dir = tempfile::tempdir().unwrap();
    let spec_path = dir.path().join("configs.json");
    let links = ["right_fingertip", "left_fingertip", "right_link3", "left_link2"];
    let spec = serde_json::json!({ "joints": names, "links": links, "configs": configs });
    std::fs::write(&spec_path, spec.to_string()).unwrap();

    let urdf = workspace_root().join("assets/gripper.urdf");
    let output = Command::new(python())
        .arg(workspace_root().join("tests/python/fk_yourdfpy.py"))
        .arg(&urdf)
        .arg(&spec_path)
        .output()
        .unwrap();
    assert!(output.status.success(), "yourdfpy failed: {}", String::from_utf8_lossy(&output.stderr));
    let theirs: Vec<Vec<[[f64; 4]; 4]>> = serde_json::from_slice(&output.stdout).unwrap();

    for (q, their_links) in configs.iter().zip(&theirs) {
        for (link, theirs) in links.iter().zip(their_links) {
            let side = if link.starts_with("right") { Side::Right } else { Side::Left };
            let values = &q[side.joint_offset()..side.joint_offset() + 4];
            let poses = gripper.chain(side).link_poses(values).unwrap();
            let ours = poses.iter().find(|(name, _)| name == link).unwrap().1.to_homogeneous();
            for r in 0..4 {
                for c in 0..4 {
                    assert!(
                        (ours[(r, c)] - theirs[r][c]).abs() < 1e-9,
                        "{link} at {q:?}: [{r}][{c}] ours {} yourdfpy {}",
                        ours[(r, c)],
                        theirs[r][c]
                    );
                }
            }
        }
    }
}
