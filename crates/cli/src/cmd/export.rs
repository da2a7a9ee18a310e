//! `pinch export`: copies a trained model with its weights in another precision (f16 halves the
//! file; the shipped model is stored so).

use anyhow::Context;
use pinch_classify::{ModelFiles, StoredPrecision, export_model};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The trained model (NAME.safetensors with its NAME.json).
    #[arg(long)]
    model: PathBuf,
    /// Where to write the copy's weights, e.g. NAME.safetensors; NAME.json and NAME.split.json
    /// go beside them. None of the three may exist yet.
    #[arg(long)]
    out: PathBuf,
    /// Store convolutions and linear layers in f16 (batch norms stay f32).
    #[arg(long)]
    f16: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let precision = if args.f16 { StoredPrecision::F16 } else { StoredPrecision::F32 };
    let (from, to) = (ModelFiles::new(&args.model), ModelFiles::new(&args.out));
    let meta = export_model(&from, &to, precision)
        .with_context(|| format!("exporting {} to {}", args.model.display(), args.out.display()))?;
    println!("{}: {} bytes ({precision:?})", args.out.display(), meta.weights_bytes);
    Ok(())
}
