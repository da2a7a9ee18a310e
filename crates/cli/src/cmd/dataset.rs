//! `pinch dataset generate|stats|from-run|merge`: the tactile dataset of paper §III-E.1, in
//! simulation and from demonstration runs.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use pinch_core::dataset::{DatasetLayout, Manifest, MergeSource, PLANE_LABEL, counts_per_label, merge};
use pinch_pipeline::harvest::harvest_run;
use pinch_sim::dataset::{DatasetSpec, generate};
use pinch_tactile::sensor::{Calibration, read_depth_png_um, read_rgb_png};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: DatasetCommand,
}

#[derive(clap::Subcommand)]
enum DatasetCommand {
    /// Render presses of every class (1–22) into DIR; an interrupted run resumes where it stopped.
    Generate {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 10)]
        presses_per_class: usize,
        #[arg(long, default_value_t = 50)]
        frames_per_press: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Sensor calibration (default: the shipped DenseTact calibration).
        #[arg(long)]
        calib: Option<PathBuf>,
        /// Only these class labels, e.g. `1,2,21`.
        #[arg(long, value_delimiter = ',')]
        labels: Option<Vec<u8>>,
    },
    /// Count presses and frames per class, and check that every file is there and decodes.
    Stats { dir: PathBuf },
    /// Turn a run's saved classification frames (`pinch demo --save-frames N`) into a new
    /// dataset labelled by what the simulator says was held: in-hand data for fine-tuning
    /// (`pinch train --init`).
    FromRun {
        /// The run folder (holding records.jsonl).
        #[arg(long)]
        run: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Only attempts in this range, e.g. `0..40`.
        #[arg(long, value_parser = parse_range)]
        attempts: Option<std::ops::Range<usize>>,
        /// Press ids are PREFIX0000, PREFIX0001, … by attempt.
        #[arg(long, default_value = "attempt")]
        prefix: String,
        /// Sensor calibration the frames were taken with (default: the shipped one).
        #[arg(long)]
        calib: Option<PathBuf>,
    },
    /// Merge datasets into a new one, e.g. generated presses with in-hand frames weighted 3×:
    /// `pinch dataset merge --out mix data/base data/inhand:3`. Frames are hard-linked where
    /// possible. The sources must share their sensors and calibration; press ids must not collide.
    Merge {
        #[arg(long)]
        out: PathBuf,
        /// Source datasets, each `DIR` or `DIR:COPIES` (its presses repeated COPIES times).
        #[arg(required = true, value_parser = MergeSource::parse)]
        sources: Vec<MergeSource>,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        DatasetCommand::Generate { out, presses_per_class, frames_per_press, seed, calib, labels } => {
            let calibration = super::calibration_or_default(calib.as_deref(), "--calib")?;
            let mut spec = DatasetSpec { presses_per_class, frames_per_press, seed, ..DatasetSpec::default() };
            if let Some(labels) = labels {
                spec.labels = labels;
            }
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template("{bar:40} {pos}/{len} presses  {elapsed} (eta {eta})")
                    .expect("valid template"),
            );
            let summary = generate(&out, &calibration, &spec, |done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            })
            .with_context(|| format!("--out {}", out.display()))?;
            bar.finish();
            println!("{} presses in {} ({} already complete, kept)", summary.presses, out.display(), summary.reused);
            Ok(())
        }
        DatasetCommand::Stats { dir } => stats(&dir),
        DatasetCommand::FromRun { run, out, attempts, prefix, calib } => {
            let calibration = super::calibration_or_default(calib.as_deref(), "--calib")?;
            let summary = harvest_run(&run.join("records.jsonl"), &out, &calibration, attempts, &prefix)
                .with_context(|| format!("--run {} --out {}", run.display(), out.display()))?;
            let written: usize = summary.presses_per_label.values().sum();
            println!(
                "{written} presses in {} (per label {:?}); skipped {} attempts without saved frames, {} without ground truth",
                out.display(),
                summary.presses_per_label,
                summary.without_frames,
                summary.without_ground_truth
            );
            Ok(())
        }
        DatasetCommand::Merge { out, sources } => {
            let summary = merge(&out, &sources).with_context(|| format!("--out {}", out.display()))?;
            println!(
                "{} presses ({} frames) in {}: {} files hard-linked, {} copied",
                summary.presses,
                summary.frames,
                out.display(),
                summary.linked,
                summary.copied
            );
            Ok(())
        }
    }
}

fn parse_range(text: &str) -> Result<std::ops::Range<usize>, String> {
    let (a, b) = text.split_once("..").ok_or_else(|| format!("`{text}`: expected START..END, e.g. 0..40"))?;
    let number = |s: &str| s.trim().parse::<usize>().map_err(|e| format!("`{text}`: {s:?} is not a count: {e}"));
    let (start, end) = (number(a)?, number(b)?);
    if start >= end {
        return Err(format!("`{text}`: the range is empty"));
    }
    Ok(start..end)
}

/// Every frame of the dataset that does not decode, or whose size is not the calibration's.
fn frame_problems(layout: &DatasetLayout, manifest: &Manifest, calibration: &Calibration) -> Vec<String> {
    let size_problem = |path: &Path, (width, height): (u32, u32)| {
        calibration.check_size(width, height, &path.display().to_string()).err().map(|e| e.to_string())
    };
    let mut problems = Vec::new();
    for press in &manifest.presses {
        for sensor in &manifest.sensors {
            for k in 0..press.frames {
                let rgb_path = layout.rgb(&press.id, sensor, k);
                match read_rgb_png(&rgb_path) {
                    Ok(rgb) => problems.extend(size_problem(&rgb_path, (rgb.width(), rgb.height()))),
                    Err(e) => problems.push(e.to_string()),
                }
                let depth_path = layout.depth(&press.id, sensor, k);
                match read_depth_png_um(&depth_path) {
                    Ok(depth) => problems.extend(size_problem(&depth_path, (depth.width(), depth.height()))),
                    Err(e) => problems.push(e.to_string()),
                }
            }
        }
    }
    problems
}

fn stats(dir: &Path) -> anyhow::Result<()> {
    let layout = DatasetLayout::new(dir);
    let manifest = layout.read_manifest()?;
    println!("{}: {} presses, sensors {:?}", dir.display(), manifest.presses.len(), manifest.sensors);
    println!("label  presses  frames");
    for (label, (presses, frames)) in counts_per_label(&manifest) {
        println!("{label:>5}  {presses:>7}  {frames:>6}");
    }
    let mut problems: Vec<String> = layout.check_files(&manifest).iter().map(ToString::to_string).collect();
    // A dataset to train on, beyond the files a merge source needs: sensors, presses, classes.
    let manifest_path = layout.manifest();
    if manifest.sensors.is_empty() || manifest.presses.is_empty() {
        problems.push(format!("{}: lists no sensors or no presses", manifest_path.display()));
    }
    if let Some(press) = manifest.presses.iter().find(|p| !(1..=PLANE_LABEL).contains(&p.label)) {
        problems.push(format!(
            "{}: press `{}` has label {}, expected a class 1–{PLANE_LABEL}",
            manifest_path.display(),
            press.id,
            press.label
        ));
    }
    // A missing calibration file is already among check_files' problems.
    let calibration_path = dir.join(&manifest.calibration);
    match calibration_path.is_file().then(|| Calibration::from_path(&calibration_path)) {
        Some(Err(e)) => problems.push(e.to_string()),
        Some(Ok(calibration)) if problems.is_empty() => {
            problems.extend(frame_problems(&layout, &manifest, &calibration));
        }
        _ => {}
    }
    if problems.is_empty() {
        println!("integrity: every press complete, every frame decodes at the calibration's size");
        Ok(())
    } else {
        for p in problems.iter().take(20) {
            eprintln!("  {p}");
        }
        anyhow::bail!("{} problems in {}", problems.len(), dir.display())
    }
}
