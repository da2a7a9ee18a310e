//! `pinch train`, `pinch eval` and `pinch classify` as a user runs them, on a tiny generated
//! dataset in a temporary folder.

use crate::common::*;

use std::process::Output;

fn ok(out: Output) -> String {
    assert!(out.status.success(), "stdout: {}\nstderr: {}", text(&out.stdout), text(&out.stderr));
    text(&out.stdout)
}

#[test]
fn train_eval_and_classify_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(pinch(&[
        "dataset",
        "generate",
        "--out",
        path_str(&data),
        "--presses-per-class",
        "2",
        "--frames-per-press",
        "2",
        "--labels",
        "10,20",
        "--seed",
        "3",
    ]));
    let mut config = pinch_classify::TrainConfig {
        output_px: 32,
        epochs: 2,
        batch_size: 4,
        frames_per_press: None,
        ..pinch_classify::TrainConfig::cpu()
    };
    config.name = "tiny".into();
    let config_path = dir.path().join("tiny.toml");
    std::fs::write(&config_path, config.to_toml_string()).unwrap();
    let model = dir.path().join("models").join("tiny.safetensors");
    let out =
        ok(pinch(&["train", "--data", path_str(&data), "--out", path_str(&model), "--config", path_str(&config_path)]));
    assert!(out.contains("trained 2 epochs") && out.contains("2 presses held out"), "{out}");
    for name in ["tiny.safetensors", "tiny.json", "tiny.split.json", "tiny.ckpt.bpk", "tiny.optim.bpk"] {
        assert!(dir.path().join("models").join(name).is_file(), "{name}");
    }
    // Resume with one more epoch.
    std::fs::write(&config_path, config.to_toml_string().replace("epochs = 2", "epochs = 3")).unwrap();
    let out = ok(pinch(&[
        "train",
        "--data",
        path_str(&data),
        "--out",
        path_str(&model),
        "--config",
        path_str(&config_path),
        "--resume",
    ]));
    assert!(out.contains("resumed after epoch 2") && out.contains("trained 3 epochs"), "{out}");

    let eval_dir = dir.path().join("eval");
    let json = ok(pinch(&[
        "eval",
        "--model",
        path_str(&model),
        "--data",
        path_str(&data),
        "--out",
        path_str(&eval_dir),
        "--json",
    ]));
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(report["set"], "held_out");
    assert_eq!(report["samples"], 2 * 2 * 2);
    let accuracy = report["accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&accuracy));
    let csv = std::fs::read_to_string(eval_dir.join("confusion.csv")).unwrap();
    assert_eq!(csv.lines().count(), 23, "a header and 22 rows");
    for name in ["confusion_screws.png", "confusion_daily.png", "confusion_daily.csv", "eval.json"] {
        assert!(eval_dir.join(name).is_file(), "{name}");
    }
    let text_report = ok(pinch(&["eval", "--model", path_str(&model), "--data", path_str(&data)]));
    assert!(text_report.contains("daily objects") && text_report.contains("held-out"), "{text_report}");

    let press = std::fs::read_dir(data.join("presses")).unwrap().next().unwrap().unwrap().path();
    let (depth, rgb) = (press.join("right_depth_001.png"), press.join("right_rgb_001.png"));
    let classify = |extra: &[&str]| {
        let args = ["classify", "--model", path_str(&model), "--depth", path_str(&depth), "--rgb", path_str(&rgb)];
        ok(pinch(&[&args[..], extra].concat()))
    };
    let out = classify(&[]);
    assert!(out.contains("label") && out.contains("confidence"), "{out}");
    let json = classify(&["--json"]);
    let objects: serde_json::Value = serde_json::from_str(&json).expect("JSON on stdout");
    let first = &objects[0];
    let probabilities = first["probabilities"].as_object().expect("every class's probability");
    assert_eq!(probabilities.len(), 22, "{first}");
    let total: f64 = probabilities.values().map(|p| p.as_f64().unwrap()).sum();
    assert!((total - 1.0).abs() < 1e-3, "{first}");
    assert_eq!(probabilities[&first["label"].to_string()], first["confidence"], "{first}");

    // Bad input names what is wrong.
    let bad = pinch(&[
        "classify",
        "--model",
        path_str(&dir.path().join("none.safetensors")),
        "--depth",
        path_str(&press.join("right_depth_001.png")),
        "--rgb",
        path_str(&press.join("right_rgb_001.png")),
    ]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("none.safetensors"), "{}", text(&bad.stderr));
    let bad = pinch(&[
        "classify",
        "--model",
        path_str(&model),
        "--depth",
        path_str(&press.join("right_rgb_001.png")),
        "--rgb",
        path_str(&press.join("right_rgb_001.png")),
    ]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("right_rgb_001.png"), "{}", text(&bad.stderr));
    let bad = pinch(&["train", "--data", path_str(&data), "--out", path_str(&model), "--config", "fast"]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("fast"), "{}", text(&bad.stderr));
}

#[test]
fn bench_classifier_times_the_network_on_the_asked_threads() {
    let out = pinch(&[
        "bench",
        "classifier",
        "--threads",
        "2",
        "--input-px",
        "32",
        "--iterations",
        "2",
        "--train-steps",
        "1",
        "--json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(report["pool_threads"], 2, "{report}");
    assert_eq!(report["run"]["input_px"], 32, "{report}");
    for key in ["inference_batch_1", "inference_batch_8", "adam_step_batch_8"] {
        let median = report[key]["median_us"].as_f64().unwrap_or(0.0);
        assert!(median > 0.0 && report[key]["p95_us"].as_f64().unwrap() >= median, "{key}: {report}");
    }

    let bad = pinch(&["bench", "classifier", "--input-px", "16"]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("--input-px"), "{}", text(&bad.stderr));
    for threads in ["0", "100000"] {
        let bad = pinch(&["bench", "classifier", "--threads", threads]);
        assert!(!bad.status.success() && text(&bad.stderr).contains("1..=1024"), "{}", text(&bad.stderr));
    }
}
