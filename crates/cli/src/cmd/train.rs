//! `pinch train`: trains the object classifier (paper §III-E.3) on a dataset folder.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use pinch_classify::train::{TrainEvent, train};
use pinch_classify::{ModelFiles, TrainConfig};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (`pinch dataset generate` or a recorded one in the same layout).
    #[arg(long)]
    data: PathBuf,
    /// Model weights to write (safetensors); NAME.json, NAME.split.json and the resume
    /// checkpoint NAME.ckpt.bpk / NAME.optim.bpk go next to it.
    #[arg(long)]
    out: PathBuf,
    /// `cpu` (default: sized for two CPU cores), `paper` (the paper's schedule) or a TOML file.
    #[arg(long, default_value = "cpu")]
    config: String,
    /// Continue the run saved at --out (same config; epochs may be raised).
    #[arg(long)]
    resume: bool,
    /// Fine-tune: start from this model (weights and channel statistics) instead of a fresh
    /// network, e.g. the shipped models/classifier.safetensors on recorded in-hand frames.
    #[arg(long)]
    init: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = TrainConfig::named_or_file(&args.config).with_context(|| format!("--config {}", args.config))?;
    if let Some(init) = &args.init {
        config.init_model = Some(init.clone());
    }
    let files = ModelFiles::new(&args.out);
    let bar = ProgressBar::new(0);
    let style = |template: &str| ProgressStyle::with_template(template).expect("valid template");
    bar.set_style(style("preprocessing {bar:30} {pos}/{len} frames  {elapsed} (eta {eta})"));
    let mut stage = 0;
    let report = train(&args.data, &files, &config, args.resume, |event| match event {
        TrainEvent::Loading { done, total } => {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
        TrainEvent::Step { epoch, step, steps_per_epoch, loss } => {
            if stage != epoch + 1 {
                stage = epoch + 1;
                bar.set_style(style("epoch {prefix} {bar:30} {pos}/{len} steps  {msg}  {elapsed} (eta {eta})"));
                bar.set_prefix(format!("{}/{}", epoch + 1, config.epochs));
                bar.set_length(steps_per_epoch as u64);
                bar.reset();
            }
            bar.set_position(step as u64 + 1);
            bar.set_message(format!("loss {loss:.4}"));
        }
        TrainEvent::Epoch(summary) => {
            super::say(
                &bar,
                format!(
                    "epoch {:>3}/{}: loss {:.4}, train accuracy {:.1} %, {:.0} s",
                    summary.epoch + 1,
                    config.epochs,
                    summary.mean_loss,
                    100.0 * summary.train_accuracy,
                    summary.seconds
                ),
            );
        }
    })
    .with_context(|| format!("training on {} into {}", args.data.display(), args.out.display()))?;
    bar.finish_and_clear();
    if let Some(epoch) = report.resumed_from_epoch {
        println!("resumed after epoch {epoch}");
    }
    println!(
        "trained {} epochs ({} steps) on {} samples of {} presses; {} presses held out ({})",
        report.progress.epochs_done,
        report.progress.steps,
        report.train_samples,
        report.split.train.len(),
        report.split.heldout.len(),
        files.split().display()
    );
    println!("model: {} (+ {})", files.weights.display(), files.meta().display());
    Ok(())
}
