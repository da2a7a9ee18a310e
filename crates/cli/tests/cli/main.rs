//! Integration tests of the `pinch` binary: it is run as a user runs it, on real files, and its
//! output and the files it writes are checked.
//!
//! One test binary with a module per command (not a binary per file): the CLI's tests then link
//! once, and the slow ones (a demo, a classification run) share the test threads with the quick
//! ones instead of running one binary after another.

mod common;

mod classify;
mod control_gripper;
mod demo;
mod hw;
mod output;
mod perceive;
mod render;
mod sim;
