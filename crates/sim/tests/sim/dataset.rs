//! Dataset generation: layout, determinism, resume, and what perception sees in the presses.

use pinch_core::dataset::DatasetLayout;
use pinch_sim::dataset::{DatasetSpec, generate, plan_presses};
use pinch_tactile::sensor::{Calibration, read_depth_png_um};
use pinch_tactile::{Perceiver, PerceptionConfig};

fn spec() -> DatasetSpec {
    DatasetSpec {
        presses_per_class: 1,
        frames_per_press: 3,
        seed: 11,
        labels: vec![3, 10, 21],
        ..DatasetSpec::default()
    }
}

#[test]
fn generates_a_complete_dataset_and_resumes_only_what_is_missing() {
    let calib = Calibration::densetact_default();
    let dir = tempfile::tempdir().unwrap();
    let mut calls = 0;
    let summary = generate(dir.path(), &calib, &spec(), |_, total| {
        calls += 1;
        assert_eq!(total, 3);
    })
    .unwrap();
    assert_eq!((summary.presses, summary.reused, calls), (3, 0, 3));
    let layout = DatasetLayout::new(dir.path());
    let manifest = layout.read_manifest().unwrap();
    assert!(layout.check_files(&manifest).is_empty());
    assert!(Calibration::from_path(&dir.path().join("calibration.toml")).is_ok());

    // Perception on the last (deepest) frame of each press sees every object pressed, and on
    // every frame, the first one too, it sees a contact on both sensors: the press is recorded
    // from where the object became discernible, as the paper's was.
    let perceiver = Perceiver::new(&calib, PerceptionConfig::default()).unwrap();
    let clusters = |id: &str, sensor: &str, frame: usize| {
        let depth = read_depth_png_um(&layout.depth(id, sensor, frame)).unwrap();
        perceiver.perceive_depth(&depth).unwrap().clusters.len()
    };
    for (entry, expected) in manifest.presses.iter().zip([1usize, 1, 2]) {
        for sensor in ["right", "left"] {
            // A tilted screw can show its head and its tip as two contacts, so "at least".
            let last = clusters(&entry.id, sensor, 2);
            assert!(last >= expected, "press {} ({sensor}) shows {last} clusters", entry.id);
            for frame in 0..2 {
                assert!(
                    clusters(&entry.id, sensor, frame) > 0,
                    "press {} ({sensor}) frame {frame} shows nothing",
                    entry.id
                );
            }
        }
        let depths = layout.read_press(&entry.id).unwrap().press_depths_m;
        assert!(depths[0] > 0.003 && depths.windows(2).all(|w| w[0] < w[1]), "{depths:?}");
    }

    // An interrupted run: one press lost its metadata (written last), so only it is redone.
    let victim = &manifest.presses[1].id;
    let before = std::fs::read(layout.depth(victim, "right", 1)).unwrap();
    std::fs::remove_file(layout.press_meta(victim)).unwrap();
    let resumed = generate(dir.path(), &calib, &spec(), |_, _| {}).unwrap();
    assert_eq!(resumed.reused, 2);
    assert_eq!(
        std::fs::read(layout.depth(victim, "right", 1)).unwrap(),
        before,
        "the same seed renders the same frame"
    );

    let other = DatasetSpec { seed: 12, ..spec() };
    let err = generate(dir.path(), &calib, &other, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("another spec"), "{err}");
}

#[test]
fn press_plans_are_deterministic_and_cover_every_class() {
    let all = DatasetSpec { presses_per_class: 2, ..DatasetSpec::default() };
    let plans = plan_presses(&all);
    assert_eq!(plans.len(), 44);
    assert_eq!(plans, plan_presses(&all));
    let seeds: std::collections::HashSet<u64> = plans.iter().map(|p| p.seed).collect();
    assert_eq!(seeds.len(), 44, "every press has its own seed");
    let bad = DatasetSpec { labels: vec![23], ..spec() };
    let dir = tempfile::tempdir().unwrap();
    let err = generate(dir.path(), &Calibration::densetact_default(), &bad, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("label 23"), "{err}");
}

#[test]
fn a_bad_spec_is_refused_before_anything_is_written() {
    let calib = Calibration::densetact_default();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let cases = [
        (DatasetSpec { labels: vec![3, 3], ..spec() }, "label 3 is listed twice"),
        (DatasetSpec { labels: vec![3, 99], ..spec() }, "label 99 is not a class"),
        (DatasetSpec { frames_per_press: usize::MAX, ..spec() }, "at most 10000"),
        (DatasetSpec { final_depth_m: (0.002, 0.0025), ..spec() }, "deeper than perception's 0.003 m threshold"),
        (DatasetSpec { final_depth_m: (0.006, 0.005), ..spec() }, "must be ordered"),
    ];
    for (spec, expected) in cases {
        let err = generate(&out, &calib, &spec, |_, _| {}).unwrap_err().to_string();
        assert!(err.contains(expected), "{err}");
        assert!(!out.exists(), "{expected}: nothing written");
    }
}
