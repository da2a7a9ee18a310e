//! The sorting state machine on the simulated cell: how to wire devices, algorithms and a
//! configuration into a [`Pipeline`], run attempts and keep their records. A real cell is wired
//! the same way, with its own `Arm`, `Gripper`, `DepthCamera`, `TactileSensor`s and `Clock` in
//! a [`pinch_pipeline::Cell`] (and no ground truth) where this one takes `SimCell::pipeline_cell`.
//!
//! `cargo run --release -p pinch-pipeline --example sort_in_sim -- [ATTEMPTS] [SEED] [PILE]`
//! (defaults: 3 attempts, seed 0, a pile of 20 screws of labels 3 and 6; the records go to
//! `pinch-sort-in-sim-<process id>.jsonl` in the system's temporary folder). The machine runs
//! on a worker of a rayon pool, as the `pinch` command runs it: rapier's parallel step then
//! takes part in its own work instead of waking the pool's threads and sleeping at every call,
//! which makes the simulated cell about a fifth faster.

use nalgebra::{Isometry3, Translation3};
use pinch_classify::{Classifier, ModelFiles, SHIPPED_MODEL_HOLD_DEFORMATION_M};
use pinch_control::grasp::GraspConfig;
use pinch_control::inhand::{InHandConfig, InHandController};
use pinch_pipeline::{
    Algorithms, BinLayout, FingerWait, Pipeline, PipelineConfig, RecordWriter, RunHeader, Singulation, TactileClosing,
};
use pinch_sim::world::{PileSpec, SimCell, SimWorld, WorldConfig};
use pinch_tactile::{Perceiver, PerceptionConfig, sensor::Calibration};
use std::path::Path;

type Error = Box<dyn std::error::Error + Send + Sync>;

fn main() -> Result<(), Error> {
    rayon::ThreadPoolBuilder::new().build()?.install(sort)
}

fn sort() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let attempts: usize = args.get(1).map_or(Ok(3), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(0), |s| s.parse())?;
    let pile: PileSpec = args.get(3).map_or("3:10,6:10", String::as_str).parse()?;

    let calibration = Calibration::densetact_default();
    let world = SimWorld::new(WorldConfig { seed, pile, ..WorldConfig::default() }, calibration.clone())?;
    let config = pipeline_config(&world)?;
    let inhand = InHandConfig { target_deformation_m: SHIPPED_MODEL_HOLD_DEFORMATION_M, ..InHandConfig::default() };
    let controller = InHandController::new(inhand, world.gripper().model().clone())?;
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/classifier.safetensors");
    let classifier = Classifier::load(&ModelFiles::new(&model), Some(&calibration))?;

    let sim = SimCell::new(world);
    let cell = sim.pipeline_cell();
    let algorithms = Algorithms {
        perceiver: Perceiver::new(&calibration, PerceptionConfig::default())?,
        controller,
        classifier: Box::new(classifier),
    };
    let mut pipeline = Pipeline { cell, algorithms, config, frames: None };

    let path = std::env::temp_dir().join(format!("pinch-sort-in-sim-{}.jsonl", std::process::id()));
    let mut writer = RecordWriter::create(&path, &RunHeader::new(format!("example sort_in_sim, seed {seed}")))?;
    let summary = pipeline.run_attempts(0, attempts, &mut writer, |record| {
        let states: Vec<String> = record.states.iter().map(|v| format!("{:?}", v.state)).collect();
        println!(
            "attempt {}: {:?}; held by the ground truth {:?}; states {}",
            record.attempt,
            record.outcome,
            record.ground_truth_labels,
            states.join(" → ")
        );
    })?;
    println!("{} attempts, safe stop: {:?}; records in {}", summary.attempts, summary.stopped, path.display());
    Ok(())
}

/// The cell's geometry and the machine's settings, as `pinch demo` sets them except the bins.
fn pipeline_config(world: &SimWorld) -> Result<PipelineConfig, Error> {
    let model = world.gripper().model();
    Ok(PipelineConfig {
        grasp: GraspConfig::default(),
        bowl: world.config().bowl.region(),
        flange_to_gripper: world.gripper().mount(),
        open_posture: model.facing_posture(0.045)?,
        closed_posture: model.facing_posture(0.026)?,
        contact_stop_force_n: 8.0,
        sense_wait_s: 0.3,
        tactile_closing: Some(TactileClosing::default()),
        finger_wait: FingerWait::default(),
        control_lost_frames: 1,
        max_detect_frames: 5,
        reject_labels: vec![21, 22],
        plane_max_extent_m: Some(0.002),
        singulation: Singulation::default(),
        use_both_sensors: true,
        bins: one_bin_beside_the_bowl(world),
    })
}

/// Every label into one bin 0.25 m above the table, beside the bowl.
fn one_bin_beside_the_bowl(world: &SimWorld) -> BinLayout {
    let centre = world.config().bowl.centre_xy_m;
    let above = Translation3::new(centre[0] + 0.25, centre[1], 0.25);
    BinLayout { bins: Vec::new(), default_bin: Isometry3::from_parts(above, world.home_flange().rotation) }
}
