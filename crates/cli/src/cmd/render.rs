//! `pinch render`: press catalogue objects (or a sphere) into a simulated DenseTact fingertip and
//! write what the sensor reports.
//!
//! Output folder: `rgb.png` (8-bit RGB), `depth.png` (16-bit radial depth, µm), `depth_densetact.png`
//! (the real sensor's 8-bit encoding), `mask.png` (8-bit: 0 = no contact, k = k-th object) and
//! `meta.json` (calibration, poses, options).

use anyhow::{Context, bail, ensure};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use pinch_sim::objects;
use pinch_sim::tactile::{self, Indenter, PlacedObject, RenderOptions};
use pinch_tactile::sensor::{self, Calibration};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Catalogue labels (1–20, see `pinch objects`), comma-separated.
    #[arg(long, value_delimiter = ',', conflicts_with = "sphere_mm", required_unless_present = "sphere_mm")]
    object: Vec<u8>,
    /// One pose per object in the fingertip frame: x,y,z in mm and fixed-axis rotations rx,ry,rz
    /// in degrees (R = Rz·Ry·Rx); poses separated by `;`. Default: 0,0,20,0,0,0 for one object.
    #[arg(long, allow_hyphen_values = true)]
    pose: Option<String>,
    /// Press depth, mm: the objects move together along the fingertip's −z axis until their
    /// deepest point is this far into the undeformed gel. Without it the poses are used as given.
    #[arg(long, allow_negative_numbers = true)]
    depth_mm: Option<f64>,
    /// Render a rigid sphere of this radius (mm) pressed at the apex instead of objects.
    #[arg(long)]
    sphere_mm: Option<f64>,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Sensor calibration (TOML or JSON); default: the shipped assets/densetact.toml.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Seed of the image noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// RGB noise standard deviation, grey levels.
    #[arg(long, default_value_t = 2.0)]
    noise_dn: f64,
}

/// Parse `x,y,z,rx,ry,rz[;…]` (mm, degrees) into poses in metres and radians.
fn parse_poses(text: &str) -> anyhow::Result<Vec<Isometry3<f64>>> {
    text.split(';')
        .filter(|p| !p.trim().is_empty())
        .enumerate()
        .map(|(i, p)| {
            let values: Vec<f64> = p
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("pose {} `{p}`: expected six numbers x,y,z,rx,ry,rz", i + 1))?;
            ensure!(
                values.len() == 6 && values.iter().all(|v| v.is_finite()),
                "pose {} `{p}`: expected six finite numbers x,y,z (mm), rx,ry,rz (degrees), got {}",
                i + 1,
                values.len()
            );
            let rotation = UnitQuaternion::from_euler_angles(
                values[3].to_radians(),
                values[4].to_radians(),
                values[5].to_radians(),
            );
            Ok(Isometry3::from_parts(Translation3::new(values[0] * 1e-3, values[1] * 1e-3, values[2] * 1e-3), rotation))
        })
        .collect()
}

fn pose_json(p: &Isometry3<f64>) -> serde_json::Value {
    let t = p.translation.vector * 1e3;
    let (rx, ry, rz) = p.rotation.euler_angles();
    let q = p.rotation.coords;
    serde_json::json!({
        "position_mm": [t.x, t.y, t.z],
        "rotation_xyz_deg": [rx.to_degrees(), ry.to_degrees(), rz.to_degrees()],
        "quaternion_xyzw": [q.x, q.y, q.z, q.w],
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let calib = super::calibration_or_default(args.calib.as_deref(), "--calib")?;
    ensure!(
        args.noise_dn.is_finite() && args.noise_dn >= 0.0,
        "--noise-dn {}: expected a standard deviation ≥ 0",
        args.noise_dn
    );
    let opts = RenderOptions { seed: args.seed, rgb_noise_dn: args.noise_dn, ..Default::default() };
    let (frame, scene) = if let Some(radius_mm) = args.sphere_mm {
        ensure!(radius_mm.is_finite() && radius_mm > 0.0, "--sphere-mm {radius_mm}: expected a radius > 0 mm");
        let depth_mm = args.depth_mm.context("--sphere-mm needs --depth-mm, the press depth at the apex")?;
        let frame = tactile::render_sphere(&calib, radius_mm * 1e-3, depth_mm * 1e-3, &opts).context("--depth-mm")?;
        let pose = tactile::sphere_pose(&calib, radius_mm * 1e-3, depth_mm * 1e-3);
        (frame, vec![serde_json::json!({ "sphere_radius_mm": radius_mm, "pose_tip": pose_json(&pose) })])
    } else {
        render_objects(&args, &calib, &opts)?
    };
    write_outputs(&args.out, &calib, &frame, &args, scene)
}

fn render_objects(
    args: &Args,
    calib: &Calibration,
    opts: &RenderOptions,
) -> anyhow::Result<(tactile::TactileRender, Vec<serde_json::Value>)> {
    for &label in &args.object {
        objects::object(label).with_context(|| format!("--object {label}"))?;
    }
    let poses = match &args.pose {
        Some(text) => parse_poses(text).context("--pose")?,
        None if args.object.len() == 1 => vec![Isometry3::translation(0.0, 0.0, 0.02)],
        None => bail!("--pose: {} objects need {} poses separated by `;`", args.object.len(), args.object.len()),
    };
    ensure!(
        poses.len() == args.object.len(),
        "--pose: {} poses for {} objects in --object; give one pose per object, separated by `;`",
        poses.len(),
        args.object.len()
    );
    let mut placed: Vec<PlacedObject> =
        args.object.iter().zip(&poses).map(|(&label, &pose_tip)| PlacedObject { label, pose_tip }).collect();
    if let Some(depth_mm) = args.depth_mm {
        placed = tactile::press_to_depth(calib, &placed, depth_mm * 1e-3).context("--pose/--depth-mm")?;
    }
    let indenters: Vec<_> = placed.iter().map(|o| (Indenter::Object(o.label), o.pose_tip)).collect();
    let frame = tactile::render_indenters(calib, &indenters, opts).context("--pose")?;
    let scene = placed
        .iter()
        .map(|o| serde_json::json!({ "label": o.label, "name": objects::object(o.label).map(|c| c.name).unwrap_or("?"), "pose_tip": pose_json(&o.pose_tip) }))
        .collect();
    Ok((frame, scene))
}

fn write_outputs(
    out: &Path,
    calib: &Calibration,
    frame: &tactile::TactileRender,
    args: &Args,
    scene: Vec<serde_json::Value>,
) -> anyhow::Result<()> {
    let contact_pixels: Vec<usize> =
        (1..=scene.len()).map(|k| frame.mask.iter().filter(|&&m| m as usize == k).count()).collect();
    let meta = serde_json::json!({
        "frame": "fingertip T: origin at the hemisphere centre, +z out of the gel; pixel x along +u, y along +v",
        "calibration": calib.to_file(),
        "objects": scene,
        "depth_mm": args.depth_mm,
        "seed": args.seed,
        "rgb_noise_dn": args.noise_dn,
        "contact_pixels": contact_pixels,
        "files": {
            "rgb.png": "8-bit RGB",
            "depth.png": "16-bit radial depth, micrometres, 0 = no reading",
            "depth_densetact.png": "8-bit radial depth over calibration.depth_encoding",
            "mask.png": "8-bit contact mask: 0 none, k = k-th object",
        },
    });
    super::write_files_together(out, |stage| {
        sensor::write_rgb_png(&stage.join("rgb.png"), &frame.rgb)?;
        sensor::write_depth_png_um(&stage.join("depth.png"), &frame.depth)?;
        sensor::write_depth_densetact_png(&stage.join("depth_densetact.png"), &frame.depth, calib)?;
        sensor::write_gray8_png(&stage.join("mask.png"), calib.width(), calib.height(), &frame.mask)?;
        sensor::write_atomic(&stage.join("meta.json"), serde_json::to_string_pretty(&meta)?.as_bytes())?;
        Ok(())
    })?;
    println!(
        "wrote rgb.png, depth.png, depth_densetact.png, mask.png, meta.json to {} ({} contact pixels)",
        out.display(),
        contact_pixels.iter().sum::<usize>()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_parse_in_mm_and_degrees() {
        let poses = parse_poses("1,2,3,0,0,90; -1,0,0,0,0,0").unwrap();
        assert_eq!(poses.len(), 2);
        assert!((poses[0].translation.vector - nalgebra::Vector3::new(0.001, 0.002, 0.003)).norm() < 1e-15);
        let x = poses[0].rotation * nalgebra::Vector3::x();
        assert!((x - nalgebra::Vector3::y()).norm() < 1e-12);
        assert!(parse_poses("1,2,3").unwrap_err().to_string().contains("six"));
        assert!(parse_poses("1,2,3,a,0,0").is_err());
    }
}
