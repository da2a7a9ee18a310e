//! Helpers shared by the CLI integration tests: run the built `pinch` binary, read its output.

use std::process::{Command, Output};

/// Runs `pinch` with `args` and waits for it.
pub fn pinch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pinch")).args(args).output().expect("the pinch binary runs")
}

/// Lossy UTF-8 text of a stream's bytes.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The command's standard error as text.
pub fn stderr(out: &Output) -> String {
    text(&out.stderr)
}
