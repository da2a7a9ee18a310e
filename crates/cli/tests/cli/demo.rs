//! `pinch demo`: the whole pipeline on the simulated cell with the shipped model, checked on its
//! records (legal transitions, terminal states, outcomes against the simulator's truth), its
//! resume, and its refusals of bad input before any motion.

use crate::common::*;
use pinch_pipeline::harvest::class_of_held;
use pinch_pipeline::{AttemptRecord, Outcome, State, read_records};
use std::path::Path;

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/classifier.safetensors");
const PILE: &str = "3:15,6:15,8:15,1:15,5:15,7:15";

fn demo(out: &Path, extra: &[&str]) -> std::process::Output {
    let out = out.to_str().unwrap();
    let mut args = vec!["demo", "--objects", PILE, "--out", out, "--model", MODEL];
    args.extend_from_slice(extra);
    pinch(&args)
}

fn records(out: &Path) -> Vec<AttemptRecord> {
    read_records(&out.join("records.jsonl")).unwrap().1
}

/// Labels of the objects an attempt let go over the bins (all bins lie 0.15 m or more beside the
/// bowl's centre, along +x), and of those that left the bowl elsewhere (knocked over the rim).
fn left_bowl_labels(record: &AttemptRecord) -> (Vec<u8>, Vec<u8>) {
    let (mut binned, mut knocked) = (vec![], vec![]);
    for object in record.backend["left_bowl"].as_array().unwrap() {
        let label = object["label"].as_u64().unwrap() as u8;
        let x = object["position_w"][0].as_f64().unwrap();
        if x >= 0.12 { binned.push(label) } else { knocked.push(label) }
    }
    binned.sort_unstable();
    (binned, knocked)
}

fn assert_follows_the_paper(record: &AttemptRecord) {
    for pair in record.states.windows(2) {
        assert!(pair[0].state.may_go_to(pair[1].state), "attempt {}: {:?}", record.attempt, record.states);
    }
    let last = record.states.last().unwrap().state;
    let expected_last: &[State] = match record.outcome {
        Outcome::Sorted { .. } => &[State::Sort],
        Outcome::GraspFailed => &[State::Grasp],
        // Released as classified, or after a singulation that left nothing held.
        Outcome::Rejected { .. } => &[State::Classification, State::Singulate],
        Outcome::LostInControl => &[State::Control],
        Outcome::ControlDidNotConverge => &[State::Classification],
        Outcome::SafeStop { .. } => &[State::SafeStop],
    };
    assert!(expected_last.contains(&last), "attempt {} ends in the state of its outcome: {last:?}", record.attempt);
    let singulated = record.states.iter().filter(|v| v.state == State::Singulate).count();
    assert!(singulated == record.singulations && singulated <= 1, "attempt {}: one try by default", record.attempt);
}

/// What the simulator did matches the record: a sorted attempt let exactly the held objects go
/// over the bins; any other outcome let nothing go there (what it held fell back into the bowl;
/// a neighbour may have been knocked over the rim).
fn assert_matches_ground_truth(record: &AttemptRecord) {
    let mut held = record.ground_truth_labels.clone().unwrap_or_default();
    held.sort_unstable();
    let (binned, _knocked) = left_bowl_labels(record);
    match record.outcome {
        Outcome::Sorted { .. } => {
            assert_eq!(binned, held, "attempt {}", record.attempt);
            // The pile's longest screw, #10-24 × 1/2 in, is 16 mm from its head's top to its tip.
            let extent = record.pinch_extent_m.filter(|e| (0.0..0.020).contains(e));
            assert!(
                held.len() > 1 || extent.is_some(),
                "attempt {}: extent {:?}",
                record.attempt,
                record.pinch_extent_m
            );
        }
        Outcome::SafeStop { ref reason } => panic!("attempt {} stopped: {reason}", record.attempt),
        _ => assert!(binned.is_empty(), "attempt {}: {:?}", record.attempt, record.backend),
    }
    if let (Some(right), Some(both)) = (&record.prediction_right_only, &record.prediction_both) {
        assert!((0.0..=1.0).contains(&right.confidence) && (0.0..=1.0).contains(&both.confidence));
        assert!(record.prediction.as_ref() == Some(both), "the default acts on both fingertips");
        for p in [right, both] {
            assert_eq!(p.probabilities.len(), 22, "attempt {}: every class's probability", record.attempt);
            assert!((p.probabilities.values().sum::<f32>() - 1.0).abs() < 1e-3);
            assert_eq!(p.probabilities.get(&p.label), Some(&p.confidence));
            assert!(p.best_except(p.label).is_some_and(|(_, q)| q <= p.confidence));
        }
    }
}

#[test]
fn a_short_run_records_legal_attempts_that_match_the_simulator_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = demo(dir.path(), &["--attempts", "2", "--seed", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let first = records(dir.path());
    assert_eq!(first.len(), 2);
    first.iter().for_each(assert_follows_the_paper);
    first.iter().for_each(assert_matches_ground_truth);
    assert!(first.iter().any(|r| r.grasp_sensed == Some(true)), "two attempts on a full bowl grasp something");
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("| attempts | 2 | 225 | 225 |"), "{report}");

    let resumed = demo(dir.path(), &["--attempts", "3", "--seed", "2", "--resume", "--json"]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    let summary: serde_json::Value = serde_json::from_slice(&resumed.stdout).expect("--json prints the report as JSON");
    assert_eq!(summary["attempts"], 3);
    assert!(summary["both"]["confusion"].is_array(), "{summary}");
    let all = records(dir.path());
    assert_eq!(all.iter().map(|r| r.attempt).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(&all[..2], &first[..], "resuming keeps the finished records as they were");
    assert_follows_the_paper(&all[2]);
    assert_matches_ground_truth(&all[2]);

    let other = demo(dir.path(), &["--attempts", "4", "--seed", "5", "--resume"]);
    assert!(!other.status.success());
    assert!(stderr(&other).contains("different configuration"), "{}", stderr(&other));
    assert_eq!(records(dir.path()).len(), 3, "a refused resume leaves the records alone");
    let config = dir.path().join("deeper.toml");
    std::fs::write(&config, "[grasp]\ngrasp_depth_m = 0.006\n").unwrap();
    let tuned = demo(dir.path(), &["--attempts", "4", "--seed", "2", "--resume", "--config", config.to_str().unwrap()]);
    assert!(!tuned.status.success(), "other cell parameters do not resume these records");
    assert!(stderr(&tuned).contains("different configuration"), "{}", stderr(&tuned));
    assert_eq!(records(dir.path()).len(), 3);
    let released = demo(dir.path(), &["--attempts", "4", "--seed", "2", "--resume", "--no-singulation"]);
    assert!(!released.status.success(), "records that singulate do not resume without it");
    assert!(stderr(&released).contains("different configuration"), "{}", stderr(&released));

    // The saved classification frames become an in-hand dataset labelled by the ground truth.
    let inhand = dir.path().join("inhand");
    let harvest =
        pinch(&["dataset", "from-run", "--run", dir.path().to_str().unwrap(), "--out", inhand.to_str().unwrap()]);
    let classified: Vec<&AttemptRecord> = all.iter().filter(|r| !r.frames.is_empty()).collect();
    assert!(!classified.is_empty(), "seed 2 classifies within three attempts: {all:?}");
    assert!(harvest.status.success(), "{}", stderr(&harvest));
    let manifest = pinch_core::dataset::DatasetLayout::new(&inhand).read_manifest().unwrap();
    let got: Vec<(String, u8)> = manifest.presses.iter().map(|p| (p.id.clone(), p.label)).collect();
    let want: Vec<(String, u8)> = classified
        .iter()
        .map(|r| (format!("attempt{:04}", r.attempt), class_of_held(r.ground_truth_labels.as_deref().unwrap())))
        .collect();
    assert_eq!(got, want);
    let again =
        pinch(&["dataset", "from-run", "--run", dir.path().to_str().unwrap(), "--out", inhand.to_str().unwrap()]);
    assert!(!again.status.success() && stderr(&again).contains("already exists"), "{}", stderr(&again));

    // Weighted 2× in a merge, as for fine-tuning; the merge is a complete dataset.
    let mix = dir.path().join("mix");
    let source = format!("{}:2", inhand.display());
    let merged = pinch(&["dataset", "merge", "--out", mix.to_str().unwrap(), &source]);
    assert!(merged.status.success(), "{}", stderr(&merged));
    let mixed = pinch_core::dataset::DatasetLayout::new(&mix).read_manifest().unwrap();
    assert_eq!(mixed.presses.len(), 2 * manifest.presses.len());
    let stats = pinch(&["dataset", "stats", mix.to_str().unwrap()]);
    assert!(stats.status.success(), "{}", stderr(&stats));
    let bad = pinch(&[
        "dataset",
        "merge",
        "--out",
        dir.path().join("mix2").to_str().unwrap(),
        &format!("{}:0", inhand.display()),
    ]);
    assert!(!bad.status.success() && stderr(&bad).contains("copies must be in 1..=1000"), "{}", stderr(&bad));
}

#[test]
fn bad_input_is_refused_before_any_motion() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.safetensors");
    let out = pinch(&["demo", "--model", missing.to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--model") && stderr(&out).contains("none"), "{}", stderr(&out));

    let wrong = dir.path().join("wrong.safetensors");
    std::fs::copy(MODEL, &wrong).unwrap();
    let meta = std::fs::read_to_string(Path::new(MODEL).with_extension("json")).unwrap();
    let mut meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    meta["net"]["num_classes"] = serde_json::json!(21);
    std::fs::write(wrong.with_extension("json"), meta.to_string()).unwrap();
    let out = pinch(&["demo", "--model", wrong.to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("wrong.json"), "{}", stderr(&out));

    let file = dir.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    let out = demo(&file, &[]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--out"), "{}", stderr(&out));

    let out = demo(&dir.path().join("fresh"), &["--resume"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--resume"), "{}", stderr(&out));
    assert!(!stderr(&out).contains("dropping the pile"), "refused before the pile was built");

    let refused = [
        ("[world]\nseed = 3\n", "`world.seed` is set by --seed"),
        ("[grasp]\ngrasp_depht_m = 0.002\n", "grasp_depht_m"),
        ("contact_stop_force_n = -1.0\n", "`contact_stop_force_n` must be a positive force"),
        ("[world.gel]\nfriction = -0.5\n", "friction"),
        ("[world]\nactive_margin_m = -0.01\n", "`active_margin_m` must be finite and ≥ 0, got -0.01"),
        ("[singulation]\nopen_by_m = 0.5\n", "singulation: `open_by_m` must be a length in metres"),
        ("plane_max_extent_m = -0.002\n", "`plane_max_extent_m` must be a length ≥ 0 in metres"),
        ("plane_max_extent_m = nan\n", "`plane_max_extent_m` must be a length ≥ 0 in metres"),
    ];
    for (text, expected) in refused {
        let config = dir.path().join("cell.toml");
        std::fs::write(&config, text).unwrap();
        let out = demo(&dir.path().join("tuned"), &["--config", config.to_str().unwrap()]);
        assert!(!out.status.success(), "{text}");
        assert!(stderr(&out).contains(expected), "{text}: {}", stderr(&out));
        assert!(stderr(&out).contains("cell.toml"), "the error names the file: {}", stderr(&out));
        assert!(!stderr(&out).contains("dropping the pile"), "refused before the pile was built");
    }
}
