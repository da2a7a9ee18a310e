//! The compliant fingertips hold a pinched screw under gravity, drop it when they open, and
//! sense nothing when they close on nothing.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pinch_sim::tactile::RenderOptions;
use pinch_sim::world::{PileSpec, SimWorld, WorldConfig};
use pinch_tactile::perceive::{Perceiver, PerceptionConfig};
use pinch_tactile::sensor::Calibration;

fn empty_world() -> SimWorld {
    let config = WorldConfig { pile: PileSpec(vec![(3, 1)]), ..WorldConfig::default() };
    let mut world = SimWorld::empty(config, Calibration::densetact_default()).unwrap();
    // Hold the gripper 0.3 m above the table, pointing down.
    let mut flange = world.home_flange();
    flange.translation.z = 0.30;
    world.gripper_mut().move_flange_to(flange);
    assert!(world.run_until_gripper_settled(10.0));
    world
}

fn close(world: &mut SimWorld, separation_m: f64) {
    let q = world.gripper().model().facing_posture(separation_m).unwrap();
    world.set_joint_targets(&q);
    assert!(world.run_until_gripper_settled(2.0));
}

fn midpoint(world: &SimWorld) -> Vector3<f64> {
    world.gripper().fingertip_midpoint_w()
}

fn clusters(world: &SimWorld, side: usize) -> usize {
    let perceiver = Perceiver::new(world.calibration(), PerceptionConfig::default()).unwrap();
    let render = world.render_fingertip(side, &RenderOptions::default()).unwrap();
    perceiver.perceive_depth(&render.depth).unwrap().clusters.len()
}

#[test]
fn pinched_screw_is_held_for_two_seconds_and_dropped_on_opening() {
    let mut world = empty_world();
    close(&mut world, 0.026);
    // A #10-24 × 1/2" screw across the pinch, its axis along the finger plane (x of G).
    let g = world.gripper().base_w();
    let rotation = g.rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.0);
    let at = midpoint(&world);
    let screw = world.add_object(3, &Isometry3::from_parts(Translation3::from(at), rotation)).unwrap();
    world.run_for(2.0);
    let moved = (world.object_pose(screw).translation.vector - midpoint(&world)).norm();
    assert!(moved < 0.003, "the screw slipped {:.2} mm in 2 s", moved * 1e3);
    assert!(world.objects_between_fingertips().contains(&screw));
    assert!(clusters(&world, 0) > 0 && clusters(&world, 1) > 0, "both sensors see the held screw");

    close(&mut world, 0.050);
    world.run_for(0.3);
    let fell = midpoint(&world).z - world.object_pose(screw).translation.z;
    assert!(fell > 0.05, "the screw fell only {:.1} mm after opening", fell * 1e3);
    assert!(world.objects_between_fingertips().is_empty());
}

#[test]
fn closing_on_nothing_senses_nothing() {
    let mut world = empty_world();
    close(&mut world, 0.026);
    world.run_for(0.1);
    assert!(world.objects_between_fingertips().is_empty());
    assert_eq!(clusters(&world, 0), 0);
    assert_eq!(clusters(&world, 1), 0);
}

/// A callback for trials that keeps nothing.
fn ignore(_: &mut pinch_sim::world::InHandTrial) -> Result<(), pinch_sim::world::WorldError> {
    Ok(())
}

#[test]
fn in_hand_trials_start_where_placed_centre_the_screw_and_repeat_with_the_seed() {
    use pinch_core::dataset::DatasetLayout;
    use pinch_sim::dataset::CapturedPressWriter;
    use pinch_sim::world::{InHandTally, InHandTrialConfig, run_inhand_trials};
    let centred = InHandTrialConfig { max_offset_m: 0.0, ..InHandTrialConfig::default() };
    // A short screw placed on the fingertips' axis starts near centred (its head, pressed in
    // deeper than its shank, pulls the contact estimate a little off the axis).
    let on_axis = run_inhand_trials(&mut empty_world(), &centred, &[6], 1, 5, ignore).unwrap();
    let h = on_axis[0].inhand.as_ref().expect("the pinched screw is sensed");
    assert!(h.first_theta_ab_deg < 12.0, "placed on the fingertips' axis, θ_ab starts at {:.1}°", h.first_theta_ab_deg);
    assert!(on_axis[0].converged(), "{on_axis:?}");
    assert!(on_axis[0].end_frames.is_none(), "frames are kept only when asked for");

    // The end frames of the held screws, written as a dataset as they come.
    let dir = tempfile::tempdir().unwrap();
    let calib = Calibration::densetact_default();
    let mut writer = CapturedPressWriter::create(dir.path(), &calib).unwrap();
    let keeping = InHandTrialConfig { keep_end_frames: true, ..InHandTrialConfig::default() };
    let mut index = 0;
    let first = run_inhand_trials(&mut empty_world(), &keeping, &[3, 6], 2, 5, |t| {
        if let Some(frames) = t.end_frames.take() {
            writer.add(&format!("trial{index}"), t.label, index, &frames).unwrap();
        }
        index += 1;
        Ok::<_, pinch_sim::world::WorldError>(())
    })
    .unwrap();
    let tally = InHandTally::of(&first);
    assert_eq!(tally.sensed, 2, "{first:?}");
    assert!(tally.converged >= 1, "{first:?}");
    assert!(first.iter().all(|t| !t.converged() || t.held_at_end), "a centred screw is still held: {first:?}");
    let held: Vec<u8> =
        first.iter().filter(|t| t.held_at_end && t.inhand.is_some() && !t.unseen()).map(|t| t.label).collect();
    assert_eq!(writer.presses(), held.len());
    writer.finish(vec![("generator".into(), "test".into())]).unwrap();
    let layout = DatasetLayout::new(dir.path());
    let manifest = layout.read_manifest().unwrap();
    assert_eq!(manifest.presses.iter().map(|p| p.label).collect::<Vec<_>>(), held);
    assert!(layout.check_files(&manifest).is_empty(), "{:?}", layout.check_files(&manifest));
    let pressed = layout.read_press(&manifest.presses[0].id).unwrap();
    assert!(pressed.press_depths_m[0] > 0.001, "a held screw dents the gel: {pressed:?}");

    // Rendering the end frames leaves the sensors' noise stream alone: the same seed gives the
    // same trials with and without them.
    let mut again = empty_world();
    let second = run_inhand_trials(&mut again, &InHandTrialConfig::default(), &[3, 6], 2, 5, ignore).unwrap();
    let strip = |ts: &[pinch_sim::world::InHandTrial]| -> Vec<_> {
        ts.iter()
            .map(|t| (t.offset_m, t.inhand.as_ref().map(|h| (h.converged(), h.steps, h.first_theta_ab_deg))))
            .collect()
    };
    assert_eq!(strip(&first), strip(&second), "the same seed gives the same trials");
    assert!(run_inhand_trials(&mut again, &InHandTrialConfig::default(), &[], 1, 0, ignore).is_err());
}
