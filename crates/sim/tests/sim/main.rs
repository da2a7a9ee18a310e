//! Integration tests of the simulation: the gel renderer, dataset generation and the physics
//! world, each against what it models (Hertz contact, the paper's collection protocol, a pile
//! at rest, a screw held under gravity).
//!
//! One test binary with a module per subject (not a binary per file): the tests link once and
//! the slow world checks share the test threads instead of running one binary after another.

mod dataset;
mod hertz;
mod tactile;
mod world_devices;
mod world_grip;
mod world_pile;
