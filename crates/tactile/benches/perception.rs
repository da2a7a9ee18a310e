//! Perception timings on one core: the full frame (640×640 radial depth → clusters, PCA, p_obj),
//! the same with the pieces of a contact joined (`join_pieces`), the label image, and DBSCAN
//! alone on the 5000-point sampled cloud.
//!
//! `cargo bench -p pinch-tactile --bench perception`. Set `PINCH_EXPORT_CLOUDS=DIR` to also write
//! the frames' clouds and the sampled clouds as `.npy` for `benches/perception_sklearn.py`, which
//! times the paper's Python pipeline on the same data. The frames are indentations drawn into the
//! reference sphere (1–4 round or elongated objects); `pinch bench perception` times the same step
//! on presses rendered by `pinch-sim`.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use pinch_core::RadialDepth;
use pinch_tactile::dbscan::dbscan;
use pinch_tactile::sensor::Calibration;
use pinch_tactile::{Perceiver, PerceptionConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Presses of 1–4 round or elongated objects, drawn as indentations of the reference sphere.
fn presses(calib: &Calibration, count: usize) -> Vec<RadialDepth> {
    let map = calib.direction_map();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    (0..count)
        .map(|k| {
            let mut depth = calib.reference_depth();
            let objects: Vec<(Vector3<f32>, Vector3<f32>, f32)> = (0..=k % 4)
                .map(|_| {
                    let (t, p) = (rng.random_range(0.0..1.0f32), rng.random_range(0.0..std::f32::consts::TAU));
                    let a = Vector3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
                    let b =
                        (a + Vector3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), 0.0)).normalize();
                    (a, b, rng.random_range(0.06..0.2f32))
                })
                .collect();
            for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
                let Some(d) = map.at_index(i) else { continue };
                for (a, b, width) in &objects {
                    let t = ((d - a).dot(&(b - a)) / (b - a).norm_squared().max(1e-9)).clamp(0.0, 1.0);
                    let gap = (d - (a + (b - a) * t)).norm();
                    if gap < *width {
                        *r = r.min(0.0155 - 0.005 * (1.0 - gap / width));
                    }
                }
            }
            depth
        })
        .collect()
}

/// The layout `benches/perception_sklearn.py` reads (as `pinch bench perception --export` writes it,
/// less the timings, which criterion prints).
fn export(
    dir: &std::path::Path,
    calib: &Calibration,
    frames: &[RadialDepth],
    perceptions: &[pinch_tactile::Perception],
) {
    use pinch_tactile::cloud_io::write_npy_cloud;
    std::fs::create_dir_all(dir).unwrap();
    let width = calib.width();
    for (k, (frame, p)) in frames.iter().zip(perceptions).enumerate() {
        let (cloud, pixels) = pinch_tactile::sensor::depth_to_cloud(&calib.direction_map(), frame).unwrap();
        write_npy_cloud(&dir.join(format!("cloud{k}.npy")), &cloud.points_m).unwrap();
        let uv: Vec<nalgebra::Point3<f32>> =
            pixels.iter().map(|&i| nalgebra::Point3::new((i % width) as f32, (i / width) as f32, 0.0)).collect();
        write_npy_cloud(&dir.join(format!("pixels{k}.npy")), &uv).unwrap();
        write_npy_cloud(&dir.join(format!("sampled{k}.npy")), &p.points_m).unwrap();
    }
    let json = serde_json::json!({"frames": frames.len(), "config": PerceptionConfig::default(), "gel_radius_m": calib.radius_m()});
    std::fs::write(dir.join("rust.json"), serde_json::to_string_pretty(&json).unwrap()).unwrap();
}

fn bench(c: &mut Criterion) {
    let calib = Calibration::densetact_default();
    let perceiver = Perceiver::new(&calib, PerceptionConfig::default()).unwrap();
    let frames = presses(&calib, 8);
    let perceptions: Vec<_> = frames.iter().map(|f| perceiver.perceive_depth(f).unwrap()).collect();
    if let Ok(dir) = std::env::var("PINCH_EXPORT_CLOUDS") {
        export(std::path::Path::new(&dir), &calib, &frames, &perceptions);
    }
    let mut group = c.benchmark_group("perception");
    let joining_config =
        PerceptionConfig { join_pieces: Some(pinch_tactile::PieceJoin::default()), ..PerceptionConfig::default() };
    let joining = Perceiver::new(&calib, joining_config).unwrap();
    let measuring = Perceiver::new(&calib, PerceptionConfig { measure_full_region: true, ..joining_config }).unwrap();
    for (name, full_frame) in [
        ("full_frame_640x640", &perceiver),
        ("full_frame_640x640_join_pieces", &joining),
        ("full_frame_640x640_join_pieces_full_region", &measuring),
    ] {
        group.bench_function(name, |b| {
            let mut k = 0;
            b.iter(|| {
                k = (k + 1) % frames.len();
                black_box(full_frame.perceive_depth(&frames[k]).unwrap())
            })
        });
    }
    group.bench_function("label_image_640x640", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % frames.len();
            black_box(perceiver.label_image(&frames[k], &perceptions[k]).unwrap())
        })
    });
    let params = PerceptionConfig::default().dbscan;
    group.bench_function("dbscan_5000_points", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % perceptions.len();
            black_box(dbscan(&perceptions[k].points_m, &params).unwrap())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
