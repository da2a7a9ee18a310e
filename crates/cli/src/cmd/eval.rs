//! `pinch eval`: accuracy of a trained classifier, overall, per class and for screws vs daily
//! objects (paper Figs. 7 and 8), with the confusion matrix as CSV and PNG.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use pinch_classify::ModelFiles;
use pinch_classify::classes::{DAILY_LABELS, SCREW_LABELS};
use pinch_classify::eval::{EvalOptions, EvalReport, EvalSet, evaluate};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Model weights (the NAME.safetensors that `pinch train` wrote).
    #[arg(long)]
    model: PathBuf,
    /// Dataset folder. On the training dataset only the held-out presses count.
    #[arg(long)]
    data: PathBuf,
    /// Write confusion.csv, confusion_screws.csv, confusion_daily.csv, the PNG figures and
    /// eval.json into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Use every n-th frame of each press.
    #[arg(long, default_value_t = 1)]
    frame_stride: usize,
    #[command(flatten)]
    scoring: super::CropScoring,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.frame_stride > 0, "--frame-stride must be at least 1");
    let files = ModelFiles::new(&args.model);
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {elapsed} (eta {eta})").expect("valid template"),
    );
    let options =
        EvalOptions { frame_stride: args.frame_stride, average_half_turns: args.scoring.average_half_turns() };
    let report = evaluate(&files, &args.data, options, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("evaluating {} on {}", args.model.display(), args.data.display()))?;
    bar.finish_and_clear();
    if let Some(out) = &args.out {
        write_outputs(out, &report)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    pinch_core::fs::write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
}

fn write_outputs(out: &Path, report: &EvalReport) -> anyhow::Result<()> {
    super::write_files_together(out, |stage| {
        write(&stage.join("confusion.csv"), report.confusion.to_csv().as_bytes())?;
        for (name, labels, title) in
            [("screws", &SCREW_LABELS, "Screws (1-9, 21, 22)"), ("daily", &DAILY_LABELS, "Daily objects (10-20)")]
        {
            let sub = report.confusion.restricted(labels);
            write(&stage.join(format!("confusion_{name}.csv")), sub.to_csv().as_bytes())?;
            let png = stage.join(format!("confusion_{name}.png"));
            pinch_viz::confusion::draw_confusion_png(&png, title, &sub.labels, &sub.counts)
                .with_context(|| format!("drawing confusion_{name}.png"))?;
        }
        write(&stage.join("eval.json"), serde_json::to_string_pretty(report)?.as_bytes())
    })
}

fn percent(x: f64) -> String {
    if x.is_nan() { "   n/a".into() } else { format!("{:5.1} %", 100.0 * x) }
}

fn print_text(report: &EvalReport) {
    let set = match report.set {
        EvalSet::HeldOut => "held-out presses of the model's split",
        EvalSet::AllPresses => "every press (not the model's training dataset)",
    };
    let scoring = if report.average_half_turns { "each crop with its half turn" } else { "single crops" };
    println!(
        "{} on {}: {} presses, {} frames ({set}; {scoring})",
        report.model, report.dataset, report.presses, report.samples
    );
    println!("accuracy        {}", percent(report.accuracy));
    println!("screws          {}  ({} frames)", percent(report.screws.accuracy), report.screws.samples);
    println!("daily objects   {}  ({} frames)", percent(report.daily_objects.accuracy), report.daily_objects.samples);
    println!("label  accuracy  frames  name");
    for c in &report.per_class {
        println!("{:>5}  {}  {:>6}  {}", c.label, percent(c.accuracy), c.samples, c.name);
    }
}
