//! What the `classification` state asks of a classifier. The network lives in its own crate;
//! the pipeline only knows this trait, so any model (or a user's own) plugs in. Also the one
//! check the machine makes of an answer against the joints, [`overrule_plane`].

use pinch_core::TactileFrame;
use pinch_core::dataset::PLANE_LABEL;
use pinch_tactile::Perception;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One fingertip's view of the held object: its frame and the perception of it.
#[derive(Debug, Clone)]
pub struct TactileView<'a> {
    pub frame: &'a TactileFrame,
    pub perception: &'a Perception,
}

/// A class and the classifier's confidence in it (softmax probability, 0–1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub label: u8,
    pub confidence: f32,
    /// Every class's probability, by label, where the classifier gives them (empty where it
    /// names only its choice). The attempt records keep them, so a decision rule can be
    /// re-scored on a finished run.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub probabilities: BTreeMap<u8, f32>,
}

impl Prediction {
    /// A prediction that names only its class and confidence.
    pub fn new(label: u8, confidence: f32) -> Self {
        Self { label, confidence, probabilities: BTreeMap::new() }
    }

    /// The plane's probability where it exceeds that of the class named, as after
    /// [`overrule_plane`]; None otherwise.
    pub fn overruled_plane(&self) -> Option<f32> {
        self.probabilities.get(&PLANE_LABEL).copied().filter(|&plane| plane > self.confidence)
    }

    /// The most probable class other than `excluded`, with its probability; `None` where the
    /// distribution is not known or holds no other class.
    pub fn best_except(&self, excluded: u8) -> Option<(u8, f32)> {
        self.probabilities
            .iter()
            .filter(|&(&label, _)| label != excluded)
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0)))
            .map(|(&label, &p)| (label, p))
    }
}

/// Why a classifier could not answer.
pub type ClassifierError = Box<dyn std::error::Error + Send + Sync>;

/// Classifies the object held between the fingertips.
pub trait ObjectClassifier: Send {
    /// One prediction from one or more views (one per fingertip sensor in use); a classifier
    /// that reads one view uses the first.
    fn classify(&mut self, views: &[TactileView<'_>]) -> Result<Prediction, ClassifierError>;
}

/// A classification as a plane or nothing ([`PLANE_LABEL`]) that the joints contradict, turned
/// into the most probable other class. A plane is what the fingertips feel pressed against each
/// other with nothing between; then the pinch extent (the fingertips' distance from the joints
/// less both gel radii plus both dents, `pinch_control::pinch_extent_m`) is about zero. Where it
/// exceeds `max_extent_m`, something that thick holds the fingertips apart, so 22 cannot be
/// right; releasing the object is a failure either way, while its next class may be right. In
/// the two 225-attempt runs of stage 7 (models/README.md), 14 single held objects were named
/// 22, 6 of them held more than 2 mm apart; the 12 empty grasps named 22 measured 0.0 mm. An
/// empty grasp can measure more (five named 21 measured 3.7–9.6 mm, pile objects pressed into
/// the gels beside the line between them), and one named 22 there is sorted for nothing: a
/// wasted motion, where the release would not have scored either.
/// Unchanged where the label is another, the extent or the rule is absent, or the
/// classifier gives no distribution.
pub fn overrule_plane(prediction: Prediction, pinch_extent_m: Option<f64>, max_extent_m: Option<f64>) -> Prediction {
    let contradicted = matches!((pinch_extent_m, max_extent_m), (Some(e), Some(max)) if e > max);
    if prediction.label != PLANE_LABEL || !contradicted {
        return prediction;
    }
    match prediction.best_except(PLANE_LABEL) {
        Some((label, confidence)) => Prediction { label, confidence, ..prediction },
        None => prediction,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_other_class_comes_from_the_distribution() {
        let plane = Prediction { label: 22, confidence: 0.5, probabilities: [(1, 0.2), (7, 0.3), (22, 0.5)].into() };
        assert_eq!(plane.best_except(22), Some((7, 0.3)));
        assert_eq!(plane.best_except(1), Some((22, 0.5)));
        assert_eq!(Prediction::new(22, 0.5).best_except(22), None, "no distribution, no runner-up");
    }

    #[test]
    fn a_plane_is_overruled_only_where_the_fingertips_are_held_apart() {
        let plane = Prediction { label: 22, confidence: 0.5, probabilities: [(1, 0.2), (7, 0.3), (22, 0.5)].into() };
        let rule = Some(0.002);
        let overruled = overrule_plane(plane.clone(), Some(0.0052), rule);
        assert_eq!((overruled.label, overruled.confidence), (7, 0.3));
        assert_eq!(overruled.probabilities, plane.probabilities, "the distribution is kept");
        assert_eq!((overruled.overruled_plane(), plane.overruled_plane()), (Some(0.5), None));
        assert_eq!(overrule_plane(plane.clone(), Some(0.0), rule), plane, "fingertips pressed together: a plane");
        assert_eq!(overrule_plane(plane.clone(), Some(0.002), rule), plane, "the bound itself is not beyond it");
        assert_eq!(overrule_plane(plane.clone(), None, rule), plane, "nothing sensed, no extent");
        assert_eq!(overrule_plane(plane.clone(), Some(0.0052), None), plane, "the rule off");
        assert_eq!(overrule_plane(Prediction::new(22, 0.5), Some(0.0052), rule), Prediction::new(22, 0.5));
        let screw = Prediction { label: 7, ..plane };
        assert_eq!(overrule_plane(screw.clone(), Some(0.0052), rule), screw, "only a plane is overruled");
    }

    #[test]
    fn a_tie_goes_to_the_lower_label_and_old_records_still_read() {
        let tied = Prediction { label: 3, confidence: 0.4, probabilities: [(3, 0.4), (8, 0.3), (6, 0.3)].into() };
        assert_eq!(tied.best_except(3), Some((6, 0.3)));
        let old: Prediction = serde_json::from_str(r#"{"label":3,"confidence":0.9}"#).unwrap();
        assert_eq!(old, Prediction::new(3, 0.9));
        let round: Prediction = serde_json::from_str(&serde_json::to_string(&tied).unwrap()).unwrap();
        assert_eq!(round, tied);
    }
}
