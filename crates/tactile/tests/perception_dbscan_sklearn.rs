//! Our DBSCAN against scikit-learn's on the same clouds: equal core points and equal labels
//! (hence equal partitions of the core points, and the same resolution of contested border
//! points). Runs `tests/python/dbscan_sklearn.py`; skips with a message when Python or
//! scikit-learn is missing, unless `PINCH_REQUIRE_PYTHON=1`, where it fails.

use nalgebra::Point3;
use pinch_tactile::cloud_io::write_npy_cloud;
use pinch_tactile::dbscan::{DbscanParams, dbscan};
use pinch_tactile::sensor::Calibration;
use pinch_tactile::{Perceiver, PerceptionConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "../../../tests/support/python.rs"]
mod python;
use python::{python, python_has};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn blobs(seed: u64, n: usize, centres: &[[f32; 3]], spread: f32) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let c = centres[i % centres.len()];
            let mut q = || rng.random_range(-spread..spread);
            Point3::new(c[0] + q(), c[1] + q(), c[2] + q())
        })
        .collect()
}

/// Sampled clouds of synthetic presses: the clouds DBSCAN sees in operation.
fn pressed_clouds() -> Vec<Vec<Point3<f32>>> {
    let calib = Calibration::densetact_default();
    let perceiver = Perceiver::new(&calib, PerceptionConfig::default()).unwrap();
    let map = calib.direction_map();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    (0..4)
        .map(|k| {
            let mut depth = calib.reference_depth();
            let centres: Vec<[f32; 3]> = (0..=k)
                .map(|_| {
                    let (t, p) = (rng.random_range(0.0..1.2f32), rng.random_range(0.0..std::f32::consts::TAU));
                    [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
                })
                .collect();
            for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
                let Some(d) = map.at_index(i) else { continue };
                let near = centres.iter().map(|c| d.x * c[0] + d.y * c[1] + d.z * c[2]).fold(-1.0f32, f32::max);
                if near > 0.985 {
                    *r -= 0.004 * (near - 0.985) / 0.015 + 0.002;
                }
            }
            perceiver.perceive_depth(&depth).unwrap().points_m
        })
        .collect()
}

struct Job {
    points: Vec<Point3<f32>>,
    params: DbscanParams,
}

#[test]
fn grid_dbscan_equals_scikit_learn() {
    if !python_has(&["numpy", "sklearn"]) {
        return;
    }
    let mut jobs = Vec::new();
    for (seed, eps_mm, min_samples) in [(1u64, 0.5, 5usize), (2, 1.0, 10), (3, 1.5, 30), (4, 0.3, 2), (5, 2.0, 60)] {
        let centres = [[0.0, 0.0, 0.012], [0.004, 0.002, 0.012], [-0.003, 0.005, 0.011], [0.0, -0.006, 0.013]];
        let points = blobs(seed, 3000, &centres, 0.0025);
        jobs.push(Job { points, params: DbscanParams { eps_m: eps_mm * 1e-3, min_samples } });
    }
    for points in pressed_clouds() {
        for min_samples in [10, 30, 50] {
            jobs.push(Job { points: points.clone(), params: DbscanParams { eps_m: 0.001, min_samples } });
        }
    }
    // Far-apart groups: the grid falls back from its dense table to binary search.
    let far = blobs(9, 2000, &[[0.0, 0.0, 0.0], [5.0, 5.0, 5.0], [5.0, 0.0, -5.0]], 0.002);
    jobs.push(Job { points: far, params: DbscanParams { eps_m: 0.0006, min_samples: 4 } });
    // An integer lattice with eps = 1: distances exactly at eps everywhere.
    let lattice: Vec<Point3<f32>> =
        (0..343).map(|i| Point3::new((i % 7) as f32, ((i / 7) % 7) as f32, (i / 49) as f32)).collect();
    for min_samples in [3, 6, 7] {
        jobs.push(Job { points: lattice.clone(), params: DbscanParams { eps_m: 1.0, min_samples } });
    }

    let dir = tempfile::tempdir().unwrap();
    let manifest: Vec<serde_json::Value> = jobs
        .iter()
        .enumerate()
        .map(|(k, job)| {
            let path = dir.path().join(format!("cloud{k}.npy"));
            write_npy_cloud(&path, &job.points).unwrap();
            serde_json::json!({"cloud": path, "eps": job.params.eps_m, "min_samples": job.params.min_samples})
        })
        .collect();
    let jobs_path = dir.path().join("jobs.json");
    let results_path = dir.path().join("results.json");
    std::fs::write(&jobs_path, serde_json::to_string(&manifest).unwrap()).unwrap();
    let script = workspace_root().join("tests/python/dbscan_sklearn.py");
    let output = Command::new(python()).arg(&script).arg(&jobs_path).arg(&results_path).output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let results: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&results_path).unwrap()).unwrap();
    assert_eq!(results.len(), jobs.len());

    let mut clusters_seen = 0;
    for (k, (job, expected)) in jobs.iter().zip(&results).enumerate() {
        let ours = dbscan(&job.points, &job.params).unwrap();
        let labels: Vec<i64> = serde_json::from_value(expected["labels"].clone()).unwrap();
        let core: Vec<usize> = serde_json::from_value(expected["core"].clone()).unwrap();
        let our_core: Vec<usize> = (0..job.points.len()).filter(|&i| ours.is_core[i]).collect();
        assert_eq!(our_core, core, "job {k}: core points differ");
        let our_labels = ours.sklearn_labels();
        let differing = (0..labels.len()).filter(|&i| labels[i] != our_labels[i]).count();
        assert_eq!(differing, 0, "job {k} ({:?}): {differing} labels differ", job.params);
        clusters_seen += ours.cluster_count;
    }
    assert!(clusters_seen > 20, "the clouds exercise clustering: {clusters_seen} clusters");
}
