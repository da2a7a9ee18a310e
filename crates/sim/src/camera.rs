//! The wrist depth camera: a RealSense D435-class stereo depth camera on the flange, rendered by
//! ray casting the physics world.
//!
//! Intrinsics: the D435's depth field of view is 87° × 58°; at the default 424 × 240 stream
//! (one of the D435's depth modes) that is fx = fy ≈ 223 px. Each pixel's ray is cast through
//! rapier's query pipeline against the table and the objects; the bowl is transparent to the
//! infrared projector and returns nothing (the paper looks only at the pile), and the gripper is
//! mounted outside the camera's view, so both are excluded from the cast.
//!
//! Noise follows the stereo error model of Intel's D400 tuning guide: the RMS depth error is
//! σ_z = z²·σ_d/(f·B), with subpixel disparity error σ_d ≈ 0.08 px, baseline B = 50 mm and f
//! the focal length in pixels. Missing returns: pixels nearer than the minimum range (0.105 m)
//! or beyond the maximum give NaN, a random `dropout_fraction` of pixels give NaN, and at depth
//! discontinuities (occlusion shadows of the stereo pair) pixels next to a jump larger than
//! `edge_jump_m` drop out with probability `edge_dropout`. All of it is seeded.

use crate::glam_convert::{length_from_rapier, length_to_rapier, pose_to_rapier, vector_to_rapier};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_core::{DepthFrame, PinholeIntrinsics, Pose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The wrist camera's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WristCameraConfig {
    pub intrinsics: PinholeIntrinsics,
    /// `T_F_C`: the optical frame (x right, y down, z forward) on the flange.
    pub mount: Pose,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// σ_d of the stereo matcher, pixels.
    pub subpixel_error_px: f64,
    pub baseline_m: f64,
    /// Fraction of pixels with no return anywhere.
    pub dropout_fraction: f64,
    /// Depth jump between neighbours that casts a stereo shadow, metres.
    pub edge_jump_m: f64,
    /// Probability that a pixel at such a jump has no return.
    pub edge_dropout: f64,
}

/// D435 depth intrinsics at `width` × `height` (87° horizontal field of view, square pixels).
pub fn d435_intrinsics(width: u32, height: u32) -> PinholeIntrinsics {
    let fx = 0.5 * f64::from(width) / (0.5 * 87f64.to_radians()).tan();
    PinholeIntrinsics { width, height, fx, fy: fx, cx: 0.5 * f64::from(width) - 0.5, cy: 0.5 * f64::from(height) - 0.5 }
}

impl Default for WristCameraConfig {
    /// 424 × 240, looking along the approach axis from 60 mm beside the flange axis.
    fn default() -> Self {
        Self {
            intrinsics: d435_intrinsics(424, 240),
            mount: Isometry3::from_parts(
                Translation3::new(0.06, 0.0, 0.03),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
            ),
            min_range_m: 0.105,
            max_range_m: 3.0,
            subpixel_error_px: 0.08,
            baseline_m: 0.050,
            dropout_fraction: 0.01,
            edge_jump_m: 0.01,
            edge_dropout: 0.5,
        }
    }
}

impl WristCameraConfig {
    pub fn validate(&self) -> Result<(), String> {
        let k = &self.intrinsics;
        // The tactile frames' bound serves the camera's too: a D435 depth frame is 1280×720.
        let sides = 1..=pinch_tactile::sensor::MAX_IMAGE_SIDE_PX;
        if !(sides.contains(&k.width) && sides.contains(&k.height)) {
            return Err(format!(
                "camera intrinsics: {}×{} px, expected 1..={} px a side",
                k.width,
                k.height,
                pinch_tactile::sensor::MAX_IMAGE_SIDE_PX
            ));
        }
        if !(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite()) {
            return Err(format!("camera intrinsics must have positive, finite focal lengths, got {k:?}"));
        }
        if !(self.min_range_m >= 0.0 && self.max_range_m > self.min_range_m) {
            return Err(format!(
                "camera range must satisfy 0 ≤ min < max, got {} .. {} m",
                self.min_range_m, self.max_range_m
            ));
        }
        let probabilities = [self.dropout_fraction, self.edge_dropout];
        if probabilities.iter().any(|p| !(0.0..=1.0).contains(p))
            || !(self.subpixel_error_px >= 0.0 && self.baseline_m > 0.0)
        {
            return Err(
                "camera noise: dropout probabilities must be in [0, 1], subpixel error ≥ 0, baseline > 0".into()
            );
        }
        Ok(())
    }

    /// Checks that, with the flange at `flange_w`, the camera looks at `point_w` (in front of it,
    /// inside the image, within range): a mount that points away from the bowl is an error.
    pub fn check_sees(&self, flange_w: &Isometry3<f64>, point_w: &Point3<f64>, what: &str) -> Result<(), String> {
        let c = (flange_w * self.mount).inverse() * point_w;
        let k = &self.intrinsics;
        if c.z <= self.min_range_m || c.z >= self.max_range_m {
            return Err(format!(
                "the camera mount points away from the {what}: it lies {:.3} m along the optical axis, expected {:.3}..{:.3} m in front",
                c.z, self.min_range_m, self.max_range_m
            ));
        }
        let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
        if u < 0.0 || v < 0.0 || u >= f64::from(k.width) || v >= f64::from(k.height) {
            return Err(format!(
                "the camera mount points away from the {what}: it projects to pixel ({u:.0}, {v:.0}), outside the {}×{} image",
                k.width, k.height
            ));
        }
        Ok(())
    }
}

/// What the camera casts against: the world's colliders with a filter on their user-data tags.
pub struct DepthScene<'a> {
    pub broad_phase: &'a BroadPhaseBvh,
    pub narrow_phase: &'a NarrowPhase,
    pub bodies: &'a RigidBodySet,
    pub colliders: &'a ColliderSet,
    /// Colliders whose `user_data & 0xff` is one of these are invisible.
    pub invisible_tags: &'a [u128],
}

fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Renders one depth frame from the optical frame `pose_w_camera`.
pub fn render_depth(
    scene: &DepthScene<'_>,
    config: &WristCameraConfig,
    pose_w_camera: &Pose,
    seed: u64,
    stamp_s: f64,
) -> DepthFrame {
    let k = config.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let origin = vector_to_rapier(&pose_w_camera.translation.vector);
    let rotation = pose_to_rapier(pose_w_camera).rotation;
    let sigma_scale = config.subpixel_error_px / (k.fx * config.baseline_m);
    let invisible = |_: ColliderHandle, c: &Collider| !scene.invisible_tags.contains(&(c.user_data & 0xff));
    let rows: Vec<Vec<f32>> = (0..h)
        .into_par_iter()
        .map(|v| {
            let filter = QueryFilter::default().predicate(&invisible);
            let query = scene.broad_phase.as_query_pipeline(
                scene.narrow_phase.query_dispatcher(),
                scene.bodies,
                scene.colliders,
                filter,
            );
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(v as u64);
            (0..w)
                .map(|u| {
                    let dir_c = rapier3d::math::Vector::new(
                        ((u as f64 - k.cx) / k.fx) as f32,
                        ((v as f64 - k.cy) / k.fy) as f32,
                        1.0,
                    );
                    let ray = Ray::new(origin, rotation * dir_c);
                    // The ray's direction has a unit z in the camera frame, so its time of impact is the depth.
                    let hit = query
                        .cast_ray(&ray, length_to_rapier(config.max_range_m), true)
                        .map(|(_, toi)| length_from_rapier(toi));
                    let noise = standard_normal(&mut rng);
                    let dropped = rng.random::<f64>() < config.dropout_fraction;
                    match hit {
                        Some(z) if z >= config.min_range_m && !dropped => (z + noise * sigma_scale * z * z) as f32,
                        _ => f32::NAN,
                    }
                })
                .collect()
        })
        .collect();
    let mut depth_m: Vec<f32> = rows.concat();
    drop_stereo_shadows(&mut depth_m, w, h, config, seed);
    DepthFrame { intrinsics: k, depth_m, pose_w_camera: *pose_w_camera, stamp_s }
}

/// Removes pixels next to a depth jump with probability `edge_dropout` (module docs).
fn drop_stereo_shadows(depth: &mut [f32], w: usize, h: usize, config: &WristCameraConfig, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ed9e);
    let jump = config.edge_jump_m as f32;
    let original = depth.to_vec();
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = original[i];
            if !z.is_finite() {
                continue;
            }
            let neighbours = [
                (u + 1 < w).then(|| i + 1),
                (u > 0).then(|| i - 1),
                (v + 1 < h).then(|| i + w),
                (v > 0).then(|| i - w),
            ];
            let at_edge =
                neighbours.iter().flatten().any(|&j| original[j].is_finite() && (original[j] - z).abs() > jump);
            if at_edge && rng.random::<f64>() < config.edge_dropout {
                depth[i] = f32::NAN;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d435_field_of_view() {
        let k = d435_intrinsics(424, 240);
        assert!((k.fx - 223.4).abs() < 0.5, "{}", k.fx);
        let vertical = 2.0 * (120.0 / k.fy).atan();
        assert!((vertical.to_degrees() - 56.5).abs() < 2.0);
    }

    #[test]
    fn camera_pointing_up_is_refused() {
        let mut config = WristCameraConfig::default();
        let flange = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.6),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        assert!(config.check_sees(&flange, &Point3::origin(), "bowl").is_ok());
        config.mount *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let err = config.check_sees(&flange, &Point3::origin(), "bowl").unwrap_err();
        assert!(err.contains("points away"), "{err}");
    }
}
