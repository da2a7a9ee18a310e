//! # pinch-pipeline
//!
//! The sorting cell's finite-state machine, paper §IV-B: `initial` → `detect` (looping while the
//! depth frame is inadequate) → `ready_for_grasp` → `grasp` (back to `detect` when the fingertips
//! sense nothing) → `control` (the in-hand controller, §III-D) → `classification` (back to
//! `initial` on two screws or a plane; beyond the paper, two objects go to `singulate` first,
//! [`singulation`]) → `sort`. It drives only `pinch-core`'s device traits, so
//! the same machine runs the simulated cell and the real one. Every attempt leaves an
//! [`AttemptRecord`] in a JSON Lines file ([`record`]).

pub mod classifier;
pub mod harvest;
pub mod machine;
pub mod record;
pub mod report;
pub mod singulation;
mod state;
pub mod stats;

pub use classifier::{ClassifierError, ObjectClassifier, Prediction, TactileView, overrule_plane};
pub use machine::{
    Algorithms, BinLayout, Cell, FingerWait, FrameSink, Pipeline, PipelineConfig, PipelineError, RunSummary, Start,
    TactileClosing,
};
pub use pinch_core::GroundTruth;
pub use record::{AttemptRecord, RecordError, RecordWriter, RunHeader, StateVisit, read_records};
pub use report::{RunReport, SettingScore};
pub use singulation::Singulation;
pub use state::{Outcome, State};
