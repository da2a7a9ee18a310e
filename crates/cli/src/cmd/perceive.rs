//! `pinch perceive`: the tactile perception step (paper §III-B) on one recorded frame, a radial
//! depth image or a point cloud in the fingertip frame.

use anyhow::{Context, bail};
use pinch_core::{PointCloud, RadialDepth, RgbImage};
use pinch_tactile::cloud_io::{LengthUnit, read_cloud, write_coloured_ply};
use pinch_tactile::perceive::overlay;
use pinch_tactile::sensor::{self, Calibration};
use pinch_tactile::{LabelImage, Perceiver, Perception, PerceptionConfig};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Radial depth image (PNG): 16-bit micrometres (pinch's files) or the real sensor's 8-bit
    /// encoding over the calibration's depth range.
    #[arg(long, required_unless_present = "cloud", conflicts_with = "cloud")]
    depth: Option<PathBuf>,
    /// Point cloud in the fingertip frame: .npy (N×3 float32 or float64) or .ply (vertex x, y, z),
    /// metres unless --mm.
    #[arg(long)]
    cloud: Option<PathBuf>,
    /// The cloud file's numbers are millimetres.
    #[arg(long, requires = "cloud")]
    mm: bool,
    /// How the depth PNG encodes r: `auto` takes a 16-bit PNG as micrometres and an 8-bit one as
    /// the sensor's encoding.
    #[arg(long, value_enum, default_value_t = DepthEncoding::Auto)]
    depth_encoding: DepthEncoding,
    /// Sensor calibration (TOML or JSON); default: the shipped DenseTact 2.0 calibration.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Perception config (TOML, `PerceptionConfig`); absent keys keep the paper's defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Sampling seed (replaces the config's).
    #[arg(long)]
    seed: Option<u64>,
    /// A measured undeformed frame (16-bit µm PNG) as the reference, instead of the gel sphere.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// The sensor's RGB image, to draw the overlay on (default: a grey picture of the depth);
    /// only the overlay of `--out` uses it.
    #[arg(long, requires = "out")]
    rgb: Option<PathBuf>,
    /// Write `labels.png` (8-bit, 0 = none, 1..4), `clusters.ply` (the clustered cloud, coloured)
    /// and `overlay.png` (clusters over the sensor image) into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object instead of text (lengths in metres).
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DepthEncoding {
    Auto,
    Um16,
    Densetact8,
}

/// What `--json` prints.
#[derive(Serialize)]
struct Report<'a> {
    input: String,
    deformed_points: usize,
    sampled_points: usize,
    dbscan_clusters: usize,
    clusters: Vec<ClusterReport<'a>>,
}

#[derive(Serialize)]
struct ClusterReport<'a> {
    label: u8,
    point_count: usize,
    centroid_m: [f64; 3],
    axes: [[f64; 3]; 3],
    variances_m2: &'a [f64; 3],
    image: Option<&'a pinch_tactile::cluster::ImagePose>,
    contact_m: [f64; 3],
    deformation_depth_m: f64,
}

enum Input {
    Depth(RadialDepth),
    Cloud(PointCloud),
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let calib = super::calibration_or_default(args.calib.as_deref(), "--calib")?;
    let mut config = match &args.config {
        Some(path) => PerceptionConfig::from_path(path).with_context(|| format!("--config {}", path.display()))?,
        None => PerceptionConfig::default(),
    };
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    let mut perceiver = Perceiver::new(&calib, config)?;
    if let Some(path) = &args.reference {
        let reference = sensor::read_depth_png_um(path).with_context(|| format!("--reference {}", path.display()))?;
        perceiver = perceiver.with_reference(reference).with_context(|| format!("--reference {}", path.display()))?;
    }
    let (input, name) = read_input(&args, &calib)?;
    let perception = match &input {
        Input::Depth(depth) => perceiver.perceive_depth(depth).with_context(|| format!("--depth {name}"))?,
        Input::Cloud(cloud) => perceiver.perceive_cloud(cloud).with_context(|| format!("--cloud {name}"))?,
    };
    if let Some(dir) = &args.out {
        write_outputs(dir, &args, &perceiver, &input, &perception)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report(&name, &perception))?);
    } else {
        print_text(&name, &perception);
    }
    Ok(())
}

fn read_input(args: &Args, calib: &Calibration) -> anyhow::Result<(Input, String)> {
    if let Some(path) = &args.cloud {
        let unit = if args.mm { LengthUnit::Millimetres } else { LengthUnit::Metres };
        let cloud = read_cloud(path, unit).with_context(|| format!("--cloud {}", path.display()))?;
        return Ok((Input::Cloud(cloud), path.display().to_string()));
    }
    let Some(path) = &args.depth else { bail!("give --depth FILE or --cloud FILE") };
    let depth = read_depth(path, args.depth_encoding, calib).with_context(|| format!("--depth {}", path.display()))?;
    Ok((Input::Depth(depth), path.display().to_string()))
}

fn read_depth(path: &Path, encoding: DepthEncoding, calib: &Calibration) -> anyhow::Result<RadialDepth> {
    match encoding {
        DepthEncoding::Um16 => Ok(sensor::read_depth_png_um(path)?),
        DepthEncoding::Densetact8 => Ok(sensor::read_depth_densetact_png(path, calib)?),
        DepthEncoding::Auto => match sensor::read_depth_png_um(path) {
            Ok(depth) => Ok(depth),
            Err(um_error) => sensor::read_depth_densetact_png(path, calib).map_err(|dt_error| {
                anyhow::anyhow!("neither a 16-bit µm depth PNG ({um_error}) nor an 8-bit DenseTact one ({dt_error})")
            }),
        },
    }
}

fn write_outputs(
    dir: &Path,
    args: &Args,
    perceiver: &Perceiver,
    input: &Input,
    perception: &Perception,
) -> anyhow::Result<()> {
    let calib = perceiver.calibration();
    let (labels, base) = match input {
        Input::Depth(depth) => (perceiver.label_image(depth, perception)?, overlay::depth_preview(depth, calib)),
        Input::Cloud(cloud) => (perceiver.label_image_cloud(cloud, perception)?, overlay::cloud_preview(cloud, calib)),
    };
    let base = match &args.rgb {
        Some(path) => read_rgb(path, &labels)?,
        None => base,
    };
    super::write_files_together(dir, |stage| {
        sensor::write_gray8_png(&stage.join("labels.png"), labels.width, labels.height, &labels.labels)?;
        write_coloured_ply(&stage.join("clusters.ply"), &perception.points_m, &overlay::point_colours(perception))?;
        sensor::write_rgb_png(&stage.join("overlay.png"), &overlay::overlay(&base, &labels, perception))?;
        Ok(())
    })
}

fn read_rgb(path: &Path, labels: &LabelImage) -> anyhow::Result<RgbImage> {
    let rgb = sensor::read_rgb_png(path).with_context(|| format!("--rgb {}", path.display()))?;
    if (rgb.width(), rgb.height()) != (labels.width, labels.height) {
        bail!(
            "--rgb {}: image is {}×{}, expected {}×{} (the calibration's size)",
            path.display(),
            rgb.width(),
            rgb.height(),
            labels.width,
            labels.height
        );
    }
    Ok(rgb)
}

fn report<'a>(input: &str, p: &'a Perception) -> Report<'a> {
    let clusters = p
        .clusters
        .iter()
        .map(|c| ClusterReport {
            label: c.label,
            point_count: c.point_count(),
            centroid_m: c.centroid_m.coords.into(),
            axes: c.axes.map(Into::into),
            variances_m2: &c.variances_m2,
            image: c.image.as_ref(),
            contact_m: c.contact_m.coords.into(),
            deformation_depth_m: c.deformation_depth_m,
        })
        .collect();
    Report {
        input: input.to_string(),
        deformed_points: p.deformed_count,
        sampled_points: p.points_m.len(),
        dbscan_clusters: p.dbscan_cluster_count,
        clusters,
    }
}

fn print_text(input: &str, p: &Perception) {
    println!(
        "{input}: {} deformed points, {} sampled, {} DBSCAN clusters, {} kept",
        p.deformed_count,
        p.points_m.len(),
        p.dbscan_cluster_count,
        p.clusters.len()
    );
    let mm = |v: [f64; 3]| format!("({:.2}, {:.2}, {:.2})", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3);
    for c in &p.clusters {
        let image = c
            .image
            .map(|i| {
                format!(
                    "image centre ({:.1}, {:.1}) px, angle {:.1}°",
                    i.centre_px[0],
                    i.centre_px[1],
                    i.angle_rad.to_degrees()
                )
            })
            .unwrap_or_else(|| "outside the image".to_string());
        println!(
            "  {}: {} points, centroid {} mm, p_obj {} mm, depth {:.2} mm, long axis {}, {image}",
            c.label,
            c.point_count(),
            mm(c.centroid_m.coords.into()),
            mm(c.contact_m.coords.into()),
            c.deformation_depth_m * 1e3,
            format_axis(c.axes[0].into()),
        );
    }
}

fn format_axis(a: [f64; 3]) -> String {
    format!("({:.3}, {:.3}, {:.3})", a[0], a[1], a[2])
}
