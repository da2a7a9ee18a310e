//! Singulation: letting all but one of several grasped objects fall before the sorting, the
//! `singulate` state. Beyond the paper: its grasps of two screws end the attempt (§IV-B, 12 of
//! 225), and its conclusion names the concurrent grasping of several objects as future work.
//!
//! When the classifier names two objects (label 21), the fingertips part by a few millimetres
//! without rolling (`GripperModel::widened`: joints 2 and 3 of each finger turned against each
//! other), wait, and return to the hold, and the machine goes back to in-hand control and
//! classifies again. On the fingertips' 15.5 mm domes, a grasp of several objects most often
//! pinches one of them and cradles the others in the wedge between the domes beside it;
//! loosening the hold lets the cradled ones drop back into the bowl while the pinched one stays
//! pressed into a gel. In a probe of 2026-12-24 (not in the tree) on `pinch sim grasp
//! --attempts 100 --seed 1 --no-inhand`, the ten grasps that held two or three objects by the
//! ground truth were opened 5 mm beyond where the closing had stopped, for 0.5 s, and closed by
//! touch again: one object was held in 6, both in 1, nothing in 3. In `pinch demo`, after
//! in-hand control has pressed the object to the 8 mm hold, that form (opening to the closing's
//! stop + 5 mm, facing the fingertips again, then closing by touch) let everything fall in 20 of
//! 27 singulations of `--attempts 225 --seed 0` and sorted 3 right; loosening the hold itself
//! by 5 mm, the default, held one object afterwards in 17 of 44 and sorted 11 right (README,
//! "Singulation"). Opening alone, without closing again, does not singulate: in an earlier
//! form that opened in 0.5 mm steps while a fingertip sensed two or more clusters, all 8 grasps
//! it opened still held two to five objects (`TactileClosing::regrip_after_lift`'s docs).

use serde::{Deserialize, Serialize};

/// When and how the `singulate` state opens and closes the fingers again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Singulation {
    /// How many times one attempt may singulate before a classification in `labels` releases
    /// the grasp (0: never, the paper's behaviour).
    pub tries: usize,
    /// The classes that call for it (21: two or more objects).
    pub labels: Vec<u8>,
    /// How far the fingertip centres part from the hold, metres.
    pub open_by_m: f64,
    /// How long the loosened fingers wait for the loose objects to fall, seconds.
    pub settle_s: f64,
}

impl Default for Singulation {
    fn default() -> Self {
        Self { tries: 1, labels: vec![21], open_by_m: 0.005, settle_s: 0.5 }
    }
}

/// Opening the fingers by more than this is a release, not a singulation, metres (the gels can
/// be pressed 20 mm deep; the demo opens them to 45 mm from a 26 mm closing floor).
const MAX_OPEN_BY_M: f64 = 0.02;

impl Singulation {
    /// The paper's behaviour: a grasp of several objects is released.
    pub fn off() -> Self {
        Self { tries: 0, ..Self::default() }
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.open_by_m.is_finite() && self.open_by_m > 0.0 && self.open_by_m <= MAX_OPEN_BY_M) {
            return Err(format!(
                "`open_by_m` must be a length in metres above 0 and at most {MAX_OPEN_BY_M}, got {}",
                self.open_by_m
            ));
        }
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0) {
            return Err(format!("`settle_s` must be ≥ 0 seconds, got {}", self.settle_s));
        }
        Ok(())
    }

    /// Whether a classification as `label` singulates, after `done` singulations in this attempt.
    pub fn applies(&self, label: u8, done: usize) -> bool {
        done < self.tries && self.labels.contains(&label)
    }

    /// A few words for a run header, so that `--resume` refuses records of another setting.
    pub fn describe(&self) -> String {
        if self.tries == 0 {
            return "off".into();
        }
        let labels: Vec<String> = self.labels.iter().map(u8::to_string).collect();
        format!("{}x-on{}-open{:.1}mm-settle{:.2}s", self.tries, labels.join("+"), self.open_by_m * 1e3, self.settle_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_applies_to_its_labels_until_its_tries_are_spent() {
        let s = Singulation::default();
        assert!(s.applies(21, 0));
        assert!(!s.applies(21, 1), "one try by default");
        assert!(!s.applies(22, 0), "a plane or nothing is not singulated");
        assert!(!Singulation::off().applies(21, 0));
        assert_eq!(Singulation::off().describe(), "off");
        assert_eq!(s.describe(), "1x-on21-open5.0mm-settle0.50s");
    }

    #[test]
    fn bad_fields_are_named() {
        for open_by_m in [0.0, -0.001, f64::NAN, 0.03] {
            let err = Singulation { open_by_m, ..Singulation::default() }.validate().unwrap_err();
            assert!(err.contains("open_by_m"), "{open_by_m}: {err}");
        }
        let err = Singulation { settle_s: -1.0, ..Singulation::default() }.validate().unwrap_err();
        assert!(err.contains("settle_s"), "{err}");
        assert!(Singulation::default().validate().is_ok());
    }
}
