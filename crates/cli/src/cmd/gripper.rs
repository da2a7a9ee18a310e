//! `pinch gripper fk|workspace`: the gripper's kinematics from the command line.

use super::control::load_gripper;
use anyhow::Context;
use pinch_kinematics::{FINGER_DOF, WorkspaceConfig, contact_workspace};
use pinch_viz::ColouredScatter;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: GripperCommand,
    /// Gripper URDF (default: the shipped assets/gripper.urdf).
    #[arg(long, global = true)]
    urdf: Option<PathBuf>,
}

#[derive(clap::Subcommand)]
enum GripperCommand {
    /// Both fingertip poses in G for eight joint angles.
    Fk {
        /// Joint angles in radians: right finger joints 1–4, then left finger joints 1–4.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        q: Vec<f64>,
        /// Compute the poses for angles beyond the URDF's joint limits too (refused by default:
        /// such a value is most often degrees typed for radians).
        #[arg(long)]
        ignore_limits: bool,
        #[arg(long)]
        json: bool,
    },
    /// Draw the fingertip contact workspace (the paper's Fig. 4) as a PNG.
    Workspace {
        #[arg(long)]
        out: PathBuf,
        /// Random joint configurations to sample.
        #[arg(long, default_value_t = 400_000)]
        samples: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let gripper = load_gripper(args.urdf.as_ref())?;
    match args.command {
        GripperCommand::Fk { q, ignore_limits, json } => {
            if !ignore_limits {
                check_limits(&gripper, &q)?;
            }
            fk(&gripper, &q, json)
        }
        GripperCommand::Workspace { out, samples, seed } => workspace(&gripper, &out, samples, seed),
    }
}

/// Refuses a joint value outside its URDF limits, naming the joint (pinch's joint order).
fn check_limits(gripper: &pinch_kinematics::GripperModel, q: &[f64]) -> anyhow::Result<()> {
    for (i, (&value, &(lower, upper))) in q.iter().zip(gripper.limits()).enumerate() {
        let (finger, joint) = if i < FINGER_DOF { ("right", i + 1) } else { ("left", i + 1 - FINGER_DOF) };
        anyhow::ensure!(
            (lower..=upper).contains(&value),
            "--q: {finger} finger joint {joint} (value {} of 8) is {value} rad, outside its limits \
             [{lower}, {upper}] rad (angles are in radians; --ignore-limits computes the poses anyway)",
            i + 1
        );
    }
    Ok(())
}

fn fk(gripper: &pinch_kinematics::GripperModel, q: &[f64], json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(q.len() == 8, "--q takes 8 joint angles (right finger 1–4, left finger 1–4), got {}", q.len());
    let tips = gripper.fk(q).context("--q")?;
    let pose = |p: &nalgebra::Isometry3<f64>| {
        let t = p.translation.vector;
        let r = p.rotation.coords; // nalgebra stores (i, j, k, w) = xyzw
        serde_json::json!({ "position_m": [t.x, t.y, t.z], "quaternion_xyzw": [r.x, r.y, r.z, r.w] })
    };
    let (right, left) = (pose(&tips.right), pose(&tips.left));
    if json {
        println!("{}", serde_json::json!({ "frame": "G", "right_fingertip": right, "left_fingertip": left }));
    } else {
        for (name, p) in [("right fingertip T_R", &right), ("left fingertip T_L", &left)] {
            println!("{name} in G: position {} m, quaternion (x y z w) {}", p["position_m"], p["quaternion_xyzw"]);
        }
    }
    Ok(())
}

fn workspace(
    gripper: &pinch_kinematics::GripperModel,
    out: &std::path::Path,
    samples: usize,
    seed: u64,
) -> anyhow::Result<()> {
    anyhow::ensure!(samples > 0, "--samples must be at least 1");
    let ws = contact_workspace(gripper, &WorkspaceConfig { samples, seed, ..WorkspaceConfig::default() })?;
    anyhow::ensure!(
        !ws.contacts.is_empty(),
        "no sampled configuration brings the fingertips into contact; try more --samples"
    );
    let figure = ColouredScatter {
        title: "Fingertip contact workspace (mirror plane y = 0 of G)".into(),
        x_label: "x in G (mm)".into(),
        y_label: "z in G, approach (mm)".into(),
        colour_label: "sensor tilt from facing (deg)".into(),
        points: ws
            .contacts
            .iter()
            .map(|c| (c.contact_g.x * 1e3, c.contact_g.z * 1e3, c.tilt_rad.to_degrees()))
            .collect(),
        size_px: (900, 700),
    };
    figure.write_png(out).with_context(|| format!("--out {}", out.display()))?;
    let (x, z): (Vec<f64>, Vec<f64>) = ws.contacts.iter().map(|c| (c.contact_g.x, c.contact_g.z)).unzip();
    let span = |v: &[f64]| {
        (
            v.iter().copied().fold(f64::INFINITY, f64::min) * 1e3,
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max) * 1e3,
        )
    };
    let max_tilt = ws.contacts.iter().map(|c| c.tilt_rad).fold(0.0, f64::max).to_degrees();
    println!(
        "{} of {} sampled configurations touch ({} more rejected for link collision); contact x {:.1?} mm, z {:.1?} mm, tilt up to {max_tilt:.1}°; wrote {}",
        ws.contacts.len(),
        ws.samples_drawn,
        ws.rejected_for_link_collision,
        span(&x),
        span(&z),
        out.display()
    );
    Ok(())
}
