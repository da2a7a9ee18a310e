//! How the binary behaves towards the shell around it.

use std::process::{Command, Stdio};

#[test]
fn a_reader_that_stops_early_ends_the_command_quietly() {
    // As in `pinch objects | head -0`: the reader closes the pipe before anything is written.
    let mut child = Command::new(env!("CARGO_BIN_EXE_pinch"))
        .arg("objects")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the pinch binary runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "a closed stdout must not panic: {stderr}");
}
