//! `pinch sim grasp`: grasp attempts in the simulated cell (paper §III-C, §III-D), with the
//! sensed outcome scored against the simulator's ground truth. `pinch sim inhand`: the in-hand
//! controller alone, from seeded off-centre pinches in an empty world
//! ([`pinch_sim::world::inhand_trial`]).

use anyhow::Context;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use pinch_control::InHandConfig;
use pinch_control::TactileClosing;
use pinch_pipeline::stats::{Interval, Proportion, REPORTED_CONFIDENCE};
use pinch_sim::dataset::CapturedPressWriter;
use pinch_sim::world::{
    AttemptConfig, AttemptOutcome, AttemptTools, InHandTally, InHandTrial, InHandTrialConfig, PileSpec, SettleReport,
    SimWorld, WorldConfig, run_attempt, run_inhand_trials,
};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: SimCommand,
}

#[derive(clap::Subcommand)]
enum SimCommand {
    /// Drop a pile into the bowl and run N grasp attempts on it; a grasped object is removed.
    Grasp(GraspArgs),
    /// Pinch one object off-centre in the air and centre it with the in-hand controller, N times;
    /// counts convergence, drops and contacts lost from view (no pile, so hundreds of starts run
    /// in minutes).
    Inhand(InhandArgs),
}

#[derive(clap::Args)]
struct InhandArgs {
    #[arg(long, default_value_t = 50)]
    trials: usize,
    /// Seed of the starts (offsets and turns) and of the sensors' noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Labels of the objects, taken in turn, comma-separated (default: the pile's screws 3,6,8).
    #[arg(long, value_delimiter = ',', default_value = "3,6,8")]
    labels: Vec<u8>,
    /// Largest offset of the object from the fingertips' midpoint at the start, millimetres.
    #[arg(long, default_value_t = 6.0)]
    max_offset_mm: f64,
    /// In-hand controller constants (TOML, the fields of `InHandConfig`; default: the built-in).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print one JSON object (the tally per label and every trial) instead of text.
    #[arg(long)]
    json: bool,
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Write both fingertips' frames where each trial ended with its object held (the frames
    /// the pipeline classifies) as a new dataset in DIR, one press per trial labelled by its
    /// object: in-hand training data for `pinch train` (merge it with `pinch dataset merge`).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Pinch each screw by its head, the shank out to the side, as grasps out of the pile hold
    /// them (default: by its middle).
    #[arg(long)]
    hold_by_head: bool,
    /// The physics world's parameters (TOML, the fields of `WorldConfig`, as the `[world]`
    /// section of `pinch demo --config`), e.g. `[gel]` `friction = 1.5`; the seed is --seed's
    /// and the trials have no pile.
    #[arg(long)]
    world: Option<PathBuf>,
}

/// The pile of a simulated world and its seed (`pinch sim grasp`, `pinch bench world`).
#[derive(clap::Args)]
pub struct PileArgs {
    /// Seed of the pile and of every sensor's noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The pile, LABEL:COUNT,… (default: the paper's 3:50,6:50,8:50,1:100,5:100,7:100).
    #[arg(long)]
    pub objects: Option<String>,
}

impl PileArgs {
    /// The pile `--objects` names, or the paper's.
    pub fn pile(&self) -> anyhow::Result<PileSpec> {
        match &self.objects {
            Some(spec) => spec.parse().context("--objects"),
            None => Ok(PileSpec::paper()),
        }
    }
}

#[derive(clap::Args)]
struct GraspArgs {
    #[arg(long, default_value_t = 10)]
    attempts: usize,
    #[command(flatten)]
    pile: PileArgs,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    json: bool,
    /// Write each attempt's wrist depth frame, tactile frames and ground truth under DIR.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Skip the in-hand centring after a grasp.
    #[arg(long)]
    no_inhand: bool,
    /// The descent into the pile stops once the gels push with this force, newtons.
    #[arg(long)]
    contact_stop_n: Option<f64>,
    /// Fingertip centre separation the gripper closes to at most, millimetres (default 26).
    #[arg(long)]
    close_separation_mm: Option<f64>,
    /// Close straight to --close-separation-mm instead of closing by touch (the pipeline's
    /// tactile closing, the default: stop where the right fingertip first senses a pinch, and
    /// the left one too when the right one was touched at the start).
    #[arg(long)]
    position_closing: bool,
    /// Close until both fingertips sense the pinch (`TactileClosing::pinch_on_both_fingertips`;
    /// default: the right one, the paper's single sensor). It changes the closing only: the grasp
    /// is sensed on either fingertip and in-hand control runs on the right one either way.
    #[arg(long)]
    both_fingertips: bool,
    /// Stop at a pinch the right fingertip senses at the closing's start as at any other
    /// (default: such a touch, which the descent made, waits for both fingertips;
    /// `TactileClosing::touched_at_start_needs_both`).
    #[arg(long)]
    right_only_at_start: bool,
    /// How far below p_mean (the mean of the highest points around the pile's top) the tool
    /// point aims, millimetres; negative: above it (default −3, `GraspConfig::grasp_depth_m`).
    #[arg(long)]
    grasp_depth_mm: Option<f64>,
    /// Wrist camera position on the flange, metres: X,Y,Z.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    camera_xyz_m: Option<Vec<f64>>,
    /// Wrist camera orientation on the flange, degrees (roll, pitch, yaw about x, y, z).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    camera_rpy_deg: Option<Vec<f64>>,
    /// DenseTact calibration file (TOML or JSON; default: the built-in one).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// The physics world's parameters (TOML, the fields of `WorldConfig`, as the `[world]`
    /// section of `pinch demo --config`), e.g. `[gel]` `damping_s_m = 0.5`; the seed is --seed's
    /// and the pile --objects'.
    #[arg(long)]
    world: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        SimCommand::Grasp(args) => grasp(args),
        SimCommand::Inhand(args) => inhand(args),
    }
}

#[derive(Serialize)]
struct InhandReport {
    seed: u64,
    max_offset_mm: f64,
    total: InHandTally,
    per_label: BTreeMap<u8, InHandTally>,
    wall_time_s: f64,
    trials: Vec<InHandTrial>,
}

/// The world of `--world FILE`, or the defaults, with the command's seed and pile: the file may
/// set neither (`pile_is` says why it may not set the pile).
fn world_config(path: Option<&Path>, seed: u64, pile: PileSpec, pile_is: &str) -> anyhow::Result<WorldConfig> {
    let Some(path) = path else {
        return Ok(WorldConfig { seed, pile, ..WorldConfig::default() });
    };
    let origin = || format!("--world {}", path.display());
    let table = super::toml_table(path, &origin())?;
    for (key, why) in [("seed", "is set by --seed"), ("pile", pile_is)] {
        anyhow::ensure!(!table.contains_key(key), "{}: `{key}` {why}", origin());
    }
    let config = WorldConfig { seed, pile, ..table.try_into().with_context(origin)? };
    config.validate().map_err(|e| anyhow::anyhow!("{}: {e}", origin()))?;
    Ok(config)
}

fn inhand(args: InhandArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.trials > 0, "--trials must be at least 1");
    for &label in &args.labels {
        pinch_sim::objects::object(label).with_context(|| format!("--labels: {label}"))?;
    }
    let inhand = match &args.config {
        Some(path) => InHandConfig::from_toml_file(path).context("--config")?,
        None => InHandConfig::default(),
    };
    if let Some(dir) = &args.dataset {
        anyhow::ensure!(!dir.exists(), "--dataset {}: already exists; write into a new folder", dir.display());
    }
    let calibration = super::calibration_or_default(args.calibration.as_deref(), "--calibration")?;
    // Beyond the gel radius the object starts outside both fingertips (run_trials refuses it
    // too, in metres; this names the flag before the world is built).
    let gel_radius_mm = calibration.radius_m() * 1e3;
    anyhow::ensure!(
        (0.0..=gel_radius_mm).contains(&args.max_offset_mm),
        "--max-offset-mm: expected a distance from 0 to the gel radius {gel_radius_mm:.1} mm, got {}",
        args.max_offset_mm
    );
    let world_config = world_config(
        args.world.as_deref(),
        args.seed,
        PileSpec(Vec::new()),
        "has no place in the trials, which run without a pile",
    )?;
    let mut world = SimWorld::empty(world_config, calibration.clone()).context("building the empty simulated cell")?;
    let config = InHandTrialConfig {
        max_offset_m: args.max_offset_mm * 1e-3,
        attempt: AttemptConfig { inhand, ..InHandTrialConfig::default().attempt },
        keep_end_frames: args.dataset.is_some(),
        hold_by_head: args.hold_by_head,
    };
    let started = Instant::now();
    let describe = |t: &InHandTrial| {
        if !args.json {
            eprintln!("{}", describe_trial(t));
        }
    };
    let trials = match &args.dataset {
        None => run_inhand_trials(&mut world, &config, &args.labels, args.trials, args.seed, |t| {
            describe(t);
            Ok::<_, anyhow::Error>(())
        })?,
        Some(dir) => {
            let io = |path: PathBuf, e: std::io::Error| anyhow::anyhow!("--dataset {}: {e}", path.display());
            let (trials, presses) = pinch_core::fs::build_folder(dir, io, |partial| {
                let mut writer = CapturedPressWriter::create(partial, &calibration)?;
                let mut index = 0u64;
                let trials = run_inhand_trials(&mut world, &config, &args.labels, args.trials, args.seed, |t| {
                    describe(t);
                    if let Some(frames) = t.end_frames.take() {
                        writer.add(&format!("inhand_s{}_{index:04}", args.seed), t.label, index, &frames)?;
                    }
                    index += 1;
                    Ok::<_, anyhow::Error>(())
                })?;
                Ok((trials, writer.finish(dataset_provenance(&args))?))
            })?;
            eprintln!("{presses} presses (trials that ended holding their object) in {}", dir.display());
            trials
        }
    };
    let mut per_label = BTreeMap::new();
    for &label in &args.labels {
        per_label.insert(label, InHandTally::of(trials.iter().filter(|t| t.label == label)));
    }
    let report = InhandReport {
        seed: args.seed,
        max_offset_mm: args.max_offset_mm,
        total: InHandTally::of(&trials),
        per_label,
        wall_time_s: started.elapsed().as_secs_f64(),
        trials,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_inhand_report(&report);
    }
    Ok(())
}

/// What made an in-hand dataset, for its manifest.
fn dataset_provenance(args: &InhandArgs) -> Vec<(String, String)> {
    let labels: Vec<String> = args.labels.iter().map(u8::to_string).collect();
    let file_or_default =
        |path: &Option<PathBuf>| path.as_ref().map_or("built-in".to_string(), |p| p.display().to_string());
    [
        ("generator", "pinch sim inhand".to_string()),
        ("seed", args.seed.to_string()),
        ("trials", args.trials.to_string()),
        ("labels", labels.join(",")),
        ("max_offset_mm", args.max_offset_mm.to_string()),
        ("hold_by_head", args.hold_by_head.to_string()),
        ("inhand_config", file_or_default(&args.config)),
        ("world_config", file_or_default(&args.world)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn describe_trial(t: &InHandTrial) -> String {
    let start = format!(
        "label {:>2}, offset ({:+.1}, {:+.1}) mm, turn {:+.0}°",
        t.label,
        t.offset_m[0] * 1e3,
        t.offset_m[1] * 1e3,
        t.turn_deg
    );
    let Some(h) = &t.inhand else { return format!("{start}: not sensed after the pinch") };
    let end = if h.converged() {
        "converged".to_string()
    } else if t.dropped() {
        "dropped".to_string()
    } else if t.unseen() {
        "lost from view (still pressed into a gel)".to_string()
    } else if t.at_view_edge() {
        "stopped at the edge of the view".to_string()
    } else {
        h.failure.clone().unwrap_or_default()
    };
    format!("{start}: θ_ab {:.1}° → {:.1}° in {} steps, {end}", h.first_theta_ab_deg, h.final_theta_ab_deg, h.steps)
}

fn print_inhand_report(r: &InhandReport) {
    let pct = |n: usize, of: usize| if of == 0 { 0.0 } else { 100.0 * n as f64 / of as f64 };
    println!("in-hand trials, seed {}, offsets up to {:.1} mm ({:.1} s):", r.seed, r.max_offset_mm, r.wall_time_s);
    println!(
        "  label  trials  sensed  converged        dropped   lost from view  at view edge  step limit  mean steps"
    );
    let rows = r.per_label.iter().map(|(l, t)| (l.to_string(), t)).chain([("all".to_string(), &r.total)]);
    for (label, t) in rows {
        println!(
            "  {label:>5}  {:>6}  {:>6}  {:>4} ({:>5.1} %)  {:>3} ({:>4.1} %)  {:>3} ({:>4.1} %)  {:>3} ({:>4.1} %)  {:>10}  {:>10.1}",
            t.trials,
            t.sensed,
            t.converged,
            pct(t.converged, t.sensed),
            t.dropped,
            pct(t.dropped, t.sensed),
            t.unseen,
            pct(t.unseen, t.sensed),
            t.at_view_edge,
            pct(t.at_view_edge, t.sensed),
            t.step_limit,
            if t.converged == 0 { 0.0 } else { t.converged_steps as f64 / t.converged as f64 },
        );
    }
    println!("  (percentages of the sensed trials)");
}

#[derive(Serialize)]
struct LabelShare {
    label: u8,
    grasped: usize,
    grasped_share: f64,
    pile_share: f64,
}

#[derive(Serialize)]
struct Report {
    seed: u64,
    pile: String,
    settle: Option<SettleReport>,
    settle_wall_s: f64,
    /// How the fingers closed: by touch or to a fixed separation.
    closing: String,
    attempts: usize,
    /// Sensed successes: perception found a cluster after the lift (the paper's criterion).
    sensed_successes: usize,
    success_rate: f64,
    /// The Wilson interval of `success_rate`, at `REPORTED_CONFIDENCE` (95 %).
    success_interval: Interval,
    /// Attempts after which at least one object was between the fingertips (ground truth).
    truth_successes: usize,
    /// Attempts where sensors and ground truth disagree.
    disagreements: usize,
    /// Attempts that held more than one object (the paper's label 21).
    multiple_objects: usize,
    /// Attempts that sensed a grasp holding exactly one object (ground truth): what the paper's
    /// 198 successful grasps of 225 (88 %) count, since it counts a grasp of two screws as failed.
    single_object_grasps: usize,
    single_object_rate: f64,
    single_object_interval: Interval,
    plan_failures: usize,
    label_shares: Vec<LabelShare>,
    inhand_runs: usize,
    inhand_converged: usize,
    convergence_rate: f64,
    mean_inhand_steps: f64,
    mean_attempt_wall_s: f64,
    median_attempt_wall_s: f64,
    mean_attempt_sim_s: f64,
    outcomes: Vec<AttemptOutcome>,
}

fn camera_mount(
    xyz: Option<&Vec<f64>>,
    rpy: Option<&Vec<f64>>,
    default: &Isometry3<f64>,
) -> anyhow::Result<Isometry3<f64>> {
    for (flag, values) in [("--camera-xyz-m", xyz), ("--camera-rpy-deg", rpy)] {
        if let Some(v) = values {
            anyhow::ensure!(
                v.len() == 3 && v.iter().all(|x| x.is_finite()),
                "{flag}: expected three finite numbers separated by commas, got {v:?}"
            );
        }
    }
    let translation = xyz.map_or(default.translation, |v| Translation3::new(v[0], v[1], v[2]));
    let rotation = rpy.map_or(default.rotation, |v| {
        UnitQuaternion::from_euler_angles(v[0].to_radians(), v[1].to_radians(), v[2].to_radians())
    });
    Ok(Isometry3::from_parts(translation, rotation))
}

fn grasp(args: GraspArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.attempts > 0, "--attempts must be at least 1");
    let pile = args.pile.pile()?;
    let calibration = super::calibration_or_default(args.calibration.as_deref(), "--calibration")?;
    let mut config = world_config(args.world.as_deref(), args.pile.seed, pile.clone(), "is set by --objects")?;
    config.camera.mount = camera_mount(args.camera_xyz_m.as_ref(), args.camera_rpy_deg.as_ref(), &config.camera.mount)?;
    // Every argument is checked before the pile is dropped and settled (about 18 s).
    let mut attempt = AttemptConfig { run_inhand: !args.no_inhand, ..AttemptConfig::default() };
    if let Some(force) = args.contact_stop_n {
        anyhow::ensure!(force.is_finite() && force > 0.0, "--contact-stop-n: expected a positive force, got {force}");
        attempt.contact_stop_force_n = force;
    }
    if let Some(mm) = args.close_separation_mm {
        anyhow::ensure!(mm.is_finite() && mm > 0.0, "--close-separation-mm: expected a positive distance, got {mm}");
        attempt.close_separation_m = mm * 1e-3;
    }
    attempt.closing = if args.position_closing {
        None
    } else {
        let closing = TactileClosing {
            min_separation_m: attempt.close_separation_m,
            pinch_on_both_fingertips: args.both_fingertips,
            touched_at_start_needs_both: !args.right_only_at_start,
            ..TactileClosing::default()
        };
        closing.validate().map_err(|e| anyhow::anyhow!("--close-separation-mm: {e}"))?;
        Some(closing)
    };
    if let Some(mm) = args.grasp_depth_mm {
        anyhow::ensure!(mm.is_finite(), "--grasp-depth-mm: expected a number, got {mm}");
        attempt.grasp.grasp_depth_m = mm * 1e-3;
    }
    if let Some(dir) = &args.record {
        anyhow::ensure!(!dir.exists() || dir.is_dir(), "--record {}: exists and is not a folder", dir.display());
    }
    let started = Instant::now();
    let mut world = SimWorld::new(config, calibration)
        .context("building the simulated cell (--camera-xyz-m / --camera-rpy-deg / --objects)")?;
    let settle_wall_s = started.elapsed().as_secs_f64();
    let tools = AttemptTools::new(&world, &attempt)?;
    if let Some(dir) = &args.record {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--record {}: cannot create the folder", dir.display()))?;
    }
    let mut outcomes = Vec::new();
    for i in 0..args.attempts {
        if world.remaining().next().is_none() {
            eprintln!("the bowl is empty after {i} attempts");
            break;
        }
        let outcome = run_attempt(&mut world, &tools, &attempt, i, args.record.as_deref())?;
        if !args.json {
            eprintln!(
                "attempt {i:>4}: {}{} (clusters {}+{}), truth {:?}{}, {:.2} s",
                if outcome.sensed_held { "held" } else { "empty" },
                outcome.closing.map_or(String::new(), |c| c.describe())
                    + &outcome.regrip.map_or(String::new(), |c| format!(", closed again{}", c.describe())),
                outcome.clusters_right,
                outcome.clusters_left,
                outcome.truth_labels,
                outcome.inhand.as_ref().map_or(String::new(), |h| format!(
                    ", in-hand {} in {} steps",
                    if h.converged() { "converged" } else { "failed" },
                    h.steps
                )),
                outcome.wall_time_s
            );
        }
        outcomes.push(outcome);
    }
    let closing = match &attempt.closing {
        Some(c) => format!(
            "by touch of {} from {:.1} to at most {:.1} mm in {:.1} mm steps{}",
            if c.pinch_on_both_fingertips {
                "both fingertips"
            } else if c.touched_at_start_needs_both {
                "the right fingertip (both for a touch at the start)"
            } else {
                "the right fingertip"
            },
            c.start_separation_m * 1e3,
            c.min_separation_m * 1e3,
            c.step_m * 1e3,
            if c.regrip_after_lift { ", again when nothing is sensed after the lift" } else { "" }
        ),
        None => format!("to {:.1} mm", attempt.close_separation_m * 1e3),
    };
    let report = summarise(&world, &pile, settle_wall_s, closing, outcomes);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn summarise(
    world: &SimWorld,
    pile: &PileSpec,
    settle_wall_s: f64,
    closing: String,
    outcomes: Vec<AttemptOutcome>,
) -> Report {
    let n = outcomes.len().max(1) as f64;
    let sensed = outcomes.iter().filter(|o| o.sensed_held).count();
    let grasps = Proportion::new(sensed, outcomes.len());
    let single = outcomes.iter().filter(|o| o.sensed_held && o.truth_labels.len() == 1).count();
    let singles = Proportion::new(single, outcomes.len());
    let mut grasped: BTreeMap<u8, usize> = BTreeMap::new();
    for o in outcomes.iter().filter(|o| o.sensed_held) {
        for l in &o.truth_labels {
            *grasped.entry(*l).or_default() += 1;
        }
    }
    let total_grasped = grasped.values().sum::<usize>().max(1) as f64;
    let label_shares = pile
        .shares()
        .into_iter()
        .map(|(label, share)| {
            let g = grasped.get(&label).copied().unwrap_or(0);
            LabelShare { label, grasped: g, grasped_share: g as f64 / total_grasped, pile_share: share }
        })
        .collect();
    let inhand: Vec<_> = outcomes.iter().filter_map(|o| o.inhand.as_ref()).collect();
    let converged: Vec<_> = inhand.iter().filter(|h| h.converged()).collect();
    let mut walls: Vec<f64> = outcomes.iter().map(|o| o.wall_time_s).collect();
    walls.sort_by(f64::total_cmp);
    Report {
        closing,
        seed: world.config().seed,
        pile: pile.to_string(),
        settle: world.settle_report(),
        settle_wall_s,
        attempts: outcomes.len(),
        sensed_successes: sensed,
        success_rate: grasps.rate(),
        success_interval: grasps.wilson_interval(REPORTED_CONFIDENCE),
        truth_successes: outcomes.iter().filter(|o| o.truth_held()).count(),
        disagreements: outcomes.iter().filter(|o| o.disagrees()).count(),
        multiple_objects: outcomes.iter().filter(|o| o.truth_labels.len() > 1).count(),
        single_object_grasps: single,
        single_object_rate: singles.rate(),
        single_object_interval: singles.wilson_interval(REPORTED_CONFIDENCE),
        plan_failures: outcomes.iter().filter(|o| o.plan_error.is_some()).count(),
        label_shares,
        inhand_runs: inhand.len(),
        inhand_converged: converged.len(),
        convergence_rate: converged.len() as f64 / inhand.len().max(1) as f64,
        mean_inhand_steps: converged.iter().map(|h| h.steps as f64).sum::<f64>() / converged.len().max(1) as f64,
        mean_attempt_wall_s: walls.iter().sum::<f64>() / n,
        median_attempt_wall_s: pinch_pipeline::stats::median_of_sorted(&walls).unwrap_or(0.0),
        mean_attempt_sim_s: outcomes.iter().map(|o| o.sim_time_s).sum::<f64>() / n,
        outcomes,
    }
}

fn print_report(r: &Report) {
    println!("pile {} (seed {}), settled in {:.1} s; closing {}", r.pile, r.seed, r.settle_wall_s, r.closing);
    if let Some(s) = &r.settle {
        println!(
            "  {} dropped, {} fell out of the bowl, pile top {:.1} mm",
            s.dropped,
            s.escaped,
            s.pile_top_z_m * 1e3
        );
    }
    println!(
        "grasp success (sensed): {}/{} = {:.1} % ({})   ground truth: {}   sensor/truth disagreements: {}",
        r.sensed_successes,
        r.attempts,
        100.0 * r.success_rate,
        r.success_interval,
        r.truth_successes,
        r.disagreements
    );
    println!("  several objects at once: {}   no grasp planned: {}", r.multiple_objects, r.plan_failures);
    println!(
        "one object held (sensed, and one by the truth): {}/{} = {:.1} % ({}); the paper's 88 % (198 of 225) counts these",
        r.single_object_grasps,
        r.attempts,
        100.0 * r.single_object_rate,
        r.single_object_interval
    );
    println!("grasped labels against the pile's share:");
    for s in &r.label_shares {
        println!(
            "  label {:>2}: {:>4} grasped = {:>5.1} %   pile {:>5.1} %",
            s.label,
            s.grasped,
            100.0 * s.grasped_share,
            100.0 * s.pile_share
        );
    }
    println!(
        "in-hand centring: {}/{} converged = {:.1} %, mean {:.1} steps",
        r.inhand_converged,
        r.inhand_runs,
        100.0 * r.convergence_rate,
        r.mean_inhand_steps
    );
    println!(
        "time per attempt: mean {:.2} s, median {:.2} s wall ({:.1} s simulated)",
        r.mean_attempt_wall_s, r.median_attempt_wall_s, r.mean_attempt_sim_s
    );
}
