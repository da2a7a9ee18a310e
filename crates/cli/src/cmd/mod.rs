//! One module per `pinch` subcommand; each exposes `Args` (clap) and `run(Args) -> anyhow::Result<()>`.

pub mod bench;
pub mod classify;
pub mod control;
pub mod dataset;
pub mod demo;
pub mod eval;
pub mod export;
pub mod gripper;
pub mod hw;
pub mod objects;
pub mod perceive;
pub mod render;
pub mod sim;
pub mod train;

/// A rayon pool of `threads` threads (None: `RAYON_NUM_THREADS`, else one per CPU) whose
/// workers have the main thread's 8 MiB of stack, which the commands were written against
/// (rayon's workers otherwise get Rust's 2 MiB default), and names that a panic report shows.
pub fn worker_pool(threads: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    const STACK_BYTES: usize = 8 << 20;
    let mut builder =
        rayon::ThreadPoolBuilder::new().stack_size(STACK_BYTES).thread_name(|i| format!("pinch-worker-{i}"));
    if let Some(threads) = threads {
        builder = builder.num_threads(threads);
    }
    builder.build().map_err(|e| anyhow::anyhow!("starting the worker threads: {e}"))
}

/// How the classifier scores a crop, for every command that classifies.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct CropScoring {
    /// Score each crop alone, not as the mean of its and its 180° turn's class probabilities
    /// (a cluster's PCA axis has no sign; see `Classifier::set_average_half_turns`).
    #[arg(long)]
    pub no_half_turn_average: bool,
}

impl CropScoring {
    /// `Some(false)` with the flag; `None` keeps the model's default.
    pub fn average_half_turns(&self) -> Option<bool> {
        self.no_half_turn_average.then_some(false)
    }

    /// Applies the flag to a loaded classifier.
    pub fn apply(&self, classifier: &mut pinch_classify::Classifier) {
        if let Some(on) = self.average_half_turns() {
            classifier.set_average_half_turns(on);
        }
    }
}

/// A TOML file's top-level table; `origin` (the flag and the path) heads every error.
pub fn toml_table(path: &std::path::Path, origin: &str) -> anyhow::Result<toml::Table> {
    use anyhow::Context;
    let text = std::fs::read_to_string(path).with_context(|| origin.to_string())?;
    toml::from_str(&text).with_context(|| origin.to_string())
}

/// The calibration at `path` (named by `flag` in the error), or the shipped DenseTact one.
pub fn calibration_or_default(
    path: Option<&std::path::Path>,
    flag: &str,
) -> anyhow::Result<pinch_tactile::sensor::Calibration> {
    use anyhow::Context;
    match path {
        Some(path) => {
            pinch_tactile::sensor::Calibration::from_path(path).with_context(|| format!("{flag} {}", path.display()))
        }
        None => Ok(pinch_tactile::sensor::Calibration::densetact_default()),
    }
}

/// Prints a line above a progress bar, or on stderr when the bar is hidden (not a terminal),
/// so logs of non-interactive runs keep it.
pub fn say(bar: &indicatif::ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// [`pinch_core::fs::write_files_together`] for a command's `--out DIR`: the folder gains all of
/// the command's files or none of them.
pub fn write_files_together(
    dir: &std::path::Path,
    write: impl FnOnce(&std::path::Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    use anyhow::Context;
    let io_error =
        |path: std::path::PathBuf, e: std::io::Error| anyhow::Error::new(e).context(path.display().to_string());
    pinch_core::fs::write_files_together(dir, io_error, write).with_context(|| format!("--out {}", dir.display()))
}
