//! Physics world benchmarks: one rapier step of the freshly settled default pile (450 objects,
//! every one dynamic, the gripper above the bowl), and one complete grasp attempt.

use criterion::{Criterion, criterion_group, criterion_main};
use pinch_sim::world::{AttemptConfig, AttemptTools, SimWorld, WorldConfig, run_attempt};
use pinch_tactile::sensor::Calibration;
use std::time::Duration;

fn default_world() -> SimWorld {
    SimWorld::new(WorldConfig::default(), Calibration::densetact_default()).expect("default world")
}

fn physics_step(c: &mut Criterion) {
    let mut world = default_world();
    world.set_all_dynamic();
    let mut group = c.benchmark_group("world");
    group.sample_size(20).measurement_time(Duration::from_secs(10));
    group.bench_function("rapier_step_default_pile_all_dynamic", |b| b.iter(|| world.step_physics_only()));
    group.finish();
}

fn attempt(c: &mut Criterion) {
    let mut world = default_world();
    let config = AttemptConfig::default();
    let tools = AttemptTools::new(&world, &config).expect("tools");
    let mut index = 0;
    let mut group = c.benchmark_group("world");
    group.sample_size(10).measurement_time(Duration::from_secs(60));
    group.bench_function("grasp_attempt_default_pile", |b| {
        b.iter(|| {
            index += 1;
            run_attempt(&mut world, &tools, &config, index, None).expect("attempt")
        })
    });
    group.finish();
}

criterion_group!(benches, physics_step, attempt);
criterion_main!(benches);
