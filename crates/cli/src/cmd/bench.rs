//! `pinch bench …`: timings of pinch's hot paths on simulated data, one subcommand per path.
//!
//! `pinch bench perception` times the perception step (paper §III-B) on one core: the full frame
//! from a 640×640 radial depth image to clusters, PCA and `p_obj`, on presses of one to four
//! catalogue objects rendered by `pinch-sim`, and DBSCAN alone on the sampled clouds. With
//! `--export DIR` it writes those frames' clouds as `.npy` and its own timings as JSON, for
//! `benches/perception_sklearn.py`, which times the paper's Python pipeline on the same data.
//!
//! `pinch bench world` times the physics world (paper §III-C's cell in rapier3d) on a rayon pool of
//! `--threads` threads, the pool rapier's parallel step runs on: complete grasp attempts on the
//! settled pile (look, approach, close by touch, the 2 s hold, lift, sense), then one rapier step
//! of the pile with every object dynamic.
//!
//! `pinch bench classifier` times the classifier network (paper §III-E.3, ResNet18 with a
//! 5-channel stem) on burn's flex CPU backend, on a rayon pool of `--threads` threads: inference
//! at batch 1 and 8 and one Adam training step at batch 8. `benches/classifier_torch.py` runs it
//! and times the same network in PyTorch in the same run, for the comparison.

use anyhow::Context;
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use pinch_classify::preprocess::MAX_OUTPUT_PX;
use pinch_pipeline::stats::median_of_sorted;
use pinch_sim::tactile::{PlacedObject, RenderOptions, press_to_depth, render};
use pinch_tactile::cloud_io::{npy_bytes, write_atomic};
use pinch_tactile::dbscan::dbscan;
use pinch_tactile::sensor::{Calibration, depth_to_cloud};
use pinch_tactile::{Perceiver, PerceptionConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(clap::Subcommand)]
enum BenchCommand {
    /// Time the full perception frame (depth image → clusters, PCA, p_obj) on rendered presses.
    Perception {
        /// Distinct rendered presses (1–4 objects each, cycling).
        #[arg(long, default_value_t = 24)]
        frames: usize,
        /// Timed perception calls (cycling over the frames).
        #[arg(long, default_value_t = 2000)]
        iterations: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Perception config (TOML); absent keys keep the paper's defaults.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write each frame's cloud (`cloud<k>.npy`, N×3 float32, metres), its pixels
        /// (`pixels<k>.npy`, N×3: u, v, 0), the sampled 5000-point clouds (`sampled<k>.npy`) and
        /// `rust.json` (these timings and the config) into this folder.
        #[arg(long)]
        export: Option<PathBuf>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Time the physics world: grasp attempts on the settled pile, and one rapier step of it.
    World {
        /// Threads of the rayon pool rapier's step runs on (default: `RAYON_NUM_THREADS`, else one
        /// per logical CPU).
        #[arg(long)]
        threads: Option<usize>,
        /// Timed grasp attempts (grasp only, no in-hand control).
        #[arg(long, default_value_t = 3)]
        attempts: usize,
        /// Timed rapier steps of the pile with every object dynamic, after the attempts.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        #[command(flatten)]
        pile: super::sim::PileArgs,
        #[arg(long)]
        json: bool,
    },
    /// Time the classifier network: inference at batch 1 and 8, one Adam step at batch 8.
    Classifier {
        /// Threads of the rayon pool the flex backend runs on.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Side of the square 5-channel input, pixels (the paper's 300; the `cpu` config's 96).
        #[arg(long, default_value_t = 300)]
        input_px: usize,
        /// Timed inference calls at each batch size.
        #[arg(long, default_value_t = 20)]
        iterations: usize,
        /// Timed training steps.
        #[arg(long, default_value_t = 5)]
        train_steps: usize,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Perception { frames, iterations, seed, config, export, json } => {
            perception(frames, iterations, seed, config, export, json)
        }
        BenchCommand::World { threads, attempts, steps, pile, json } => {
            let run = WorldRun { threads, attempts, steps, seed: pile.seed };
            world(&run, pile.pile()?, json)
        }
        BenchCommand::Classifier { threads, input_px, iterations, train_steps, json } => {
            let run = ClassifierRun { threads, input_px, iterations, train_steps };
            classifier(&run, json)
        }
    }
}

/// Median, 95th percentile and mean of timings, microseconds.
#[derive(Serialize)]
struct Timing {
    median_us: f64,
    p95_us: f64,
    mean_us: f64,
    frames_per_s: f64,
}

impl Timing {
    fn of(mut samples_us: Vec<f64>) -> Self {
        samples_us.sort_by(f64::total_cmp);
        let at = |q: f64| samples_us[((q * (samples_us.len() - 1) as f64).round() as usize).min(samples_us.len() - 1)];
        let mean_us = samples_us.iter().sum::<f64>() / samples_us.len() as f64;
        let median_us = median_of_sorted(&samples_us).unwrap_or(f64::NAN);
        Self { median_us, p95_us: at(0.95), mean_us, frames_per_s: 1e6 / median_us }
    }
}

#[derive(Serialize)]
struct Report {
    frames: usize,
    objects_per_frame: Vec<usize>,
    mean_sampled_points: f64,
    full_frame: Timing,
    dbscan_alone: Timing,
    config: PerceptionConfig,
}

fn perception(
    frames: usize,
    iterations: usize,
    seed: u64,
    config: Option<PathBuf>,
    export: Option<PathBuf>,
    json: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(frames > 0 && iterations > 0, "--frames and --iterations must be at least 1");
    let calib = Calibration::densetact_default();
    let config = match &config {
        Some(path) => PerceptionConfig::from_path(path).with_context(|| format!("--config {}", path.display()))?,
        None => PerceptionConfig::default(),
    };
    let perceiver = Perceiver::new(&calib, config)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut depths, mut objects_per_frame) = (Vec::new(), Vec::new());
    for k in 0..frames {
        let objects = random_press(&calib, &mut rng, 1 + k % 4)?;
        objects_per_frame.push(objects.len());
        depths.push(render(&calib, &objects, &RenderOptions { seed: seed ^ k as u64, ..Default::default() })?.depth);
    }
    let perceptions: Vec<_> = depths.iter().map(|d| perceiver.perceive_depth(d)).collect::<Result<_, _>>()?;
    let full_frame = timed(iterations, |i| {
        std::hint::black_box(perceiver.perceive_depth(&depths[i % frames]).expect("perceived once already"));
    });
    let dbscan_alone = timed(iterations, |i| {
        std::hint::black_box(dbscan(&perceptions[i % frames].points_m, &config.dbscan).expect("ran once already"));
    });
    let mean_sampled_points = perceptions.iter().map(|p| p.points_m.len()).sum::<usize>() as f64 / frames as f64;
    let report = Report { frames, objects_per_frame, mean_sampled_points, full_frame, dbscan_alone, config };
    if let Some(dir) = &export {
        export_frames(dir, &calib, &depths, &perceptions, &report)?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let line = |name: &str, t: &Timing| {
            println!(
                "{name}: median {:.1} µs, p95 {:.1} µs, mean {:.1} µs, {:.0} frames/s",
                t.median_us, t.p95_us, t.mean_us, t.frames_per_s
            )
        };
        println!("perception on one core, {frames} rendered presses (1–4 objects), {iterations} calls each:");
        println!("  options beyond the paper: {}", beyond_the_paper(&report.config));
        line("  full frame 640×640 → clusters, PCA, p_obj", &report.full_frame);
        line(&format!("  DBSCAN alone on the sampled cloud ({mean_sampled_points:.0} points)"), &report.dbscan_alone);
    }
    Ok(())
}

/// The perception options beyond the paper that `config` turns on, so that timings of different
/// configurations are never read as one.
fn beyond_the_paper(config: &PerceptionConfig) -> String {
    let join = config.join_pieces.map(|rule| {
        if rule.noise_pieces { "join_pieces (with noise pieces)" } else { "join_pieces (without noise pieces)" }
    });
    let region = config.measure_full_region.then_some("measure_full_region");
    let on: Vec<&str> = join.into_iter().chain(region).collect();
    if on.is_empty() { "none (the paper's pipeline)".to_owned() } else { on.join(", ") }
}

#[derive(Clone, Copy, Serialize)]
struct WorldRun {
    threads: Option<usize>,
    attempts: usize,
    steps: usize,
    seed: u64,
}

#[derive(Serialize)]
struct WorldReport {
    run: WorldRun,
    pile: String,
    /// Threads of the pool the timings ran on, as rayon reports it from inside.
    pool_threads: usize,
    /// Building the world: its checks, the drop of the pile and the settle.
    build_wall_s: f64,
    attempts: Vec<AttemptTiming>,
    median_attempt_wall_s: f64,
    /// Objects in the bowl when the rapier step was timed, every one of them dynamic.
    step_objects: usize,
    rapier_step_all_dynamic: StepTiming,
}

#[derive(Serialize)]
struct AttemptTiming {
    wall_s: f64,
    simulated_s: f64,
    rapier_steps: u64,
    /// Wall time per rapier step of the attempt (everything else in it included), microseconds.
    wall_per_rapier_step_us: f64,
}

impl From<&pinch_sim::world::AttemptOutcome> for AttemptTiming {
    fn from(o: &pinch_sim::world::AttemptOutcome) -> Self {
        Self {
            wall_s: o.wall_time_s,
            simulated_s: o.sim_time_s,
            rapier_steps: o.physics_steps,
            wall_per_rapier_step_us: o.wall_time_s * 1e6 / o.physics_steps.max(1) as f64,
        }
    }
}

/// [`Timing`] of a physics step: steps, not frames, per second.
#[derive(Serialize)]
struct StepTiming {
    median_us: f64,
    p95_us: f64,
    mean_us: f64,
    steps_per_s: f64,
}

impl From<Timing> for StepTiming {
    fn from(t: Timing) -> Self {
        Self { median_us: t.median_us, p95_us: t.p95_us, mean_us: t.mean_us, steps_per_s: t.frames_per_s }
    }
}

/// The most threads a benchmark pool may have. Each one is a spawned OS thread with its own
/// stack; far beyond the cores, a pool measures the scheduler, and 100 000 of them took minutes
/// to start before the first timed call.
const MAX_THREADS: usize = 1024;

fn check_threads(threads: usize) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=MAX_THREADS).contains(&threads),
        "--threads must be in 1..={MAX_THREADS} (this machine has {} logical CPUs), got {threads}",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    Ok(())
}

fn world(run: &WorldRun, pile: pinch_sim::world::PileSpec, json: bool) -> anyhow::Result<()> {
    if let Some(threads) = run.threads {
        check_threads(threads)?;
    }
    anyhow::ensure!(run.attempts > 0, "--attempts must be at least 1");
    anyhow::ensure!(run.steps > 0, "--steps must be at least 1");
    let report = super::worker_pool(run.threads)?.install(|| time_world(run, pile))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_world_report(&report);
    }
    Ok(())
}

/// The timings of [`world`], on the current rayon pool.
fn time_world(run: &WorldRun, pile: pinch_sim::world::PileSpec) -> anyhow::Result<WorldReport> {
    use pinch_sim::world::{AttemptConfig, AttemptTools, SimWorld, WorldConfig, run_attempt};
    let config = WorldConfig { seed: run.seed, pile: pile.clone(), ..WorldConfig::default() };
    let started = Instant::now();
    let mut world = SimWorld::new(config, Calibration::densetact_default()).context("building the world")?;
    let build_wall_s = started.elapsed().as_secs_f64();
    let attempt = AttemptConfig { run_inhand: false, ..AttemptConfig::default() };
    let tools = AttemptTools::new(&world, &attempt).context("the attempts' perception and controller")?;
    let mut attempts = Vec::with_capacity(run.attempts);
    for i in 0..run.attempts {
        anyhow::ensure!(world.remaining().next().is_some(), "--objects: the bowl is empty after {i} attempts");
        let outcome = run_attempt(&mut world, &tools, &attempt, i, None).with_context(|| format!("attempt {i}"))?;
        attempts.push(AttemptTiming::from(&outcome));
    }
    world.set_all_dynamic();
    let rapier_step_all_dynamic = timed(run.steps, |_| world.step_physics_only()).into();
    let mut walls: Vec<f64> = attempts.iter().map(|a| a.wall_s).collect();
    walls.sort_by(f64::total_cmp);
    Ok(WorldReport {
        run: *run,
        pile: pile.to_string(),
        pool_threads: rayon::current_num_threads(),
        build_wall_s,
        median_attempt_wall_s: median_of_sorted(&walls).unwrap_or(f64::NAN),
        attempts,
        step_objects: world.remaining().count(),
        rapier_step_all_dynamic,
    })
}

fn print_world_report(r: &WorldReport) {
    println!("physics world on {} thread(s), pile {} (seed {}):", r.pool_threads, r.pile, r.run.seed);
    println!("  building the world (drop and settle): {:.1} s wall", r.build_wall_s);
    for (i, a) in r.attempts.iter().enumerate() {
        println!(
            "  grasp attempt {i}: {:.2} s wall, {:.2} s simulated, {} rapier steps ({:.0} µs of wall time each)",
            a.wall_s, a.simulated_s, a.rapier_steps, a.wall_per_rapier_step_us
        );
    }
    println!("  grasp attempt: median {:.2} s wall", r.median_attempt_wall_s);
    let t = &r.rapier_step_all_dynamic;
    println!(
        "  rapier step, all {} objects dynamic: median {:.0} µs, p95 {:.0} µs, mean {:.0} µs",
        r.step_objects, t.median_us, t.p95_us, t.mean_us
    );
}

#[derive(Clone, Copy, Serialize)]
struct ClassifierRun {
    threads: usize,
    input_px: usize,
    iterations: usize,
    train_steps: usize,
}

#[derive(Serialize)]
struct ClassifierReport {
    run: ClassifierRun,
    /// Threads of the pool the timings ran on, as rayon reports it from inside.
    pool_threads: usize,
    inference_batch_1: Timing,
    inference_batch_8: Timing,
    adam_step_batch_8: Timing,
}

fn classifier(run: &ClassifierRun, json: bool) -> anyhow::Result<()> {
    check_threads(run.threads)?;
    anyhow::ensure!(run.iterations > 0 && run.train_steps > 0, "--iterations and --train-steps must be at least 1");
    // The stem, the max-pool and three stride-2 stages divide the side by 32.
    anyhow::ensure!(
        (32..=MAX_OUTPUT_PX).contains(&run.input_px),
        "--input-px must be in 32..={MAX_OUTPUT_PX} (the network divides it by 32), got {}",
        run.input_px
    );
    let report = super::worker_pool(Some(run.threads))?.install(|| time_network(run));
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let ms = |t: &Timing| format!("median {:.1} ms, p95 {:.1} ms", t.median_us / 1e3, t.p95_us / 1e3);
        println!("classifier network 5×{0}×{0} on burn-flex, {1} thread(s):", run.input_px, run.threads);
        println!("  inference batch 1: {}", ms(&report.inference_batch_1));
        println!("  inference batch 8: {}", ms(&report.inference_batch_8));
        println!("  Adam step batch 8: {}", ms(&report.adam_step_batch_8));
    }
    Ok(())
}

/// Runs `f(0)` once untimed (allocations, kernel selection), then times `f(i)` for `i` in
/// `0..n`, microseconds.
fn timed(n: usize, mut f: impl FnMut(usize)) -> Timing {
    f(0);
    Timing::of(
        (0..n)
            .map(|i| {
                let start = Instant::now();
                f(i);
                start.elapsed().as_secs_f64() * 1e6
            })
            .collect(),
    )
}

fn time_network(run: &ClassifierRun) -> ClassifierReport {
    use burn::prelude::*;
    use pinch_classify::train::{optimizer, train_step};
    use pinch_classify::{ClassifierNet, NetConfig, TrainConfig};
    let input = |batch: usize, device: &Device| -> Tensor<4> {
        Tensor::random([batch, 5, run.input_px, run.input_px], burn::tensor::Distribution::Normal(0.0, 1.0), device)
    };
    let device = Device::flex();
    let net = ClassifierNet::new(&NetConfig::default(), &device).valid();
    let infer = |batch: usize| {
        let x = input(batch, &device);
        timed(run.iterations, |_| {
            std::hint::black_box(net.forward(x.clone()).into_data());
        })
    };
    let (inference_batch_1, inference_batch_8) = (infer(1), infer(8));

    let device = Device::flex().autodiff();
    let config = TrainConfig::paper();
    let mut net = Some(ClassifierNet::new(&NetConfig::default(), &device));
    let mut adam = optimizer(&config);
    let x = input(8, &device);
    let targets = Tensor::<1, Int>::from_data(TensorData::new((0..8i64).collect::<Vec<_>>(), [8]), &device);
    let adam_step_batch_8 = timed(run.train_steps, |_| {
        let taken = net.take().expect("the network is put back after every step");
        let (next, _loss) = train_step(taken, &mut adam, x.clone(), targets.clone(), config.learning_rate);
        net = Some(next);
    });
    ClassifierReport {
        run: *run,
        pool_threads: rayon::current_num_threads(),
        inference_batch_1,
        inference_batch_8,
        adam_step_batch_8,
    }
}

/// `count` random catalogue objects lying flat on the gel cap (θ ≤ 50°), each pressed 3.5–5.5 mm.
fn random_press(calib: &Calibration, rng: &mut ChaCha8Rng, count: usize) -> anyhow::Result<Vec<PlacedObject>> {
    let mut objects = Vec::with_capacity(count);
    while objects.len() < count {
        let label = rng.random_range(1..=20u8);
        let half_z = pinch_sim::objects::object(label)?.half_extents_m[2];
        let at_apex = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, calib.radius_m() + half_z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(0.0..std::f64::consts::PI)),
        );
        let Ok(pressed) =
            press_to_depth(calib, &[PlacedObject { label, pose_tip: at_apex }], rng.random_range(0.0035..0.0055))
        else {
            continue;
        };
        let (theta, phi) = (rng.random_range(0.0..50f64.to_radians()), rng.random_range(0.0..std::f64::consts::TAU));
        let dir = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        let tilt = Rotation3::rotation_between(&Vector3::z(), &dir).unwrap_or_else(Rotation3::identity);
        objects.push(PlacedObject {
            label,
            pose_tip: Isometry3::from_parts(Default::default(), tilt.into()) * pressed[0].pose_tip,
        });
    }
    Ok(objects)
}

fn export_frames(
    dir: &Path,
    calib: &Calibration,
    depths: &[pinch_core::RadialDepth],
    perceptions: &[pinch_tactile::Perception],
    report: &Report,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--export {}: cannot create the folder", dir.display()))?;
    let map = calib.direction_map();
    let width = calib.width();
    for (k, (depth, perception)) in depths.iter().zip(perceptions).enumerate() {
        let (cloud, pixels) = depth_to_cloud(&map, depth)?;
        write_atomic(&dir.join(format!("cloud{k}.npy")), &npy_bytes(&cloud.points_m))?;
        let uv: Vec<nalgebra::Point3<f32>> =
            pixels.iter().map(|&i| nalgebra::Point3::new((i % width) as f32, (i / width) as f32, 0.0)).collect();
        write_atomic(&dir.join(format!("pixels{k}.npy")), &npy_bytes(&uv))?;
        write_atomic(&dir.join(format!("sampled{k}.npy")), &npy_bytes(&perception.points_m))?;
    }
    let mut json = serde_json::to_value(report)?;
    json["gel_radius_m"] = serde_json::json!(calib.radius_m());
    write_atomic(&dir.join("rust.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    Ok(())
}
