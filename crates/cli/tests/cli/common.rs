//! Helpers shared by the CLI integration tests: run the built `pinch` binary, read its output.

use std::path::Path;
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

/// A path as the `&str` argument the command line takes.
pub fn path_str(path: &Path) -> &str {
    path.to_str().expect("temporary paths are UTF-8")
}

/// Runs `pinch` with `args`, which must fail, without a panic, naming every one of `needles`.
pub fn assert_fails_naming(args: &[&str], needles: &[&str]) {
    let out = pinch(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let err = stderr(&out);
    for needle in needles {
        assert!(err.contains(needle), "{args:?}: `{needle}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}
