//! `pinch`: the command line of the tactile small-object sorting cell.
//!
//! Every subcommand lives in its own module under `cmd/`, parses its own flags and calls the
//! library crates; nothing here is logic a library user would want.

use clap::{Parser, Subcommand};

mod cmd;

#[derive(Parser)]
#[command(
    name = "pinch",
    version,
    about = "Tactile small-object sorting cell: simulation, perception, control and drivers"
)]
struct Cli {
    /// Log filter (tracing's env-filter syntax), e.g. `info` or `pinch_control=debug`.
    #[arg(long, global = true, default_value = "warn", env = "PINCH_LOG")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Classify the objects in one tactile frame with a trained model (paper §III-E).
    Classify(cmd::classify::Args),
    /// Timings of pinch's hot paths on simulated data (`pinch bench perception`, `world`, `classifier`).
    Bench(cmd::bench::Args),
    /// The in-hand orientation controller (paper §III-D) on the rolling-contact model.
    Control(cmd::control::Args),
    /// The paper's sorting experiment (§IV-B) on the simulated cell, with a report.
    Demo(cmd::demo::Args),
    /// The tactile dataset (paper §III-E.1): generate presses in simulation, check a dataset.
    Dataset(cmd::dataset::Args),
    /// Copy a trained model with its weights stored in f16 (or f32).
    Export(cmd::export::Args),
    /// Evaluate a trained classifier: accuracy per class, screws vs daily objects, confusion.
    Eval(cmd::eval::Args),
    /// Gripper kinematics: forward kinematics and the fingertip contact workspace.
    Gripper(cmd::gripper::Args),
    /// The real gripper's Dynamixel bus: emulate it, scan it, drive the gripper on it.
    Hw(cmd::hw::Args),
    /// The object catalogue: labels, dimensions, masses.
    Objects(cmd::objects::Args),
    /// Tactile perception (paper §III-B) of one frame: deformation, DBSCAN, clusters, PCA, p_obj.
    Perceive(cmd::perceive::Args),
    /// Render a simulated DenseTact frame of objects (or a sphere) pressed into the gel.
    Render(cmd::render::Args),
    /// The simulated cell: grasp attempts on a pile in the bowl, scored against ground truth.
    Sim(cmd::sim::Args),
    /// Train the object classifier (paper §III-E.3) on a dataset folder.
    Train(cmd::train::Args),
}

fn main() -> std::process::ExitCode {
    die_quietly_on_a_closed_pipe();
    let cli = Cli::parse();
    if let Err(err) = init_logging(&cli.log) {
        eprintln!("error: {}", error_report(&err));
        return std::process::ExitCode::FAILURE;
    }
    let result = on_a_rayon_worker(|| run(cli.command));
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error_report(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Runs `command` on a worker thread of a rayon pool sized as rayon's global pool would be
/// (`RAYON_NUM_THREADS`, else one thread per CPU). rapier's parallel step, the tactile renderer,
/// the depth camera and the classifier's backend call into rayon, the first several times per
/// simulated millisecond. Called from a thread outside the pool, each call hands its work to the
/// pool and puts the caller to sleep until it is done (a futex wake-up and two context switches,
/// a sixth of `pinch sim grasp`'s time on one thread under `perf`); called from a worker, the
/// caller takes part in the work.
fn on_a_rayon_worker(command: impl FnOnce() -> anyhow::Result<()> + Send) -> anyhow::Result<()> {
    cmd::worker_pool(None)?.install(command)
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Bench(args) => cmd::bench::run(args),
        Command::Classify(args) => cmd::classify::run(args),
        Command::Control(args) => cmd::control::run(args),
        Command::Dataset(args) => cmd::dataset::run(args),
        Command::Demo(args) => cmd::demo::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Export(args) => cmd::export::run(args),
        Command::Gripper(args) => cmd::gripper::run(args),
        Command::Hw(args) => cmd::hw::run(args),
        Command::Objects(args) => cmd::objects::run(args),
        Command::Perceive(args) => cmd::perceive::run(args),
        Command::Render(args) => cmd::render::run(args),
        Command::Sim(args) => cmd::sim::run(args),
        Command::Train(args) => cmd::train::run(args),
    }
}

/// The error and its causes, as `{:#}` writes them, less the causes that the message above them
/// already quotes: our typed errors put their source into their own message (so that a library
/// user's `to_string()` is whole), which anyhow's chain would print a second time.
fn error_report(err: &anyhow::Error) -> String {
    let mut report = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if report.is_empty() {
            report = text;
        } else if !report.contains(&text) {
            report = format!("{report}: {text}");
        }
    }
    report
}

/// `pinch dataset stats DIR | head` closes our stdout early. Rust ignores SIGPIPE, so the next
/// `println!` fails with EPIPE and panics; a command-line tool should instead end quietly, as
/// `cat` does. std has no stable switch for this (`-Zon-broken-pipe` is nightly), hence libc.
fn die_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn init_logging(filter: &str) -> anyhow::Result<()> {
    let filter = tracing_subscriber::EnvFilter::try_new(filter).map_err(|e| {
        anyhow::anyhow!(
            "--log {filter:?} (or PINCH_LOG): not a tracing filter ({e}); expected e.g. `info` or `pinch_sim=debug`"
        )
    })?;
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::error_report;
    use anyhow::Context;

    /// An error that quotes its source in its message, as a thiserror `"{path}: {source}"` does.
    #[derive(Debug)]
    struct Quoting {
        source: std::io::Error,
    }

    impl std::fmt::Display for Quoting {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "data/x.png: {}", self.source)
        }
    }

    impl std::error::Error for Quoting {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn a_cause_the_message_already_quotes_is_written_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        let err = anyhow::Error::new(Quoting { source: io }).context("--depth");
        assert_eq!(error_report(&err), "--depth: data/x.png: No such file or directory (os error 2)");
        let plain: anyhow::Result<()> = Err(anyhow::anyhow!("bad value")).context("--seed");
        assert_eq!(error_report(&plain.unwrap_err()), "--seed: bad value");
    }
}
