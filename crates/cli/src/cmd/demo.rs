//! `pinch demo`: the paper's sorting experiment (§IV-B) end to end on the simulated cell — the
//! pile in the bowl, the wrist camera, grasp, in-hand centring, classification with the shipped
//! model, sorting into bins — through the same state machine that drives the real cell.
//!
//! Records go to `OUT/records.jsonl` as each attempt ends; `OUT/report.md` is written at the
//! end (and rewritten by `--resume`). A resumed run rebuilds the pile from the seed, takes out
//! the objects the finished attempts took out, and continues with the next attempt's own noise
//! stream (sensor noise is keyed by attempt); the pile re-settles, so the resumed attempts are
//! not bit-identical to an uninterrupted run, but two resumes of the same records are.

use anyhow::{Context, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Isometry3, Translation3};
use pinch_classify::{Classifier, ModelFiles};
use pinch_control::{GraspConfig, InHandConfig, InHandController};
use pinch_pipeline::{
    Algorithms, AttemptRecord, BinLayout, FingerWait, FrameSink, Outcome, Pipeline, PipelineConfig, RecordWriter,
    RunHeader, RunReport, Singulation, Start, TactileClosing, report,
};
use pinch_sim::world::{PileSpec, SimCell, SimWorld, WorldConfig};
use pinch_tactile::sensor::Calibration;
use pinch_tactile::{Perceiver, PerceptionConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Grasp attempts (225: the paper's experiment; the default, 5, takes under three minutes on
    /// a 2-core machine).
    #[arg(long, default_value_t = 5)]
    attempts: usize,
    /// Seed of the pile and of every sensor's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder: records.jsonl, report.md, figures, sample frames.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Classifier weights (default: the shipped models/classifier.safetensors).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The pile, LABEL:COUNT,… (default: the paper's 3:50,6:50,8:50,1:100,5:100,7:100).
    #[arg(long)]
    objects: Option<String>,
    /// Use the right fingertip's sensor only, as the paper does: act on its classification alone
    /// and end in-hand control when it loses the contact, and close on it alone even where the
    /// config's `[closing]` asks for both (both fingertips by default: late fusion, and the left
    /// one leads control while the right one sees nothing).
    #[arg(long)]
    one_sensor: bool,
    /// Close the fingers straight to a 26 mm separation instead of stopping at the first
    /// pinch the right fingertip (or both, as `[closing]` says, and both after a touch at the
    /// closing's start) senses.
    #[arg(long)]
    position_closing: bool,
    /// Release every grasp the classifier names as two objects, as the paper does, instead of
    /// loosening the hold to let all but one fall and classifying again (the `[singulation]`
    /// section of `--config`).
    #[arg(long)]
    no_singulation: bool,
    /// Continue the records in --out (same seed, pile, model and sensor setting).
    #[arg(long)]
    resume: bool,
    /// Save the classification frames of this many first attempts for the report.
    #[arg(long, default_value_t = 3)]
    save_frames: usize,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// TOML file overriding the cell's parameters: sections `world`, `grasp`, `closing`,
    /// `perception`, `inhand`, `singulation`, and the keys `contact_stop_force_n`, `sense_wait_s`,
    /// `control_lost_frames` and `plane_max_extent_m`; anything left out keeps its default (see
    /// [`DemoConfig`]).
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    scoring: super::CropScoring,
}

/// The parameters of the simulated cell that `--config` may change. Every field defaults to the
/// built-in value; the seed and the pile come from `--seed` and `--objects` only, so a file that
/// sets `world.seed` or `world.pile` is refused rather than silently overridden.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoConfig {
    pub world: WorldConfig,
    pub grasp: GraspConfig,
    /// The tactile closing (ignored with `--position-closing`).
    pub closing: TactileClosing,
    pub perception: PerceptionConfig,
    pub inhand: InHandConfig,
    /// Opening and closing again on a grasp of two objects (`tries = 0`: release it).
    pub singulation: Singulation,
    /// The arm's contact reflex on the descent into the pile, newtons.
    pub contact_stop_force_n: f64,
    /// Settling time after the lift before the fingertips are read, seconds.
    pub sense_wait_s: f64,
    /// Frames without a contact in a row that end in-hand control as lost.
    pub control_lost_frames: usize,
    /// A plane (22) is overruled where the fingertips are held farther apart than this, metres
    /// (`pinch_pipeline::overrule_plane`); `inf` releases every 22, as the paper does.
    pub plane_max_extent_m: f64,
}

/// The demo's [`DemoConfig::plane_max_extent_m`]: 2 mm, below the thinnest screw shank
/// (#4-40, 2.8 mm) and above the 0.0 mm of every empty grasp named 22 in the stage-7 runs.
pub const DEMO_PLANE_MAX_EXTENT_M: f64 = 0.002;

/// C_y, the deformation the demo holds a grasped object at through in-hand control and the
/// classification, metres: 8 mm, where the controller's general default is 5 mm. A #10-24 screw
/// held by its head (as most grasps out of the pile hold it) dents the 15.5 mm gel along its
/// shank only when pressed in deeper than the head's 2.3 mm step above the shank plus the gel's
/// curvature away from it: at 5 mm the three lengths leave the same dent, at 8 mm they do not.
/// The shipped classifier's last stages were trained on such views (models/README.md, stage 3).
pub const DEMO_HOLD_DEFORMATION_M: f64 = pinch_classify::SHIPPED_MODEL_HOLD_DEFORMATION_M;

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            world: WorldConfig::default(),
            grasp: GraspConfig::default(),
            closing: TactileClosing::default(),
            perception: PerceptionConfig::default(),
            inhand: InHandConfig { target_deformation_m: DEMO_HOLD_DEFORMATION_M, ..InHandConfig::default() },
            singulation: Singulation::default(),
            contact_stop_force_n: 8.0,
            sense_wait_s: 0.3,
            control_lost_frames: 1,
            plane_max_extent_m: DEMO_PLANE_MAX_EXTENT_M,
        }
    }
}

impl DemoConfig {
    /// Reads `--config FILE`.
    fn load(path: &Path) -> anyhow::Result<Self> {
        let origin = || format!("--config {}", path.display());
        let table = super::toml_table(path, &origin())?;
        if let Some(world) = table.get("world").and_then(|w| w.as_table()) {
            for key in ["seed", "pile"] {
                let flag = if key == "seed" { "seed" } else { "objects" };
                ensure!(
                    !world.contains_key(key),
                    "{}: `world.{key}` is set by --{flag} on the command line, not in the file",
                    origin()
                );
            }
        }
        // The file is laid over the demo's defaults key by key, so a section that sets one key
        // keeps the demo's values of the others (its type's own defaults can differ, as
        // InHandConfig's C_y does from DEMO_HOLD_DEFORMATION_M).
        let mut merged = toml::Table::try_from(Self::default()).context("serialising the demo's defaults")?;
        overlay(&mut merged, table);
        let config: Self = merged.try_into().with_context(origin)?;
        config.validate().map_err(|e| anyhow::anyhow!("{}: {e}", origin()))?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        self.world.validate().map_err(|e| format!("world: {e}"))?;
        self.grasp.validate().map_err(|e| format!("grasp: {e}"))?;
        self.closing.validate().map_err(|e| format!("closing: {e}"))?;
        self.perception.validate().map_err(|e| format!("perception: {e}"))?;
        self.inhand.validate().map_err(|e| format!("inhand: {e}"))?;
        self.singulation.validate().map_err(|e| format!("singulation: {e}"))?;
        if !(self.contact_stop_force_n.is_finite() && self.contact_stop_force_n > 0.0) {
            return Err(format!(
                "`contact_stop_force_n` must be a positive force in newtons, got {}",
                self.contact_stop_force_n
            ));
        }
        if self.plane_max_extent_m.is_nan() || self.plane_max_extent_m < 0.0 {
            return Err(format!(
                "`plane_max_extent_m` must be a length ≥ 0 in metres (inf: never overrule a plane), got {}",
                self.plane_max_extent_m
            ));
        }
        if !(self.sense_wait_s.is_finite() && self.sense_wait_s >= 0.0) {
            return Err(format!("`sense_wait_s` must be ≥ 0 seconds, got {}", self.sense_wait_s));
        }
        if !(1..=self.inhand.max_steps).contains(&self.control_lost_frames) {
            return Err(format!(
                "`control_lost_frames` must be from 1 to the in-hand step limit {}, got {}",
                self.inhand.max_steps, self.control_lost_frames
            ));
        }
        Ok(())
    }

    /// A digest of the parameters for the run header, so that `--resume` refuses other ones.
    fn digest(&self) -> String {
        let text = serde_json::to_string(self).expect("plain numbers serialise");
        format!("{:016x}", pinch_classify::checkpoint::fnv1a64(text.as_bytes()))
    }
}

/// Sets every key of `top` in `base`, descending into the tables both have.
fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(below)), toml::Value::Table(above)) => overlay(below, above),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// The shipped model: `models/` under the current folder, else the repository's.
fn default_model() -> PathBuf {
    let local = PathBuf::from("models/classifier.safetensors");
    if local.exists() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/classifier.safetensors")
}

/// Bins on a grid beside the bowl, one per label 1–22, the flange 0.25 m above the table.
fn bins(world: &SimWorld) -> BinLayout {
    let home = world.home_flange();
    let centre = world.config().bowl.centre_xy_m;
    let at = |x: f64, y: f64| Isometry3::from_parts(Translation3::new(x, y, 0.25), home.rotation);
    let bins = (1..=22u8)
        .map(|label| {
            let (row, col) = (f64::from((label - 1) / 6), f64::from((label - 1) % 6));
            (label, at(centre[0] + 0.15 + 0.06 * row, centre[1] - 0.15 + 0.06 * col))
        })
        .collect();
    BinLayout { bins, default_bin: at(centre[0] + 0.40, centre[1]) }
}

/// The tactile closing of the run (None: close to a fixed separation).
fn closing(args: &Args, config: &DemoConfig) -> Option<TactileClosing> {
    (!args.position_closing).then_some(config.closing.for_sensors(!args.one_sensor))
}

/// The closing in the run header, with the parameters a resume must not change.
fn closing_name(closing: Option<&TactileClosing>) -> String {
    let Some(closing) = closing else { return "position".into() };
    let cone = closing.pinch_cone_rad.map_or(String::new(), |c| format!("-cone{:.0}", c.to_degrees()));
    let regrip = if closing.regrip_after_lift { "-regrip" } else { "" };
    let both = if closing.pinch_on_both_fingertips { "-both" } else { "" };
    let start = if closing.touched_at_start_needs_both { "-startboth" } else { "" };
    format!("tactile{cone}{both}{start}-squeeze{:.1}mm{regrip}", closing.squeeze_m * 1e3)
}

/// The singulation of the run: off with `--no-singulation`.
fn singulation(args: &Args, config: &DemoConfig) -> Singulation {
    if args.no_singulation { Singulation::off() } else { config.singulation.clone() }
}

fn pipeline_config(world: &SimWorld, args: &Args, config: &DemoConfig) -> anyhow::Result<PipelineConfig> {
    let model = world.gripper().model();
    Ok(PipelineConfig {
        grasp: config.grasp,
        bowl: world.config().bowl.region(),
        flange_to_gripper: world.gripper().mount(),
        open_posture: model.facing_posture(0.045)?,
        closed_posture: model.facing_posture(0.026)?,
        contact_stop_force_n: config.contact_stop_force_n,
        sense_wait_s: config.sense_wait_s,
        tactile_closing: closing(args, config),
        finger_wait: FingerWait::default(),
        control_lost_frames: config.control_lost_frames,
        max_detect_frames: 5,
        reject_labels: REJECT_LABELS.to_vec(),
        plane_max_extent_m: Some(config.plane_max_extent_m).filter(|m| m.is_finite()),
        singulation: singulation(args, config),
        use_both_sensors: !args.one_sensor,
        bins: bins(world),
    })
}

fn check_writable(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--out {}: cannot create the folder", dir.display()))?;
    let probe = dir.join(".pinch-write-test");
    std::fs::write(&probe, b"").with_context(|| format!("--out {}: the folder is not writable", dir.display()))?;
    std::fs::remove_file(&probe).ok();
    Ok(())
}

/// Opens the record file: new, or resumed with its finished records.
fn open_records(path: &Path, header: &RunHeader, resume: bool) -> anyhow::Result<(RecordWriter, Vec<AttemptRecord>)> {
    if resume {
        ensure!(path.exists(), "--resume: {} does not exist; start without --resume", path.display());
        Ok(RecordWriter::resume(path, header)?)
    } else {
        Ok((RecordWriter::create(path, header)?, Vec::new()))
    }
}

/// The object indices an attempt took out of the bowl (sorted or released outside it).
fn left_bowl_indices(record: &AttemptRecord) -> Vec<usize> {
    record
        .backend
        .get("left_bowl")
        .and_then(|v| v.as_array())
        .map(|a| a.iter().filter_map(|o| o.get("index")?.as_u64()).map(|i| i as usize).collect())
        .unwrap_or_default()
}

/// The labels the machine releases instead of sorting: two objects (21), a plane or nothing (22).
const REJECT_LABELS: [u8; 2] = [21, 22];

pub fn run(args: Args) -> anyhow::Result<()> {
    ensure!(args.attempts > 0, "--attempts must be at least 1");
    let pile: PileSpec = match &args.objects {
        Some(spec) => spec.parse().context("--objects")?,
        None => PileSpec::paper(),
    };
    let model_path = args.model.clone().unwrap_or_else(default_model);
    let calibration = Calibration::densetact_default();
    let mut classifier = Classifier::load(&ModelFiles::new(&model_path), Some(&calibration))
        .with_context(|| format!("--model {}", model_path.display()))?;
    args.scoring.apply(&mut classifier);
    let config = match &args.config {
        Some(path) => DemoConfig::load(path)?,
        None => DemoConfig::default(),
    };
    check_writable(&args.out)?;
    let sensors = if args.one_sensor { "right" } else { "both" };
    let mut configuration = format!(
        "sim seed={} pile={pile} model-weights-fnv1a={} act-on={sensors} closing={} singulation={}",
        args.seed,
        classifier.meta().weights_fnv1a,
        closing_name(closing(&args, &config).as_ref()),
        singulation(&args, &config).describe()
    );
    // Runs before the plane rule released every 22; their headers name neither the rule nor a
    // config digest, so this binary does not resume them (`plane_max_extent_m = inf` in a
    // config file adds a digest).
    if config.plane_max_extent_m.is_finite() {
        configuration.push_str(&format!(" plane-overruled-above={:.1}mm", config.plane_max_extent_m * 1e3));
    }
    // Runs before the half-turn mean scored single crops and name nothing, so they resume only
    // with `--no-half-turn-average`.
    if classifier.averages_half_turns() {
        configuration.push_str(" crops=half-turn-mean");
    }
    // A run on the built-in parameters names no digest, so its header reads as before `--config`.
    if config != DemoConfig::default() {
        configuration.push_str(&format!(" config-fnv1a={}", config.digest()));
    }
    let header = RunHeader::new(configuration);
    let records_path = args.out.join("records.jsonl");
    let (mut writer, mut records) = open_records(&records_path, &header, args.resume)?;
    let started = Instant::now();
    if records.len() < args.attempts {
        let mut cell = DemoCell::build(&args, &config, &pile, &calibration, &records, classifier)?;
        cell.run(&args, &mut writer, &mut records)?;
    } else {
        eprintln!("{} already holds {} attempts: rewriting the report", records_path.display(), records.len());
    }
    let report = RunReport::new(&records, &REJECT_LABELS, !args.one_sensor);
    let title = format!(
        "Simulated cell, seed {}, pile {pile}, model `{}`, {} attempts; {:.0} s wall clock for this invocation.",
        args.seed,
        model_path.display(),
        records.len(),
        started.elapsed().as_secs_f64()
    );
    let path = report::write_report(&args.out, &report, &title, sample_frames(&records, &args.out))
        .map_err(anyhow::Error::msg)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report, &path);
    }
    Ok(())
}

/// The saved RGB frames, relative to the report's folder, with captions.
fn sample_frames(records: &[AttemptRecord], out: &Path) -> Vec<(String, PathBuf)> {
    records
        .iter()
        .flat_map(|r| {
            r.frames.iter().filter(|p| p.to_string_lossy().ends_with("_rgb.png")).map(move |p| (r.attempt, p))
        })
        .filter_map(|(attempt, p)| {
            let relative = p.strip_prefix(out).ok()?.to_path_buf();
            Some((format!("attempt {attempt}: {}", p.file_name()?.to_string_lossy()), relative))
        })
        .collect()
}

/// The simulated cell and the state machine on it.
struct DemoCell {
    sim: SimCell,
    pipeline: Pipeline,
}

impl DemoCell {
    /// Drops the pile, takes out what the finished `records` took out, and wires the pipeline.
    fn build(
        args: &Args,
        demo: &DemoConfig,
        pile: &PileSpec,
        calibration: &Calibration,
        records: &[AttemptRecord],
        classifier: Classifier,
    ) -> anyhow::Result<Self> {
        eprintln!("dropping the pile ({} objects) into the bowl…", pile.total());
        let config = WorldConfig { seed: args.seed, pile: pile.clone(), ..demo.world.clone() };
        let mut world = SimWorld::new(config, calibration.clone()).context("building the simulated cell")?;
        for index in records.iter().flat_map(left_bowl_indices) {
            world.remove_object(index);
        }
        let config = pipeline_config(&world, args, demo)?;
        let controller = InHandController::new(demo.inhand.clone(), world.gripper().model().clone())?;
        let sim = SimCell::new(world);
        let cell = sim.pipeline_cell();
        let algorithms = Algorithms {
            perceiver: Perceiver::new(calibration, demo.perception)?,
            controller,
            classifier: Box::new(classifier),
        };
        let frames = FrameSink { dir: args.out.join("frames"), attempts: args.save_frames };
        Ok(Self { sim, pipeline: Pipeline { cell, algorithms, config, frames: Some(frames) } })
    }

    /// Runs the attempts `records.len()..args.attempts`, appending each record as it ends.
    fn run(&mut self, args: &Args, writer: &mut RecordWriter, records: &mut Vec<AttemptRecord>) -> anyhow::Result<()> {
        let bar = ProgressBar::new(args.attempts as u64).with_position(records.len() as u64);
        bar.set_style(ProgressStyle::with_template("attempt {pos}/{len} {bar:30} {msg}  {elapsed} (eta {eta})")?);
        let mut start = records.last().map_or(Start::Initial, |r| Start::after(&r.outcome));
        for attempt in records.len()..args.attempts {
            let left_before = self.sim.world().left_bowl().len();
            self.sim.world().set_capture_counter((attempt as u64) << 20);
            let (mut record, next) = self.pipeline.run_attempt(attempt, start);
            let left: Vec<_> = self.sim.world().left_bowl()[left_before..].to_vec();
            record.backend.insert("left_bowl".into(), serde_json::to_value(left)?);
            writer.append(&record)?;
            records.push(record);
            let last = records.last().expect("just pushed");
            let r = RunReport::new(records, &REJECT_LABELS, !args.one_sensor);
            let running = format!(
                "success {:.0} % (right only) / {:.0} % (both)",
                100.0 * r.right_only.success_rate,
                100.0 * r.both.success_rate
            );
            if bar.is_hidden() {
                eprintln!("attempt {attempt}: {:?}, held {:?}; {running}", last.outcome, last.ground_truth_labels);
            }
            bar.set_message(running);
            bar.inc(1);
            if let Outcome::SafeStop { reason } = &last.outcome {
                super::say(&bar, format!("safe stop in attempt {attempt}: {reason}"));
                break;
            }
            start = next;
        }
        bar.finish();
        Ok(())
    }
}

fn print_summary(report: &RunReport, path: &Path) {
    println!(
        "attempts {}: grasps sensed {}, failed grasps {}, lost in control {}, safe stops {}",
        report.attempts, report.grasps_sensed, report.failed_grasps, report.lost_in_control, report.safe_stops
    );
    for s in [&report.right_only, &report.both] {
        println!(
            "{}: success {:.1} % ({} of {}; {}), extracted and sorted {:.1} % ({}), two objects or plane {}, \
             misclassified {}",
            s.name,
            100.0 * s.success_rate,
            s.successes,
            report.attempts,
            s.success_interval,
            100.0 * s.extracted_rate,
            s.extracted,
            s.rejected,
            s.misclassified
        );
    }
    println!("{}", pinch_pipeline::report::comparison_sentence(&report.both_against_right));
    let overrules = &report.plane_overrules;
    if overrules.attempts > 0 {
        println!(
            "planes (22) overruled by the joints: {} attempts, {} holding one object, {} sorted into its own bin",
            overrules.attempts, overrules.one_object_held, overrules.succeeded
        );
    }
    println!(
        "paper: 88 % (198 of 225) extracted and classified, right or wrong; 12 failed grasps, 12 two screws or a plane"
    );
    println!("{:.2} s per attempt; report: {}", report.mean_attempt_wall_s, path.display());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> anyhow::Result<DemoConfig> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cell.toml");
        std::fs::write(&path, text).unwrap();
        DemoConfig::load(&path)
    }

    #[test]
    fn a_config_file_changes_only_what_it_names() {
        let config =
            load("contact_stop_force_n = 5.0\n[grasp]\ngrasp_depth_m = 0.002\n[world.gel]\nfriction = 0.8\n").unwrap();
        let mut expected = DemoConfig { contact_stop_force_n: 5.0, ..DemoConfig::default() };
        expected.grasp.grasp_depth_m = 0.002;
        expected.world.gel.friction = 0.8;
        assert_eq!(config, expected);
        assert_ne!(config.digest(), DemoConfig::default().digest());
        assert_eq!(load("").unwrap(), DemoConfig::default());
    }

    #[test]
    fn a_section_that_sets_one_key_keeps_the_demos_other_values() {
        let config = load("[inhand]\nmax_steps = 300\n").unwrap();
        assert_eq!(config.inhand.max_steps, 300);
        assert_eq!(config.inhand.target_deformation_m, DEMO_HOLD_DEFORMATION_M);
        assert_ne!(DEMO_HOLD_DEFORMATION_M, InHandConfig::default().target_deformation_m);
        assert_eq!(load("[inhand]\ntarget_deformation_m = 0.005\n").unwrap().inhand.target_deformation_m, 0.005);
        let err = load("[inhand]\ntarget_deformaton_m = 0.005\n").unwrap_err();
        assert!(format!("{err:#}").contains("target_deformaton_m"), "{err:#}");
    }

    #[test]
    fn a_closing_that_cannot_close_is_refused() {
        let err = load("[closing]\nstart_separation_m = 0.02\nmin_separation_m = 0.03\n").unwrap_err();
        assert!(err.to_string().contains("closing: `min_separation_m`"), "{err}");
        let err = load("[closing]\nstep_m = 0.0\n").unwrap_err();
        assert!(err.to_string().contains("`step_m` must be a positive length"), "{err}");
        let err = load("[closing]\nsqueeze_m = -0.001\n").unwrap_err();
        assert!(err.to_string().contains("`squeeze_m` must be a length ≥ 0"), "{err}");
    }

    #[test]
    fn control_lost_frames_must_lie_within_the_step_limit() {
        let limit = InHandConfig::default().max_steps;
        for text in ["control_lost_frames = 0\n".to_string(), format!("control_lost_frames = {}\n", limit + 1)] {
            let err = load(&text).unwrap_err();
            let expected = format!("`control_lost_frames` must be from 1 to the in-hand step limit {limit}");
            assert!(err.to_string().contains(&expected), "{err}");
        }
        assert_eq!(load("control_lost_frames = 3\n").unwrap().control_lost_frames, 3);
    }
}
