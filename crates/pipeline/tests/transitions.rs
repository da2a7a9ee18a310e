//! The state machine's transitions, driven through scripted device doubles.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_control::{BowlRegion, GraspConfig, InHandConfig, InHandController};
use pinch_core::{
    Arm, Clock, DepthCamera, DepthFrame, DeviceError, Gripper, GripperJoints, JointState, PinholeIntrinsics, Pose,
    RadialDepth, RgbImage, TactileFrame, TactileSensor,
};
use pinch_kinematics::GripperModel;
use pinch_pipeline::*;
use pinch_tactile::{Perceiver, PerceptionConfig, sensor::Calibration};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

type Log = Arc<Mutex<Vec<String>>>;

fn note(log: &Log, entry: impl Into<String>) {
    log.lock().unwrap().push(entry.into());
}

struct ScriptedArm {
    log: Log,
    fail_on_move: Option<usize>,
    moves: usize,
}

impl Arm for ScriptedArm {
    fn flange_pose(&mut self) -> Result<Pose, DeviceError> {
        Ok(Pose::identity())
    }
    fn move_flange_to(&mut self, target: &Pose) -> Result<(), DeviceError> {
        self.moves += 1;
        if self.fail_on_move == Some(self.moves) {
            return Err(DeviceError::Fault { device: "arm".into(), detail: "protective stop".into(), source: None });
        }
        note(&self.log, format!("move z={:.3}", target.translation.z));
        Ok(())
    }
    fn hold(&mut self) -> Result<(), DeviceError> {
        note(&self.log, "arm hold");
        Ok(())
    }
}

/// Fingers that reach a new target on the `lag_polls`-th reading of the joints after it was
/// commanded (0: at once), or never (`stalled`: as on an object the motor cannot push further);
/// each reading that finds the fingers at a new target is logged.
struct ScriptedGripper {
    log: Log,
    q: GripperJoints,
    target: GripperJoints,
    lag_polls: usize,
    polls_left: usize,
    stalled: bool,
}

impl Gripper for ScriptedGripper {
    fn joint_state(&mut self) -> Result<JointState, DeviceError> {
        if self.q != self.target && !self.stalled {
            self.polls_left = self.polls_left.saturating_sub(1);
            if self.polls_left == 0 {
                self.q = self.target;
                note(&self.log, format!("gripper reached q2={:.6}", self.q[1]));
            }
        }
        Ok(JointState::from_positions(self.q.to_vec()))
    }
    fn set_joint_targets(&mut self, targets: &GripperJoints) -> Result<(), DeviceError> {
        self.target = *targets;
        self.polls_left = self.lag_polls;
        if self.lag_polls == 0 && !self.stalled {
            self.q = *targets;
        }
        note(&self.log, format!("gripper targets q2={:.6}", targets[1]));
        Ok(())
    }
    fn safe_stop(&mut self) -> Result<(), DeviceError> {
        note(&self.log, "gripper safe stop");
        Ok(())
    }
}

/// A camera looking down from 0.6 m at a pile in the bowl, or (`false`) seeing nothing.
struct ScriptedCamera {
    adequate: VecDeque<bool>,
}

fn pile_frame(adequate: bool) -> DepthFrame {
    let intrinsics = PinholeIntrinsics { width: 424, height: 240, fx: 223.0, fy: 223.0, cx: 211.5, cy: 119.5 };
    let pose_w_camera = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.6),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let depth_m = (0..424 * 240)
        .map(|i| {
            let (u, v) = ((i % 424) as f64, (i / 424) as f64);
            let (x, y) = ((u - intrinsics.cx) * 0.57 / intrinsics.fx, -(v - intrinsics.cy) * 0.57 / intrinsics.fy);
            let height = 0.03 + 0.01 * (-((x - 0.02).powi(2) + y * y) / 2e-4).exp();
            if adequate && x * x + y * y < 0.06f64.powi(2) { (0.6 - height) as f32 } else { f32::NAN }
        })
        .collect();
    DepthFrame { intrinsics, depth_m, pose_w_camera, stamp_s: 0.0 }
}

impl DepthCamera for ScriptedCamera {
    fn capture(&mut self) -> Result<DepthFrame, DeviceError> {
        Ok(pile_frame(self.adequate.pop_front().unwrap_or(true)))
    }
}

/// What a fingertip shows: nothing, or a 5 mm dent `offset_rad` off the sensor axis.
#[derive(Debug, Clone, Copy)]
enum Touch {
    Nothing,
    Dent { offset_rad: f64 },
}

struct ScriptedSensor {
    calibration: Calibration,
    script: VecDeque<Touch>,
    last: Touch,
}

fn dent_frame(calibration: &Calibration, touch: Touch) -> TactileFrame {
    let reference = calibration.reference_depth();
    let mut r = reference.r_m().to_vec();
    if let Touch::Dent { offset_rad } = touch {
        let centre = Vector3::new(offset_rad.sin(), 0.0, offset_rad.cos());
        for (i, value) in r.iter_mut().enumerate() {
            let (u, v) = ((i as u32 % calibration.width()) as f64, (i as u32 / calibration.width()) as f64);
            if let Some(d) = calibration.pixel_to_direction(u, v) {
                let angle = d.angle(&centre);
                *value -= (0.005 * (1.0 - (angle / 0.3).powi(2))).max(0.0) as f32;
            }
        }
    }
    let depth = RadialDepth::new(reference.width(), reference.height(), r).unwrap();
    TactileFrame { rgb: RgbImage::zeros(depth.width(), depth.height()), depth, stamp_s: 0.0 }
}

impl TactileSensor for ScriptedSensor {
    fn capture(&mut self) -> Result<TactileFrame, DeviceError> {
        if let Some(next) = self.script.pop_front() {
            self.last = next;
        }
        Ok(dent_frame(&self.calibration, self.last))
    }
}

struct NoWait;
impl Clock for NoWait {
    fn now_s(&mut self) -> f64 {
        0.0
    }
    fn wait(&mut self, _seconds: f64) -> Result<(), DeviceError> {
        Ok(())
    }
}

/// Answers the next scripted label for the right sensor's view, and the same again for the
/// fused two-sensor call of the same classification.
struct ScriptedClassifier {
    labels: VecDeque<u8>,
    last: Option<u8>,
}
impl ObjectClassifier for ScriptedClassifier {
    fn classify(&mut self, views: &[TactileView<'_>]) -> Result<Prediction, ClassifierError> {
        assert!(!views[0].perception.clusters.is_empty(), "the classifier is only asked about a sensed object");
        if views.len() == 1 {
            self.last = Some(self.labels.pop_front().ok_or("no more scripted labels")?);
        }
        let label = self.last.ok_or("fused call before the right sensor's")?;
        let runner_up = if label == 5 { 6 } else { 5 };
        Ok(Prediction { label, confidence: 0.9, probabilities: [(label, 0.9), (runner_up, 0.1)].into() })
    }
}

struct Truth;
impl GroundTruth for Truth {
    fn held_labels(&mut self) -> Vec<u8> {
        vec![5]
    }
}

#[derive(Default)]
struct Script {
    camera: Vec<bool>,
    right: Vec<Touch>,
    labels: Vec<u8>,
    fail_on_move: Option<usize>,
    /// See [`ScriptedGripper`].
    finger_lag_polls: usize,
    fingers_stall: bool,
}

fn pipeline(script: Script, log: &Log) -> Pipeline {
    let gripper = GripperModel::pinch().unwrap();
    let closed = gripper.facing_posture(0.020).unwrap();
    let open = gripper.facing_posture(0.045).unwrap();
    let calibration = Calibration::densetact_default();
    let sensor = |script: Vec<Touch>| ScriptedSensor {
        calibration: calibration.clone(),
        script: script.into(),
        last: Touch::Nothing,
    };
    let cell = Cell {
        arm: Box::new(ScriptedArm { log: log.clone(), fail_on_move: script.fail_on_move, moves: 0 }),
        gripper: Box::new(ScriptedGripper {
            log: log.clone(),
            q: open,
            target: open,
            lag_polls: script.finger_lag_polls,
            polls_left: 0,
            stalled: script.fingers_stall,
        }),
        camera: Box::new(ScriptedCamera { adequate: script.camera.into() }),
        right_sensor: Box::new(sensor(script.right)),
        left_sensor: Box::new(sensor(vec![])),
        clock: Box::new(NoWait),
        ground_truth: Some(Box::new(Truth)),
    };
    let algorithms = Algorithms {
        perceiver: Perceiver::new(&calibration, PerceptionConfig::default()).unwrap(),
        controller: InHandController::new(InHandConfig::default(), gripper).unwrap(),
        classifier: Box::new(ScriptedClassifier { labels: script.labels.into(), last: None }),
    };
    let bin = Pose::translation(0.4, 0.2, 0.3);
    let config = PipelineConfig {
        grasp: GraspConfig::default(),
        bowl: BowlRegion { rim_centre_w: Point3::new(0.0, 0.0, 0.06), rim_radius_m: 0.075 },
        flange_to_gripper: Isometry3::identity(),
        open_posture: open,
        closed_posture: closed,
        contact_stop_force_n: 8.0,
        sense_wait_s: 0.3,
        tactile_closing: None,
        finger_wait: FingerWait::default(),
        control_lost_frames: 1,
        max_detect_frames: 4,
        reject_labels: vec![21, 22],
        plane_max_extent_m: None,
        // The paper's release; the singulation tests turn it on.
        singulation: Singulation::off(),
        use_both_sensors: false,
        bins: BinLayout { bins: vec![(5, bin)], default_bin: Pose::translation(0.4, -0.2, 0.3) },
    };
    Pipeline { cell, algorithms, config, frames: None }
}

/// One attempt of `script` with the tactile closing `closing`, and the devices' log.
fn run_closing(script: Script, closing: TactileClosing) -> (AttemptRecord, Log) {
    let log = Log::default();
    let mut p = pipeline(script, &log);
    p.config.tactile_closing = Some(closing);
    let (record, _) = p.run_attempt(0, Start::Initial);
    (record, log)
}

fn states(record: &AttemptRecord) -> Vec<State> {
    record.states.iter().map(|v| v.state).collect()
}

fn assert_legal(record: &AttemptRecord) {
    for pair in record.states.windows(2) {
        assert!(pair[0].state.may_go_to(pair[1].state), "{:?} → {:?}", pair[0].state, pair[1].state);
    }
}

fn run(script: Script) -> (AttemptRecord, Start, Vec<String>) {
    let log = Log::default();
    let mut p = pipeline(script, &log);
    let (record, next) = p.run_attempt(0, Start::Initial);
    assert_legal(&record);
    let entries = log.lock().unwrap().clone();
    (record, next, entries)
}

const CENTRED: Touch = Touch::Dent { offset_rad: 0.0 };

#[test]
fn a_good_attempt_visits_every_state_and_sorts() {
    let (record, next, log) =
        run(Script { camera: vec![true], right: vec![CENTRED], labels: vec![5], ..Script::default() });
    use State::*;
    assert_eq!(states(&record), vec![Initial, Detect, ReadyForGrasp, Grasp, Control, Classification, Sort]);
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_eq!((record.grasp_sensed, record.ground_truth_labels.clone()), (Some(true), Some(vec![5])));
    assert_eq!(record.prediction.as_ref().map(|p| p.label), Some(5));
    assert_eq!(next, Start::Initial);
    assert!(log.iter().any(|e| e == "move z=0.300"), "moved to label 5's bin: {log:?}");
}

#[test]
fn inadequate_depth_frames_keep_detecting() {
    let (record, _, _) =
        run(Script { camera: vec![false, false, true], right: vec![CENTRED], labels: vec![5], ..Script::default() });
    assert_eq!(record.states.iter().filter(|v| v.state == State::Detect).count(), 3);
    assert!(record.states[1].exit_reason.contains("inadequate"), "{}", record.states[1].exit_reason);
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    let (stopped, _, log) = run(Script { camera: vec![false; 9], right: vec![], labels: vec![], ..Script::default() });
    assert!(
        matches!(stopped.outcome, Outcome::SafeStop { ref reason } if reason.contains("no usable depth frame after 4"))
    );
    assert!(log.contains(&"gripper safe stop".to_string()) && log.contains(&"arm hold".to_string()));
}

#[test]
fn a_failed_grasp_returns_to_detect() {
    let (record, next, _) =
        run(Script { camera: vec![true], right: vec![Touch::Nothing], labels: vec![], ..Script::default() });
    assert_eq!(record.outcome, Outcome::GraspFailed);
    assert_eq!(record.grasp_sensed, Some(false));
    assert_eq!(states(&record).last(), Some(&State::Grasp));
    assert_eq!(next, Start::Detect, "the paper's graph: grasp → detect");
}

#[test]
fn two_screws_or_a_plane_return_to_initial() {
    for label in [21, 22] {
        let (record, next, log) =
            run(Script { camera: vec![true], right: vec![CENTRED], labels: vec![label], ..Script::default() });
        assert_eq!(record.outcome, Outcome::Rejected { label });
        assert_eq!(states(&record).last(), Some(&State::Classification));
        assert_eq!(next, Start::Initial);
        assert!(log.last().is_some_and(|e| e.starts_with("gripper targets")), "released: {log:?}");
    }
}

#[test]
fn a_plane_the_joints_contradict_is_sorted_as_the_next_class() {
    // Fingers stalled at the open posture hold the fingertips 45 mm apart, as an object would;
    // fingers that reach the 20 mm closing press the gels together.
    for (stalled, outcome) in [(true, Outcome::Sorted { label: 5 }), (false, Outcome::Rejected { label: 22 })] {
        let log = Log::default();
        let script = Script {
            camera: vec![true],
            right: vec![CENTRED],
            labels: vec![22],
            fingers_stall: stalled,
            ..Script::default()
        };
        let mut p = pipeline(script, &log);
        p.config.plane_max_extent_m = Some(0.002);
        let (record, _) = p.run_attempt(0, Start::Initial);
        assert_legal(&record);
        assert_eq!(record.outcome, outcome, "stalled: {stalled}, extent {:?}", record.pinch_extent_m);
        let acted = record.prediction.as_ref().unwrap();
        assert_eq!(acted.probabilities.get(&22), Some(&0.9), "the record keeps what the classifier said");
        if stalled {
            let classified = record.states.iter().find(|v| v.state == State::Classification).unwrap();
            let reason = &classified.exit_reason;
            assert!(reason.contains("not the plane (90 %)") && reason.contains("mm apart"), "{reason}");
        }
    }
}

#[test]
fn losing_the_object_during_control_returns_to_initial() {
    let off_centre = Touch::Dent { offset_rad: 0.35 };
    let (record, _, _) = run(Script {
        camera: vec![true],
        right: vec![off_centre, off_centre, Touch::Nothing],
        labels: vec![],
        ..Script::default()
    });
    assert_eq!(record.outcome, Outcome::LostInControl);
    assert_eq!(states(&record).last(), Some(&State::Control));
    assert!(record.control_steps.unwrap() >= 1);
}

#[test]
fn a_device_error_mid_run_ends_in_the_safe_stop_with_intact_records() {
    let log = Log::default();
    let mut p = pipeline(
        Script {
            camera: vec![true; 4],
            right: vec![CENTRED],
            labels: vec![5, 5],
            fail_on_move: Some(7),
            ..Script::default()
        },
        &log,
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("attempts.jsonl");
    let mut writer = RecordWriter::create(&path, &RunHeader::new("scripted")).unwrap();
    let summary = p.run_attempts(0, 5, &mut writer, |_| {}).unwrap();
    let reason = summary.stopped.expect("the arm fault stops the run");
    assert!(reason.contains("protective stop") && reason.contains("ReadyForGrasp"), "{reason}");
    let (_, records, _) = read_records(&path).unwrap();
    assert_eq!(records.len(), 2);
    assert_eq!(records[0].outcome, Outcome::Sorted { label: 5 });
    assert!(records[1].outcome.is_safe_stop());
    assert!(log.lock().unwrap().contains(&"gripper safe stop".to_string()));
}

/// The log entry of a gripper command that faces the fingertips `separation_m` apart.
fn target_entry(separation_m: f64) -> String {
    let model = GripperModel::pinch().unwrap();
    format!("gripper targets q2={:.6}", model.facing_posture(separation_m).unwrap()[1])
}

/// Asserts that the gripper's targets, from the closing's first command on, face the fingertips
/// at `separations_m` in turn.
fn assert_closing_targets(log: &Log, separations_m: &[f64], why: &str) {
    let expected: Vec<String> = separations_m.iter().map(|&s| target_entry(s)).collect();
    let entries = log.lock().unwrap().clone();
    let start = entries.iter().position(|e| *e == expected[0]).expect("closing starts at 40 mm");
    assert_eq!(entries[start..start + expected.len()], expected[..], "{why}");
}

fn grasp_visit(record: &AttemptRecord) -> &pinch_pipeline::StateVisit {
    record.states.iter().find(|v| v.state == State::Grasp).unwrap()
}

#[test]
fn tactile_closing_stops_at_the_first_sensed_contact_and_squeezes() {
    let nothing = Touch::Nothing;
    let script = Script {
        camera: vec![true],
        right: vec![nothing, nothing, nothing, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    let closing = TactileClosing { step_m: 0.0005, squeeze_m: 0.001, ..TactileClosing::default() };
    let (record, log) = run_closing(script, closing);
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_closing_targets(
        &log,
        &[0.040, 0.0395, 0.039, 0.0385, 0.0375],
        "three empty frames, contact at 38.5 mm, squeeze 1 mm",
    );
}

/// The log entries of the closing, from its first command (40 mm) to `n` targets on.
fn closing_entries(log: &Log, n: usize) -> Vec<String> {
    let first = target_entry(0.040);
    let entries = log.lock().unwrap().clone();
    let start = entries.iter().position(|e| *e == first).expect("closing starts at 40 mm");
    let targets = entries[start..].iter().enumerate().filter(|(_, e)| e.starts_with("gripper targets"));
    let end = targets.map(|(k, _)| start + k).nth(n).unwrap_or(entries.len());
    entries[start..end].to_vec()
}

#[test]
fn each_closing_step_waits_for_the_fingers_before_it_reads_the_sensor() {
    let nothing = Touch::Nothing;
    let script = Script {
        camera: vec![true],
        right: vec![nothing, nothing, CENTRED],
        labels: vec![5],
        finger_lag_polls: 3,
        ..Script::default()
    };
    let (record, log) = run_closing(script, TactileClosing::default());
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    let entries = closing_entries(&log, 3);
    let reached: Vec<String> = entries.iter().map(|e| e.replace("targets", "reached")).collect();
    for k in [0, 2, 4] {
        assert_eq!(entries[k + 1], reached[k], "step {k} is reached before the next is commanded: {entries:?}");
    }
    assert_eq!(entries.len(), 6, "40, 39 and 38 mm, each commanded and reached: {entries:?}");
}

#[test]
fn fingers_stalled_on_an_object_end_the_wait_without_an_error() {
    let script = Script {
        camera: vec![true],
        right: vec![Touch::Nothing, CENTRED],
        labels: vec![5],
        fingers_stall: true,
        ..Script::default()
    };
    let (record, log) = run_closing(script, TactileClosing::default());
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_closing_targets(&log, &[0.040, 0.039], "the pinch is sensed at 39 mm although no step was reached");
    assert!(!log.lock().unwrap().iter().any(|e| e.starts_with("gripper reached")));
}

#[test]
fn tactile_closing_ignores_the_pile_pressed_into_the_gels_underside() {
    let under = Touch::Dent { offset_rad: 70f64.to_radians() };
    let pinched = Touch::Dent { offset_rad: 20f64.to_radians() };
    let script = Script {
        camera: vec![true],
        right: vec![under, under, pinched, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    let (record, log) = run_closing(script, TactileClosing { squeeze_m: 0.001, ..TactileClosing::default() });
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_closing_targets(
        &log,
        &[0.040, 0.039, 0.038, 0.037],
        "two frames pressed from below, pinch at 38 mm, squeeze 1 mm",
    );
    let grasp = grasp_visit(&record);
    assert!(grasp.exit_reason.contains("pinch contact at 38.0 mm, squeezed to 37.0 mm"), "{}", grasp.exit_reason);
}

#[test]
fn the_default_closing_stops_where_it_senses_the_pinch() {
    let pinched = Touch::Dent { offset_rad: 20f64.to_radians() };
    let script = Script {
        camera: vec![true],
        right: vec![Touch::Nothing, pinched, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    let (record, log) = run_closing(script, TactileClosing::default());
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_closing_targets(&log, &[0.040, 0.039, 0.039], "one empty frame, pinch at 39 mm, held there");
    let grasp = grasp_visit(&record);
    assert!(grasp.exit_reason.contains("(pinch contact at 39.0 mm)"), "{}", grasp.exit_reason);
}

/// One attempt, sorted as label 5, whose right and left fingertips read `right` and `left` in
/// turn, with `closing` on a cell reading both sensors or the right one only; the commands sent.
fn run_two_sensors(right: Vec<Touch>, left: Vec<Touch>, both_sensors: bool, closing: TactileClosing) -> Log {
    let (record, log) = run_two_sensors_for_record(right, left, both_sensors, closing);
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    log
}

/// One attempt with scripted right and left fingertips, its record and the devices' log.
fn run_two_sensors_for_record(
    right: Vec<Touch>,
    left: Vec<Touch>,
    both_sensors: bool,
    closing: TactileClosing,
) -> (AttemptRecord, Log) {
    let log = Log::default();
    let script = Script { camera: vec![true], right, labels: vec![5], ..Script::default() };
    let mut p = pipeline(script, &log);
    p.cell.left_sensor = Box::new(ScriptedSensor {
        calibration: Calibration::densetact_default(),
        script: left.into(),
        last: Touch::Nothing,
    });
    p.config.use_both_sensors = both_sensors;
    p.config.tactile_closing = Some(closing);
    let (record, _) = p.run_attempt(0, Start::Initial);
    (record, log)
}

#[test]
fn the_record_gives_the_held_objects_extent_between_the_fingertips() {
    // Both gels dented 5 mm at their apexes from the start: the closing stops at its 40 mm
    // start, control converges at once, and 40 − 2 × 15.5 + 5 + 5 = 19 mm lie between them.
    let extent = |left: Touch, both_sensors: bool| {
        let (record, _) =
            run_two_sensors_for_record(vec![CENTRED], vec![left], both_sensors, TactileClosing::default());
        assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
        record.pinch_extent_m.expect("a contact was seen at the classification")
    };
    let both = extent(CENTRED, true);
    assert!((both - 0.019).abs() < 2e-4, "both dents: {both} m");
    // The left gel untouched: the right dent alone, on the right sensor's own 40 mm stop.
    let right = extent(Touch::Nothing, false);
    assert!((right - 0.014).abs() < 2e-4, "the right dent alone: {right} m");
}

#[test]
fn a_closing_on_both_fingertips_waits_for_the_left_one_too() {
    let pinched = Touch::Dent { offset_rad: 20f64.to_radians() };
    let nothing = Touch::Nothing;
    // The right fingertip senses from 39 mm on; the left one is read only then, and senses
    // from its second reading (38 mm) on.
    let run = |both_sensors: bool, on_both: bool| {
        let closing = TactileClosing { pinch_on_both_fingertips: on_both, ..TactileClosing::default() };
        run_two_sensors(vec![nothing, pinched, pinched, CENTRED], vec![nothing, pinched], both_sensors, closing)
    };
    let both = [0.040, 0.039, 0.038, 0.038];
    assert_closing_targets(&run(true, true), &both, "the left gel senses the pinch at 38 mm");
    let right = [0.040, 0.039, 0.039];
    assert_closing_targets(&run(false, true), &right, "one sensor: the right gel's pinch at 39 mm is enough");
    assert_closing_targets(&run(true, false), &right, "both sensors, closing on the right one alone");
}

#[test]
fn a_pinch_sensed_before_the_fingers_closed_waits_for_the_left_fingertip() {
    let pinched = Touch::Dent { offset_rad: 20f64.to_radians() };
    let nothing = Touch::Nothing;
    // The descent left an object pressed into the right gel: it senses a pinch at the start.
    let run = |both_sensors: bool| {
        let (right, left) = (vec![pinched, pinched, pinched, CENTRED], vec![nothing, nothing, pinched]);
        run_two_sensors(right, left, both_sensors, TactileClosing::default())
    };
    assert_closing_targets(&run(true), &[0.040, 0.039, 0.038, 0.038], "the left gel senses the pinch at 38 mm");
    assert_closing_targets(&run(false), &[0.040, 0.040], "one sensor: the touch at the start is the pinch");
}

#[test]
fn a_pinch_sensed_while_closing_but_not_after_the_lift_is_closed_on_again() {
    let pinched = Touch::Dent { offset_rad: 20f64.to_radians() };
    let nothing = Touch::Nothing;
    let script = || Script {
        camera: vec![true],
        right: vec![nothing, pinched, nothing, nothing, pinched, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    let (record, log) = run_closing(script(), TactileClosing::default());
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    assert_closing_targets(&log, &[0.040, 0.039, 0.039], "pinch at 39 mm");
    let entries = log.lock().unwrap().clone();
    let closing = entries.iter().position(|e| *e == target_entry(0.040)).unwrap();
    let lifted = closing + entries[closing..].iter().position(|e| e.starts_with("move")).unwrap();
    assert_eq!(
        entries[lifted + 1..lifted + 4],
        [target_entry(0.038), target_entry(0.037), target_entry(0.037)],
        "nothing after the lift: closed again from 38 mm to a pinch at 37 mm"
    );
    let grasp = grasp_visit(&record);
    assert!(grasp.exit_reason.contains("closed again (pinch contact at 37.0 mm)"), "{}", grasp.exit_reason);

    let (record, _) = run_closing(script(), TactileClosing { regrip_after_lift: false, ..TactileClosing::default() });
    assert_eq!(record.outcome, Outcome::GraspFailed, "without the regrip the light hold is a failed grasp");
}

#[test]
fn control_rides_out_frames_without_a_contact_up_to_its_limit() {
    let off_centre = Touch::Dent { offset_rad: 0.35 };
    let script = || Script {
        camera: vec![true],
        right: vec![off_centre, off_centre, Touch::Nothing, Touch::Nothing, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    for (lost_frames, expected) in [(3, Outcome::Sorted { label: 5 }), (2, Outcome::LostInControl)] {
        let log = Log::default();
        let mut p = pipeline(script(), &log);
        p.config.control_lost_frames = lost_frames;
        let (record, _) = p.run_attempt(0, Start::Initial);
        assert_eq!(record.outcome, expected, "two empty frames with control_lost_frames = {lost_frames}");
    }
}

#[test]
fn with_both_sensors_the_left_fingertip_leads_control_while_the_right_sees_nothing() {
    let off_centre = Touch::Dent { offset_rad: 0.35 };
    let script = || Script {
        camera: vec![true],
        right: vec![off_centre, off_centre, Touch::Nothing, CENTRED],
        labels: vec![5],
        ..Script::default()
    };
    // Left captures: after the lift, then at the control step where the right sees nothing.
    for (both, left_at_loss, expected) in [
        (true, off_centre, Outcome::Sorted { label: 5 }),
        (true, Touch::Nothing, Outcome::LostInControl),
        (false, off_centre, Outcome::LostInControl),
    ] {
        let log = Log::default();
        let mut p = pipeline(script(), &log);
        p.config.use_both_sensors = both;
        p.cell.left_sensor = Box::new(ScriptedSensor {
            calibration: Calibration::densetact_default(),
            script: vec![off_centre, left_at_loss, CENTRED].into(),
            last: Touch::Nothing,
        });
        let (record, _) = p.run_attempt(0, Start::Initial);
        assert_eq!(record.outcome, expected, "both sensors {both}, left at the right's loss {left_at_loss:?}");
        if expected == (Outcome::Sorted { label: 5 }) {
            assert!(record.control_steps >= Some(2), "the right-led step, the left-led one, then on to centring");
            assert_eq!(record.left_led_control_steps, 1);
        }
    }
}

#[test]
fn a_contact_at_the_edge_of_the_view_ends_the_rolling_and_goes_to_classification() {
    let off_centre = Touch::Dent { offset_rad: 0.35 };
    let near_edge = Touch::Dent { offset_rad: 50f64.to_radians() };
    let log = Log::default();
    let mut p = pipeline(
        Script {
            camera: vec![true],
            right: vec![off_centre, off_centre, near_edge],
            labels: vec![5],
            ..Script::default()
        },
        &log,
    );
    let gripper = p.algorithms.controller.gripper().clone();
    let config = InHandConfig { view_edge_rad: Some(40f64.to_radians()), ..InHandConfig::default() };
    p.algorithms.controller = InHandController::new(config, gripper).unwrap();
    let (record, _) = p.run_attempt(0, Start::Initial);
    assert_legal(&record);
    assert_eq!(record.outcome, Outcome::Sorted { label: 5 });
    let control = record.states.iter().find(|v| v.state == State::Control).unwrap();
    assert!(control.exit_reason.contains("edge of the sensor's view"), "{}", control.exit_reason);
    assert_eq!(record.control_steps, Some(1), "the first frame rolls, the second is at the edge");
}

/// One attempt with the default tactile closing and `singulation`, asserted legal, and the
/// devices' log.
fn run_singulation_logged(right: Vec<Touch>, labels: Vec<u8>, singulation: Singulation) -> (AttemptRecord, Log) {
    let log = Log::default();
    let mut p = pipeline(Script { camera: vec![true], right, labels, ..Script::default() }, &log);
    p.config.tactile_closing = Some(TactileClosing::default());
    p.config.singulation = singulation;
    let (record, next) = p.run_attempt(0, Start::Initial);
    assert_legal(&record);
    assert_eq!(next, Start::Initial);
    (record, log)
}

fn run_singulation(right: Vec<Touch>, labels: Vec<u8>, singulation: Singulation) -> AttemptRecord {
    run_singulation_logged(right, labels, singulation).0
}

fn visit(record: &AttemptRecord, state: State) -> &pinch_pipeline::StateVisit {
    record.states.iter().find(|v| v.state == state).unwrap_or_else(|| panic!("no {state:?} in {record:?}"))
}

#[test]
fn two_objects_are_loosened_on_and_classified_again_before_the_sorting() {
    use State::*;
    let (record, log) = run_singulation_logged(vec![CENTRED], vec![21, 5], Singulation::default());
    assert_eq!(
        states(&record),
        vec![Initial, Detect, ReadyForGrasp, Grasp, Control, Classification, Singulate, Control, Classification, Sort]
    );
    assert_eq!((record.outcome.clone(), record.singulations), (Outcome::Sorted { label: 5 }, 1));
    assert_eq!(record.prediction.as_ref().map(|p| p.label), Some(5), "the record holds the last classification");
    let singulate = visit(&record, Singulate);
    assert_eq!(singulate.exit_reason, "widened the hold by 5.0 mm and closed it again");
    let model = GripperModel::pinch().unwrap();
    let hold = model.facing_posture(0.040).unwrap();
    let wide = model.widened(&hold, 0.005).unwrap();
    let entries = log.lock().unwrap().clone();
    // A facing posture widened is the facing posture 5 mm wider (the open posture, here too).
    let widened = format!("gripper targets q2={:.6}", wide[1]);
    assert!(
        entries.windows(2).any(|w| w[0] == widened && w[1] == target_entry(0.040)),
        "widened, then back to the hold the closing left at 40 mm: {entries:?}"
    );

    let twice = run_singulation(vec![CENTRED], vec![21, 21], Singulation::default());
    assert_eq!(states(&twice)[6..], [Singulate, Control, Classification]);
    assert_eq!((twice.outcome, twice.singulations), (Outcome::Rejected { label: 21 }, 1), "one try, then released");

    let off = run_singulation(vec![CENTRED], vec![21], Singulation::off());
    assert_eq!((states(&off).last(), off.singulations), (Some(&Classification), 0), "the paper's release");
    let plane = run_singulation(vec![CENTRED], vec![22], Singulation::default());
    assert_eq!(plane.outcome, Outcome::Rejected { label: 22 }, "a plane is not singulated");
}

#[test]
fn a_singulation_that_leaves_nothing_held_releases_the_grasp() {
    // Right-sensor frames: the closing's pinch, after the lift, control, classification; then
    // the sensing after the loosening finds nothing.
    let right = vec![CENTRED, CENTRED, CENTRED, CENTRED, Touch::Nothing];
    let record = run_singulation(right, vec![21], Singulation::default());
    assert_eq!(states(&record).last(), Some(&State::Singulate));
    assert_eq!((record.outcome.clone(), record.singulations), (Outcome::Rejected { label: 21 }, 1));
    let singulate = visit(&record, State::Singulate);
    assert!(singulate.exit_reason.ends_with("nothing is held, released as label 21"), "{}", singulate.exit_reason);
}
