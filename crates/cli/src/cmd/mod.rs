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

/// Prints a line above a progress bar, or on stderr when the bar is hidden (not a terminal),
/// so logs of non-interactive runs keep it.
pub fn say(bar: &indicatif::ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}
