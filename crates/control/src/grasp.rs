//! The grasp-pose choice from the wrist depth image, paper §III-C (DESIGN.md, "Grasp pose").
//!
//! From a depth frame: back-project every valid pixel to `W`; keep the points inside the bowl's
//! rim (the bowl itself is transparent and returns nothing); the target is the highest of them;
//! in a 24 mm square (in x–y) around the target take the 800 highest points and their mean
//! p_mean; v = p_mean − p_cen with p_cen the centre of the bowl's rim; θ = atan2(v_x, v_y), the
//! angle the paper gives Franka joint 7. The motion is then: 0.60 m above the table with the
//! gripper open; to the rim centre, turned by θ; advance along v to p_mean; close; wait 2 s; lift.
//!
//! It needs only a [`DepthFrame`] and its intrinsics and pose, never the simulator, so it runs
//! unchanged on a real camera's frames.
//!
//! Orientation convention (ours; the paper shows it only in a figure): the gripper points down
//! (`G`'s z = −z of `W`) and is turned about the vertical so that its finger plane (x of `G`)
//! lies along v and the fingers close across v. Both fingertips then reach the pile side by
//! side instead of one leading into the bowl wall. Measured in simulation (`pinch sim grasp
//! --attempts 100 --seed 1 --no-inhand`, 2026-12-24): one object held in 44 attempts this way,
//! in 28 with the gripper turned by θ + 45° and in 19 by θ + 90° (fingers closing along v), the
//! last with 53 grasps of several objects against 16.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_core::{DepthFrame, Pose};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The bowl as the grasp planner sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BowlRegion {
    /// p_cen: the centre of the bowl's opening rim, in `W`.
    pub rim_centre_w: Point3<f64>,
    /// Inner radius of the rim, metres.
    pub rim_radius_m: f64,
}

/// Every number of the grasp choice and the approach, with the paper's values as defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspConfig {
    /// Side of the square around the target, metres. Paper: 24 mm.
    pub window_m: f64,
    /// How many of the highest points in the window are averaged. Paper: 800.
    pub top_points: usize,
    /// A frame with fewer valid points in the window than this is inadequate (the `detect`
    /// state loops). The paper's 800 assumes a 1280×720 stream; at 424×240 a 24 mm square at
    /// 0.5 m holds ~100 pixels, so the default asks for 30 and averages what there is.
    pub min_window_points: usize,
    /// A frame with fewer valid points inside the rim than this is inadequate.
    pub min_bowl_points: usize,
    /// Points within this distance of the rim are ignored (depth edges at the wall), metres.
    pub rim_margin_m: f64,
    /// Height of the flange above the table at the start, metres. Paper: 0.60 m.
    pub start_height_m: f64,
    /// How far below p_mean the fingertip centres aim before closing, metres; negative: above.
    /// The default aims 3 mm above p_mean. On a pile of screws p_mean lies 10–17 mm below the
    /// highest point, since the window's mean takes in the gaps between objects, which the
    /// 31 mm fingertips cannot enter: aimed lower, the gels press the pile's crests, the closing
    /// meets them before anything lies between the apexes, and the lift takes nothing.
    /// Single objects held out of 30 attempts of `pinch sim grasp --seed S --no-inhand` on the
    /// default pile (2026-12-24), seeds 1 and 2, where it was chosen: 10 and 5 aimed 4 mm below
    /// p_mean (the default before), 20 and 10 at 3 mm above, 17 and 10 at 6 mm above, 14 and 10
    /// at 9 mm above. On seeds 3–6, not used to choose it, 4 mm below and 3 mm above both held
    /// one object in 41 of 120; two or more in 17 and 13; attempts are about a third shorter.
    /// It is kept for that: never worse, fewer clumps, less time.
    pub grasp_depth_m: f64,
    /// How high the flange lifts after the hold, metres.
    pub lift_m: f64,
    /// The wait after closing before the lift, seconds. Paper: 2 s.
    pub hold_s: f64,
    /// The point between the fingertips in `G`, metres: it is placed at p_mean.
    pub tool_point_g: [f64; 3],
}

impl Default for GraspConfig {
    fn default() -> Self {
        Self {
            window_m: 0.024,
            top_points: 800,
            min_window_points: 30,
            min_bowl_points: 200,
            rim_margin_m: 0.004,
            start_height_m: 0.60,
            grasp_depth_m: -0.003,
            lift_m: 0.15,
            hold_s: 2.0,
            tool_point_g: [0.0, 0.0, 0.116],
        }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum GraspError {
    /// The frame does not show enough of the pile: the `detect` state should take another.
    #[error("inadequate depth frame: {0}")]
    InadequateFrame(String),
    #[error("depth frame is malformed: {0}")]
    MalformedFrame(String),
    #[error("grasp config: {0}")]
    Config(String),
}

/// The chosen grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GraspPlan {
    /// The highest point of the pile inside the bowl, `W`.
    pub target_w: Point3<f64>,
    /// Mean of the highest points in the window around the target, `W`.
    pub p_mean_w: Point3<f64>,
    /// v = p_mean − p_cen.
    pub v_w: Vector3<f64>,
    /// θ = atan2(v_x, v_y), radians.
    pub theta_rad: f64,
    /// How many points were averaged into p_mean.
    pub points_averaged: usize,
    /// Valid points seen inside the rim.
    pub bowl_points: usize,
}

/// Back-projects every valid pixel into `W`.
pub fn frame_points_w(frame: &DepthFrame) -> Result<Vec<Point3<f64>>, GraspError> {
    let k = frame.intrinsics;
    let expected = k.width as usize * k.height as usize;
    if frame.depth_m.len() != expected {
        return Err(GraspError::MalformedFrame(format!(
            "{} depth values for {}×{} intrinsics",
            frame.depth_m.len(),
            k.width,
            k.height
        )));
    }
    if !(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite()) {
        return Err(GraspError::MalformedFrame(format!("focal lengths must be positive, got fx {} fy {}", k.fx, k.fy)));
    }
    let mut points = Vec::with_capacity(expected / 2);
    for (i, &z) in frame.depth_m.iter().enumerate() {
        if !(z.is_finite() && z > 0.0) {
            continue;
        }
        let (u, v) = ((i % k.width as usize) as f64, (i / k.width as usize) as f64);
        let z = f64::from(z);
        let camera = Point3::new((u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z);
        points.push(frame.pose_w_camera * camera);
    }
    Ok(points)
}

/// Chooses the grasp from one depth frame.
pub fn plan_grasp(frame: &DepthFrame, bowl: &BowlRegion, config: &GraspConfig) -> Result<GraspPlan, GraspError> {
    config.validate()?;
    let inside = bowl.rim_radius_m - config.rim_margin_m;
    let centre = bowl.rim_centre_w;
    let horizontal = |p: &Point3<f64>| ((p.x - centre.x).powi(2) + (p.y - centre.y).powi(2)).sqrt();
    let in_bowl: Vec<Point3<f64>> = frame_points_w(frame)?.into_iter().filter(|p| horizontal(p) <= inside).collect();
    if in_bowl.len() < config.min_bowl_points {
        return Err(GraspError::InadequateFrame(format!(
            "{} valid points inside the bowl rim, need {}",
            in_bowl.len(),
            config.min_bowl_points
        )));
    }
    let target = *in_bowl.iter().max_by(|a, b| a.z.total_cmp(&b.z)).expect("in_bowl is not empty");
    let half = 0.5 * config.window_m;
    let mut window: Vec<Point3<f64>> =
        in_bowl.iter().filter(|p| (p.x - target.x).abs() <= half && (p.y - target.y).abs() <= half).copied().collect();
    if window.len() < config.min_window_points {
        return Err(GraspError::InadequateFrame(format!(
            "{} valid points in the {:.0} mm window around the highest point, need {}",
            window.len(),
            config.window_m * 1e3,
            config.min_window_points
        )));
    }
    window.sort_by(|a, b| b.z.total_cmp(&a.z));
    window.truncate(config.top_points);
    let p_mean = Point3::from(window.iter().map(|p| p.coords).sum::<Vector3<f64>>() / window.len() as f64);
    let v = p_mean - centre;
    Ok(GraspPlan {
        target_w: target,
        p_mean_w: p_mean,
        v_w: v,
        theta_rad: v.x.atan2(v.y),
        points_averaged: window.len(),
        bowl_points: in_bowl.len(),
    })
}

impl GraspConfig {
    pub fn validate(&self) -> Result<(), GraspError> {
        let positive = [("window_m", self.window_m), ("start_height_m", self.start_height_m), ("lift_m", self.lift_m)];
        if let Some((name, v)) = pinch_core::params::first_not_positive(&positive) {
            return Err(GraspError::Config(format!("`{name}` must be positive, got {v}")));
        }
        let non_negative = [("hold_s", self.hold_s), ("rim_margin_m", self.rim_margin_m)];
        if let Some((name, v)) = pinch_core::params::first_negative(&non_negative) {
            return Err(GraspError::Config(format!("`{name}` must be ≥ 0, got {v}")));
        }
        if !self.grasp_depth_m.is_finite() {
            return Err(GraspError::Config(format!("`grasp_depth_m` must be finite, got {}", self.grasp_depth_m)));
        }
        if self.top_points == 0 || self.min_window_points == 0 || self.min_bowl_points == 0 {
            return Err(GraspError::Config(
                "`top_points`, `min_window_points` and `min_bowl_points` must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// One step of the approach, in the order they are executed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum ApproachStep {
    OpenGripper,
    /// Move the flange to `T_W_F`.
    MoveFlange {
        target_w_flange: Pose,
        stage: ApproachStage,
    },
    CloseGripper,
    Wait {
        seconds: f64,
    },
}

/// What a flange motion is for (for logs and records).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ApproachStage {
    /// 0.60 m above the table, over the bowl.
    Start,
    /// At the rim centre, turned by θ.
    RimCentre,
    /// Advanced along v to p_mean.
    Grasp,
    Lift,
}

/// The gripper orientation in `W`: pointing down, finger plane along v (see the module docs).
pub fn gripper_orientation(theta_rad: f64) -> UnitQuaternion<f64> {
    // R0 maps G's x to +y of W and G's z to −z of W; the yaw by −θ then maps W's +y onto v̂.
    let r0 = UnitQuaternion::from_basis_unchecked(&[
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, -1.0),
    ]);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -theta_rad) * r0
}

/// The flange pose that puts the tool point (between the fingertips) at `tool_w` with the
/// gripper turned by θ, for a gripper mounted at `T_F_G` on the flange.
pub fn flange_pose_for_tool(
    tool_w: &Point3<f64>,
    theta_rad: f64,
    config: &GraspConfig,
    flange_to_gripper: &Isometry3<f64>,
) -> Pose {
    let rotation = gripper_orientation(theta_rad);
    let tool_g = Vector3::from(config.tool_point_g);
    let gripper_w = Isometry3::from_parts(Translation3::from(tool_w.coords - rotation * tool_g), rotation);
    gripper_w * flange_to_gripper.inverse()
}

/// The paper's approach sequence for a plan.
pub fn approach_waypoints(
    plan: &GraspPlan,
    bowl: &BowlRegion,
    config: &GraspConfig,
    flange_to_gripper: &Isometry3<f64>,
) -> Vec<ApproachStep> {
    let at = |tool: Point3<f64>, theta: f64| flange_pose_for_tool(&tool, theta, config, flange_to_gripper);
    let mut start = at(bowl.rim_centre_w, 0.0);
    start.translation.z = config.start_height_m;
    let grasp_tool = plan.p_mean_w - Vector3::z() * config.grasp_depth_m;
    let mut lift = at(grasp_tool, plan.theta_rad);
    lift.translation.z += config.lift_m;
    vec![
        ApproachStep::OpenGripper,
        ApproachStep::MoveFlange { target_w_flange: start, stage: ApproachStage::Start },
        ApproachStep::MoveFlange {
            target_w_flange: at(bowl.rim_centre_w, plan.theta_rad),
            stage: ApproachStage::RimCentre,
        },
        ApproachStep::MoveFlange { target_w_flange: at(grasp_tool, plan.theta_rad), stage: ApproachStage::Grasp },
        ApproachStep::CloseGripper,
        ApproachStep::Wait { seconds: config.hold_s },
        ApproachStep::MoveFlange { target_w_flange: lift, stage: ApproachStage::Lift },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use pinch_core::PinholeIntrinsics;

    const BOWL: BowlRegion = BowlRegion { rim_centre_w: Point3::new(0.0, 0.0, 0.06), rim_radius_m: 0.075 };

    /// A pile inside the rim: a plateau 15 mm high with a bump peaking at 40 mm at (30, 10) mm.
    fn pile_height(x: f64, y: f64) -> Option<f64> {
        let r2 = x * x + y * y;
        if r2 > 0.075f64.powi(2) {
            return Some(0.0); // the table outside the bowl
        }
        if r2 > 0.06f64.powi(2) {
            return None; // the transparent bowl wall returns nothing
        }
        let bump = (-((x - 0.03).powi(2) + (y - 0.01).powi(2)) / (2.0 * 0.008f64.powi(2))).exp();
        Some(0.015 + 0.025 * bump)
    }

    /// A D435-class 424×240 frame looking straight down (or up) from `height_m`, ray-marched.
    fn render(height_m: f64, looking_down: bool) -> DepthFrame {
        let intrinsics = PinholeIntrinsics { width: 424, height: 240, fx: 223.0, fy: 223.0, cx: 211.5, cy: 119.5 };
        let flip = if looking_down { std::f64::consts::PI } else { 0.0 };
        let pose_w_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, height_m),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), flip),
        );
        let mut depth = vec![f32::NAN; (intrinsics.width * intrinsics.height) as usize];
        for (i, d) in depth.iter_mut().enumerate() {
            let (u, v) = ((i % 424) as f64, (i / 424) as f64);
            let ray_c = Vector3::new((u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1.0);
            let ray_w = pose_w_camera.rotation * ray_c;
            // Nothing is closer than 0.5 m to the camera (the pile is at most 40 mm high).
            let mut z = 0.5;
            while z < 1.0 {
                let p = pose_w_camera.translation.vector + ray_w * z;
                match pile_height(p.x, p.y) {
                    Some(h) if p.z <= h => {
                        *d = z as f32;
                        break;
                    }
                    _ => z += 0.0005,
                }
            }
        }
        DepthFrame { intrinsics, depth_m: depth, pose_w_camera, stamp_s: 0.0 }
    }

    #[test]
    fn a_config_that_could_plan_on_no_points_is_refused() {
        let err = GraspConfig { min_bowl_points: 0, ..GraspConfig::default() }.validate().unwrap_err();
        assert!(err.to_string().contains("min_bowl_points"), "{err}");
    }

    #[test]
    fn finds_the_highest_point_and_the_paper_angle() {
        let plan = plan_grasp(&render(0.6, true), &BOWL, &GraspConfig::default()).unwrap();
        assert!((plan.target_w.x - 0.03).abs() < 0.004 && (plan.target_w.y - 0.01).abs() < 0.004, "{}", plan.target_w);
        assert!((plan.target_w.z - 0.04).abs() < 0.002);
        assert!((plan.p_mean_w.xy() - nalgebra::Point2::new(0.03, 0.01)).norm() < 0.004, "{}", plan.p_mean_w);
        assert!(plan.p_mean_w.z < plan.target_w.z && plan.p_mean_w.z > 0.025, "{}", plan.p_mean_w);
        assert!((plan.theta_rad - 0.03f64.atan2(0.01)).abs() < 0.15, "θ = {}", plan.theta_rad);
        assert_eq!(plan.theta_rad, plan.v_w.x.atan2(plan.v_w.y));
        assert!(plan.points_averaged >= 30);
    }

    #[test]
    fn approach_ends_with_the_tool_at_p_mean_and_fingers_across_v() {
        let config = GraspConfig::default();
        let plan = plan_grasp(&render(0.6, true), &BOWL, &config).unwrap();
        let steps = approach_waypoints(&plan, &BOWL, &config, &Isometry3::identity());
        assert_eq!(steps[0], ApproachStep::OpenGripper);
        assert!(matches!(steps[4], ApproachStep::CloseGripper));
        assert_eq!(steps[5], ApproachStep::Wait { seconds: 2.0 });
        let ApproachStep::MoveFlange { target_w_flange: start, .. } = steps[1] else { panic!() };
        assert!((start.translation.z - 0.6).abs() < 1e-12);
        let ApproachStep::MoveFlange { target_w_flange: grasp, stage: ApproachStage::Grasp } = steps[3] else {
            panic!()
        };
        let tool = grasp * Point3::from(Vector3::from(config.tool_point_g));
        assert!((tool - (plan.p_mean_w - Vector3::z() * config.grasp_depth_m)).norm() < 1e-12);
        assert!((grasp.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12, "the gripper points down");
        let finger_plane = grasp.rotation * Vector3::x();
        let v_flat = Vector3::new(plan.v_w.x, plan.v_w.y, 0.0).normalize();
        assert!((finger_plane - v_flat).norm() < 1e-9, "x of G {finger_plane} along v {v_flat}");
        let ApproachStep::MoveFlange { target_w_flange: lift, .. } = steps[6] else { panic!() };
        assert!((lift.translation.z - grasp.translation.z - 0.15).abs() < 1e-12);
    }

    #[test]
    fn frames_without_the_pile_are_inadequate() {
        let up = plan_grasp(&render(0.6, false), &BOWL, &GraspConfig::default()).unwrap_err();
        assert!(matches!(up, GraspError::InadequateFrame(_)), "{up}");
        let mut blank = render(0.6, true);
        blank.depth_m.iter_mut().for_each(|d| *d = f32::NAN);
        assert!(matches!(plan_grasp(&blank, &BOWL, &GraspConfig::default()), Err(GraspError::InadequateFrame(_))));
        let mut short = render(0.6, true);
        short.depth_m.pop();
        assert!(matches!(plan_grasp(&short, &BOWL, &GraspConfig::default()), Err(GraspError::MalformedFrame(_))));
        let bad = GraspConfig { window_m: -1.0, ..GraspConfig::default() };
        assert!(plan_grasp(&render(0.6, true), &BOWL, &bad).unwrap_err().to_string().contains("window_m"));
    }
}
