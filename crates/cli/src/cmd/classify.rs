//! `pinch classify`: classifies the objects in one tactile frame with a trained model.

use anyhow::Context;
use pinch_classify::{Classifier, ModelFiles, label_name};
use pinch_tactile::sensor::{read_depth_png_um, read_rgb_png};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Model weights (the NAME.safetensors that `pinch train` wrote).
    #[arg(long)]
    model: PathBuf,
    /// Radial depth image, 16-bit PNG in micrometres.
    #[arg(long)]
    depth: PathBuf,
    /// The sensor's 8-bit RGB image of the same frame.
    #[arg(long)]
    rgb: PathBuf,
    /// Sensor calibration (TOML or JSON); default: the shipped DenseTact 2.0 calibration.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Print JSON instead of text, with every class's probability (keyed by label).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    scoring: super::CropScoring,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let calib = super::calibration_or_default(args.calib.as_deref(), "--calib")?;
    let rgb = read_rgb_png(&args.rgb).context("--rgb")?;
    let depth = read_depth_png_um(&args.depth).context("--depth")?;
    calib.check_size(depth.width(), depth.height(), &args.depth.display().to_string()).context("--depth")?;
    calib.check_size(rgb.width(), rgb.height(), &args.rgb.display().to_string()).context("--rgb")?;
    let mut classifier = Classifier::load(&ModelFiles::new(&args.model), Some(&calib)).context("--model")?;
    args.scoring.apply(&mut classifier);
    let predictions = classifier.classify_frame(&rgb, &depth, &args.depth)?;
    if args.json {
        let rows: Vec<_> = predictions
            .iter()
            .map(|p| {
                serde_json::json!({
                    "cluster": p.cluster,
                    "label": p.label,
                    "name": label_name(p.label),
                    "confidence": p.confidence,
                    "probabilities": classifier.meta().by_label(&p.probabilities),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    for p in &predictions {
        let which = if p.cluster == 0 { "no cluster".to_string() } else { format!("cluster {}", p.cluster) };
        println!("{which}: label {} ({}), confidence {:.3}", p.label, label_name(p.label), p.confidence);
    }
    Ok(())
}
