//! The simulated cell behind pinch-core's device traits.

use pinch_core::{Arm, DepthCamera, DeviceError, Gripper, TactileSensor};
use pinch_sim::world::{PileSpec, SimCell, SimWorld, WorldConfig};
use pinch_tactile::sensor::Calibration;

#[test]
fn devices_drive_the_world() {
    let config = WorldConfig { pile: PileSpec(vec![(3, 1)]), ..WorldConfig::default() };
    let cell = SimCell::new(SimWorld::empty(config, Calibration::densetact_default()).unwrap());
    let (mut arm, mut gripper, mut right, mut camera) =
        (cell.arm(), cell.gripper(), cell.tactile(0), cell.depth_camera());

    let mut target = arm.flange_pose().unwrap();
    target.translation.z = 0.35;
    arm.move_flange_to(&target).unwrap();
    assert!((arm.flange_pose().unwrap().translation.z - 0.35).abs() < 1e-9);
    let mut bad = target;
    bad.translation.x = f64::NAN;
    assert!(matches!(arm.move_flange_to(&bad), Err(DeviceError::InvalidCommand { .. })));

    let closed = cell.world().gripper().model().facing_posture(0.030).unwrap();
    gripper.set_joint_targets(&closed).unwrap();
    let frame = right.capture().unwrap();
    assert_eq!((frame.depth.width(), frame.depth.height()), (frame.rgb.width(), frame.rgb.height()));
    let q = gripper.joint_state().unwrap().gripper_positions().unwrap();
    assert!(
        q.iter().zip(&closed).all(|(a, b)| (a - b).abs() < 1e-9),
        "one frame period (33 ms) at 5.97 rad/s closes the fingers"
    );
    assert!(gripper.set_joint_targets(&[f64::NAN; 8]).is_err());

    let depth = camera.capture().unwrap();
    assert!(depth.depth_m.iter().any(|z| z.is_finite()), "the camera sees the table");
    assert!(depth.stamp_s > frame.stamp_s);
}

#[test]
fn a_screw_carried_over_a_bin_and_let_go_leaves_the_bowl() {
    use nalgebra::{Isometry3, Translation3};
    use pinch_core::{Clock, GroundTruth, MoveEnd};
    let config = WorldConfig { pile: PileSpec(vec![(3, 1)]), ..WorldConfig::default() };
    let cell = SimCell::new(SimWorld::empty(config, Calibration::densetact_default()).unwrap());
    let (mut arm, mut gripper, mut clock, mut truth) = (cell.arm(), cell.gripper(), cell.clock(), cell.ground_truth());
    let mut above = arm.flange_pose().unwrap();
    above.translation.z = 0.30;
    assert_eq!(arm.move_flange_until_contact(&above, 8.0).unwrap(), MoveEnd::Reached, "nothing to touch in the air");
    let closed = cell.world().gripper().model().facing_posture(0.026).unwrap();
    gripper.set_joint_targets(&closed).unwrap();
    clock.wait(0.2).unwrap();
    let screw = {
        let mut world = cell.world();
        let (r, l) = world.gripper().fingertips_w();
        let at = 0.5 * (r.translation.vector + l.translation.vector);
        let rotation = world.gripper().base_w().rotation;
        world.add_object(3, &Isometry3::from_parts(Translation3::from(at), rotation)).unwrap()
    };
    let t0 = clock.now_s();
    clock.wait(0.5).unwrap();
    assert!((clock.now_s() - t0 - 0.5).abs() < 2e-3, "waiting advances simulated time");
    assert_eq!(truth.held_labels(), vec![3]);

    let mut over_bin = above;
    over_bin.translation.x += 0.25;
    arm.move_flange_to(&over_bin).unwrap();
    assert!(cell.world().left_bowl().is_empty(), "a held object is carried, not dropped");
    assert_eq!(truth.held_labels(), vec![3], "held all the way to the bin");
    let open = cell.world().gripper().model().facing_posture(0.045).unwrap();
    gripper.set_joint_targets(&open).unwrap();
    clock.wait(0.5).unwrap();
    let world = cell.world();
    assert_eq!(world.left_bowl().len(), 1);
    assert_eq!((world.left_bowl()[0].index, world.left_bowl()[0].label), (screw, 3));
    assert!(world.left_bowl()[0].position_w[0] > 0.2, "let go over the bin");
    assert!(world.remaining().next().is_none());
    drop(world);
    assert!(truth.held_labels().is_empty());
}
