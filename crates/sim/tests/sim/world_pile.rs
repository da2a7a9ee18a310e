//! The settled pile: inside the bowl, at rest while nothing touches it, reproducible per seed,
//! and the camera sees the pile but not the transparent bowl.

use pinch_sim::world::{AttemptConfig, AttemptTools, PileSpec, SimWorld, WorldConfig, run_attempt};
use pinch_tactile::sensor::Calibration;

fn world(seed: u64) -> SimWorld {
    let config = WorldConfig { seed, pile: "3:8,6:8,8:8,1:12,5:12,7:12".parse().unwrap(), ..WorldConfig::default() };
    SimWorld::new(config, Calibration::densetact_default()).unwrap()
}

#[test]
fn settled_pile_is_in_the_bowl_and_at_rest() {
    let mut world = world(3);
    let report = world.settle_report().unwrap();
    assert_eq!(report.dropped, 60);
    assert!(report.escaped <= 2, "{} objects bounced out of the bowl", report.escaped);
    let floor = world.config().bowl.floor_z();
    for (i, _) in world.remaining() {
        let p = world.object_pose(i).translation.vector;
        assert!(world.inside_bowl(&p), "object {i} at {p:?} is outside the bowl");
        assert!(p.z > floor - 1e-3, "object {i} sank through the bowl floor: z = {}", p.z);
    }
    // The gripper is 0.6 m above the table: one second passes and nothing moves faster than 1 mm/s.
    let before: Vec<_> = world.remaining().map(|(i, _)| (i, world.object_pose(i).translation.vector)).collect();
    world.run_for(1.0);
    for (i, p) in before {
        let speed = (world.object_pose(i).translation.vector - p).norm() / 1.0;
        assert!(speed < 1e-3, "object {i} moved at {:.2} mm/s", speed * 1e3);
    }
}

/// Issue #5's check on the default pile, once rapier steps it: settled, every object is slower
/// than 1 mm/s; woken under the attempt's settings (1 ms, one substep) with no gripper near,
/// none moves more than 0.1 mm in 2 s, and none is below the bowl's floor. Before the world
/// was simulated in millimetres and its contacts resisted rolling, 259 of these 450 objects
/// moved more than 1 mm (max 6 mm), and the 2 s wait after each closing never ended early.
#[test]
fn woken_default_pile_keeps_still() {
    let config = WorldConfig { seed: 1, ..WorldConfig::default() };
    let mut world = SimWorld::new(config, Calibration::densetact_default()).unwrap();
    let report = world.settle_report().unwrap();
    assert!(report.max_speed_m_s < 1e-3, "settled, the fastest object moves at {} mm/s", report.max_speed_m_s * 1e3);
    let before: Vec<_> = world.remaining().map(|(i, _)| (i, world.object_pose(i).translation.vector)).collect();
    world.run_pile_awake_for(2.0);
    let moved_mm: Vec<f64> =
        before.iter().map(|(i, p)| (world.object_pose(*i).translation.vector - p).norm() * 1e3).collect();
    let max_mm = moved_mm.iter().cloned().fold(0.0, f64::max);
    assert!(
        max_mm < 0.1,
        "{} of {} objects moved more than 0.1 mm in 2 s, max {max_mm:.2} mm",
        moved_mm.iter().filter(|&&m| m > 0.1).count(),
        moved_mm.len()
    );
    let fastest = world.remaining().map(|(i, _)| world.object_speed(i)).fold(0.0, f64::max);
    assert!(fastest < 1e-3, "the fastest object moves at {:.2} mm/s", fastest * 1e3);
    let floor = world.config().bowl.floor_z();
    for (i, _) in world.remaining() {
        let z = world.object_pose(i).translation.vector.z;
        assert!(z > floor, "object {i} is below the bowl's floor: z = {z}");
    }
}

#[test]
fn depth_camera_sees_the_pile_through_the_transparent_bowl() {
    let mut world = world(4);
    let frame = world.capture_depth();
    let k = frame.intrinsics;
    assert_eq!((k.width, k.height), (424, 240));
    let valid = frame.depth_m.iter().filter(|z| z.is_finite()).count();
    let missing = frame.depth_m.len() - valid;
    assert!(missing > frame.depth_m.len() / 200, "a D435 frame has missing returns; this one has {missing}");
    // Back-project: no point lies on the bowl's wall, which is transparent.
    let bowl = world.config().bowl;
    let points = pinch_control::grasp::frame_points_w(&frame).unwrap();
    let on_wall = points
        .iter()
        .filter(|p| {
            let r = p.x.hypot(p.y);
            p.z > bowl.floor_z() + 0.035 && (r - bowl.inner_radius_at(p.z)).abs() < 0.002
        })
        .count();
    assert!(on_wall < 20, "{on_wall} depth points lie on the transparent wall");
    let in_bowl_high = points.iter().filter(|p| p.x.hypot(p.y) < 0.04 && p.z > bowl.floor_z() + 0.004).count();
    assert!(in_bowl_high > 200, "the pile shows only {in_bowl_high} points");
}

/// One grasp attempt on the pile of `seed`: what it planned, sensed and held, and where every
/// object of the pile lies afterwards.
fn attempt_outcome(seed: u64) -> impl PartialEq + std::fmt::Debug {
    let mut w = world(seed);
    let config = AttemptConfig { run_inhand: false, ..AttemptConfig::default() };
    let tools = AttemptTools::new(&w, &config).unwrap();
    let o = run_attempt(&mut w, &tools, &config, 0, None).unwrap();
    // The default attempt closes by touch, as the pipeline does, between 40 and 26 mm.
    let closing = o.closing.expect("the default attempt closes by touch");
    assert!((0.026..=0.040).contains(&closing.closed_to_m), "{closing:?}");
    let summary = (o.sensed_held, o.clusters_right, o.clusters_left, o.truth_labels, o.physics_steps);
    let poses: Vec<_> = w.remaining().map(|(i, _)| w.object_pose(i)).collect();
    (o.plan.map(|p| p.p_mean_w), closing, summary, poses)
}

#[test]
fn same_seed_same_attempt() {
    assert_eq!(attempt_outcome(5), attempt_outcome(5));
}

/// rapier runs with its `parallel` feature on rayon's current pool, and its results do not depend
/// on that pool's size, so a seed gives the same world on any machine. The pile is large enough
/// (hundreds of contact manifolds while it drops, settles and is stepped with every object
/// dynamic) for rapier to split its contact updates and its solver over the three threads.
#[test]
fn the_same_pile_on_one_thread_and_on_three() {
    let on_threads = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let pile = "3:25,6:25,8:25,1:50,5:50,7:50".parse().unwrap();
            let mut w = SimWorld::new(
                WorldConfig { seed: 7, pile, ..WorldConfig::default() },
                Calibration::densetact_default(),
            )
            .unwrap();
            w.set_all_dynamic();
            for _ in 0..50 {
                w.step_physics_only();
            }
            w.remaining().map(|(i, _)| w.object_pose(i)).collect::<Vec<_>>()
        })
    };
    assert_eq!(on_threads(1), on_threads(3));
}

#[test]
fn bad_object_specs_are_refused() {
    assert!("3:10,99:1".parse::<PileSpec>().unwrap_err().to_string().contains("unknown object label 99"));
    assert!("3:-2".parse::<PileSpec>().unwrap_err().to_string().contains("negative"));
}
