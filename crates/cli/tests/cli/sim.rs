//! `pinch sim grasp`, `pinch sim inhand` and `pinch bench world`: bad input is refused with a clear message; a short run reports.

use crate::common::*;

#[test]
fn grasp_arguments_and_the_log_filter_are_refused_naming_the_flag() {
    assert_fails_naming(&["sim", "grasp", "--contact-stop-n=-1"], &["--contact-stop-n", "positive force"]);
    assert_fails_naming(&["sim", "grasp", "--objects", "3:99999999999"], &["--objects", "at most 4500"]);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("taken");
    std::fs::write(&file, "").unwrap();
    assert_fails_naming(&["sim", "grasp", "--record", path_str(&file)], &["--record", "not a folder"]);
    assert_fails_naming(&["--log", "[[[", "objects"], &["--log", "not a tracing filter"]);
}

#[test]
fn unknown_label_is_refused() {
    let out = pinch(&["sim", "grasp", "--objects", "3:10,42:5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--objects") && err.contains("42"), "{err}");
}

#[test]
fn negative_count_is_refused() {
    let out = pinch(&["sim", "grasp", "--objects", "3:-1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("negative"));
}

#[test]
fn camera_pointing_away_from_the_bowl_is_refused() {
    let out = pinch(&["sim", "grasp", "--objects", "3:2", "--camera-rpy-deg", "180,0,0"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("points away from the bowl"), "{err}");
}

#[test]
fn small_run_reports_json_and_records() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("rec");
    let out = pinch(&[
        "sim",
        "grasp",
        "--attempts",
        "1",
        "--seed",
        "2",
        "--objects",
        "3:6,1:12",
        "--no-inhand",
        "--json",
        "--record",
        record.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["attempts"], 1);
    assert!(report["success_rate"].as_f64().unwrap() >= 0.0);
    let one_held = |o: &serde_json::Value| o["sensed_held"] == true && o["truth_labels"].as_array().unwrap().len() == 1;
    let singles = report["outcomes"].as_array().unwrap().iter().filter(|o| one_held(o)).count();
    assert_eq!(report["single_object_grasps"], singles, "the paper's count: sensed, one object by the truth");
    assert!(
        report["closing"].as_str().unwrap().starts_with("by touch of the right fingertip"),
        "{}",
        report["closing"]
    );
    let attempt = record.join("attempt_0000");
    assert!(attempt.join("wrist_depth.npy").exists() && attempt.join("outcome.json").exists());
}

#[test]
fn both_fingertips_closes_until_both_sense_the_pinch() {
    let args =
        ["sim", "grasp", "--attempts", "1", "--objects", "3:6,1:12", "--no-inhand", "--json", "--both-fingertips"];
    let out = pinch(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["closing"].as_str().unwrap().starts_with("by touch of both fingertips"), "{}", report["closing"]);
}

#[test]
fn inhand_trials_report_a_tally_per_label_and_refuse_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("edge.toml");
    std::fs::write(&config, "view_edge_rad = 0.7\n").unwrap();
    let data = dir.path().join("inhand-data");
    let (config_arg, data_arg) = (config.to_str().unwrap(), data.to_str().unwrap());
    let out = pinch(&[
        "sim",
        "inhand",
        "--trials",
        "2",
        "--labels",
        "6,8",
        "--json",
        "--config",
        config_arg,
        "--dataset",
        data_arg,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["total"]["trials"], 2);
    assert_eq!(report["per_label"]["6"]["trials"], 1);
    assert_eq!(report["trials"].as_array().unwrap().len(), 2);
    let sensed = report["total"]["sensed"].as_u64().unwrap();
    let ends = ["converged", "dropped", "unseen", "at_view_edge", "step_limit"];
    let ended: u64 = ends.iter().map(|k| report["total"][k].as_u64().unwrap()).sum();
    assert_eq!(ended, sensed, "every sensed trial ends one way: {report}");
    // One press per trial that ended holding and seeing its screw, labelled by it.
    let kept: Vec<u64> = report["trials"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["held_at_end"] == true && !t["inhand"].is_null() && t["inhand"]["end"] != "lost")
        .map(|t| t["label"].as_u64().unwrap())
        .collect();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("manifest.json")).unwrap()).unwrap();
    let labels: Vec<u64> =
        manifest["presses"].as_array().unwrap().iter().map(|p| p["label"].as_u64().unwrap()).collect();
    assert_eq!(labels, kept, "{manifest}");
    let stats = pinch(&["dataset", "stats", data_arg]);
    assert!(stats.status.success(), "{}", String::from_utf8_lossy(&stats.stderr));
    // A frame of another size than the calibration's fails the integrity check, naming it.
    let press = &manifest["presses"][0]["id"];
    let frame = data.join("presses").join(press.as_str().unwrap()).join("right_depth_000.png");
    let saved = std::fs::read(&frame).unwrap();
    let small = pinch_core::RadialDepth::new(4, 3, vec![0.0155; 12]).unwrap();
    pinch_tactile::sensor::write_depth_png_um(&frame, &small).unwrap();
    assert_fails_naming(&["dataset", "stats", data_arg], &["right_depth_000.png", "image is 4×3, expected 640×640"]);
    std::fs::write(&frame, saved).unwrap();
    // Pinched by its head, a short screw is still sensed and held.
    let head = pinch(&["sim", "inhand", "--trials", "1", "--labels", "6", "--hold-by-head", "--json"]);
    assert!(head.status.success(), "{}", String::from_utf8_lossy(&head.stderr));
    let head: serde_json::Value = serde_json::from_slice(&head.stdout).unwrap();
    assert_eq!(head["total"]["sensed"], 1, "{head}");

    let err = |args: &[&str]| stderr(&pinch(args));
    assert!(err(&["sim", "inhand", "--labels", "3,42"]).contains("--labels"));
    assert!(err(&["sim", "inhand", "--max-offset-mm=-1"]).contains("--max-offset-mm"));
    assert!(err(&["sim", "inhand", "--max-offset-mm", "1000"]).contains("gel radius 15.5 mm"));
    assert!(err(&["sim", "inhand", "--dataset", data_arg]).contains("already exists"));
    std::fs::write(&config, "view_edge_rad = 3.0\n").unwrap();
    assert!(err(&["sim", "inhand", "--config", config.to_str().unwrap()]).contains("view_edge_rad"));
}

/// `--world FILE` sets the physics world's parameters: a frictionless gel cannot hold a screw
/// under gravity, the default one can, and a file with a bad value, or with what the command line
/// sets, is refused naming the file and the field.
#[test]
fn inhand_trials_take_the_world_from_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("world.toml");
    let world_arg = world.to_str().unwrap();
    let held = |friction: &str| {
        std::fs::write(&world, format!("[gel]\nfriction = {friction}\n")).unwrap();
        let out = pinch(&["sim", "inhand", "--trials", "2", "--labels", "6", "--json", "--world", world_arg]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let trials = report["trials"].as_array().unwrap().clone();
        trials.iter().filter(|t| t["held_at_end"] == true).count()
    };
    assert_eq!(held("1.0"), 2, "the default gel friction holds a #10-24 screw");
    assert_eq!(held("1e-6"), 0, "a frictionless gel lets every screw slip out");

    let err = |text: &str| {
        std::fs::write(&world, text).unwrap();
        stderr(&pinch(&["sim", "inhand", "--trials", "1", "--world", world_arg]))
    };
    let bad = err("[gel]\nfriction = -1.0\n");
    assert!(bad.contains(world_arg) && bad.contains("friction"), "{bad}");
    let seeded = err("seed = 3\n");
    assert!(seeded.contains("`seed` is set by --seed"), "{seeded}");
    let unknown = err("gravity = 1.0\n");
    assert!(unknown.contains(world_arg) && unknown.contains("gravity"), "{unknown}");
}

#[test]
fn grasp_takes_the_world_from_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("world.toml");
    let world_arg = world.to_str().unwrap();
    let grasp = |text: &str| {
        std::fs::write(&world, text).unwrap();
        let args = ["sim", "grasp", "--attempts", "1", "--objects", "3:6,1:12", "--no-inhand", "--json"];
        pinch(&[&args[..], &["--world", world_arg]].concat())
    };
    // One object per drop batch: 18 batches of 0.25 s each before the pile settles.
    let out = grasp("drop_batch = 1\n[gel]\ndamping_s_m = 0.5\n");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let settled_s = report["settle"]["simulated_s"].as_f64().unwrap();
    assert!(settled_s >= 18.0 * 0.25 - 1e-6, "the file's drop_batch sets the drops: {settled_s} s");

    let piled = stderr(&grasp("pile = \"3:2\"\n"));
    assert!(piled.contains(world_arg) && piled.contains("`pile` is set by --objects"), "{piled}");
    let bad = stderr(&grasp("[gel]\ndamping_s_m = -1.0\n"));
    assert!(bad.contains(world_arg) && bad.contains("damping_s_m"), "{bad}");
}

#[test]
fn bench_world_times_attempts_and_steps_on_the_asked_threads() {
    let args = ["bench", "world", "--objects", "3:6,1:6", "--attempts", "2", "--steps", "5", "--threads", "2"];
    let out = pinch(&[&args[..], &["--seed", "1", "--json"]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(report["pool_threads"], 2, "{report}");
    let attempts = report["attempts"].as_array().expect("attempts");
    assert_eq!(attempts.len(), 2, "{report}");
    let walls: Vec<f64> = attempts.iter().map(|a| a["wall_s"].as_f64().unwrap()).collect();
    let median = report["median_attempt_wall_s"].as_f64().unwrap();
    assert!((median - 0.5 * (walls[0] + walls[1])).abs() < 1e-9, "the median of two is their mean: {report}");
    for a in attempts {
        // Every attempt's clock runs through the paper's 2 s hold after closing; rapier steps
        // it only until the pile is quiescent.
        assert!(a["rapier_steps"].as_u64().unwrap() > 0 && a["simulated_s"].as_f64().unwrap() >= 2.0, "{a}");
        assert!(a["wall_s"].as_f64().unwrap() > 0.0, "{a}");
    }
    let objects = report["step_objects"].as_u64().unwrap();
    assert!((1..=12).contains(&objects), "{report}");
    let step = &report["rapier_step_all_dynamic"];
    let median = step["median_us"].as_f64().unwrap();
    assert!(median > 0.0 && step["p95_us"].as_f64().unwrap() >= median, "{report}");

    assert_fails_naming(&["bench", "world", "--threads", "0"], &["--threads"]);
    assert_fails_naming(&["bench", "world", "--threads", "100000"], &["--threads", "1..=1024"]);
    assert_fails_naming(&["bench", "world", "--attempts", "0"], &["--attempts"]);
    assert_fails_naming(&["bench", "world", "--objects", "3:2,42:1"], &["--objects", "42"]);
}
