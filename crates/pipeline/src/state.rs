//! The states of the paper's finite-state machine (§IV-B) and how an attempt can end.

use serde::{Deserialize, Serialize};

/// The paper's states, plus `Sort` (drop the object in its class's bin), `Singulate` (let all
/// but one of several held objects fall, [`crate::singulation`]) and `SafeStop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    Initial,
    Detect,
    ReadyForGrasp,
    Grasp,
    Control,
    Classification,
    Singulate,
    Sort,
    SafeStop,
}

impl State {
    /// The transitions of the paper's graph (§IV-B, Fig. 2), with `Sort` after a classification
    /// and `SafeStop` reachable from anywhere:
    /// initial → detect; detect → detect (inadequate frame) | ready_for_grasp;
    /// ready_for_grasp → grasp; grasp → control | detect (nothing sensed);
    /// control → classification | initial (object lost); classification → sort | initial
    /// (two screws or a plane); sort → initial. Beyond the paper: classification → singulate
    /// (two objects held); singulate → control (one is held again) | initial (none is).
    pub fn may_go_to(self, next: State) -> bool {
        use State::*;
        matches!(
            (self, next),
            (_, SafeStop)
                | (Initial, Detect)
                | (Detect, Detect)
                | (Detect, ReadyForGrasp)
                | (ReadyForGrasp, Grasp)
                | (Grasp, Control)
                | (Grasp, Detect)
                | (Control, Classification)
                | (Control, Initial)
                | (Classification, Sort)
                | (Classification, Initial)
                | (Sort, Initial)
                | (Classification, Singulate)
                | (Singulate, Control)
                | (Singulate, Initial)
        )
    }
}

/// How one attempt ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// Classified and dropped in the bin of `label`.
    Sorted { label: u8 },
    /// The fingertips sensed nothing after the lift.
    GraspFailed,
    /// The classifier saw two objects (21) or a plane / nothing (22): back to `initial` (also
    /// when a singulation left nothing held, or two objects still).
    Rejected { label: u8 },
    /// The object left the fingertips during in-hand control.
    LostInControl,
    /// The controller did not centre the object within its step bound; classified anyway.
    /// (Kept as its own outcome so the report can count it.)
    ControlDidNotConverge,
    /// The cell stopped safely; the reason says why.
    SafeStop { reason: String },
}

impl Outcome {
    pub fn is_safe_stop(&self) -> bool {
        matches!(self, Outcome::SafeStop { .. })
    }
}
