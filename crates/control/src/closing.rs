//! Closing the fingers under tactile feedback, the grasp's `close` step (paper §III-C) done by
//! touch: the fingers close in steps until the right fingertip (the paper's only sensor; or
//! both) senses a pinch, instead of closing to a fixed separation. The same [`TactileClosing`]
//! drives the pipeline's `grasp` state on any gripper and the simulated attempts of `pinch sim
//! grasp`; the caller supplies how to close to a separation and whether a fingertip senses a
//! pinch, so this module talks to no device.

use nalgebra::{Point3, Vector3};
use pinch_core::params::first_not_positive;
use pinch_kinematics::Side;
use serde::{Deserialize, Serialize};

/// Closing under tactile feedback: the fingers close in small steps from `start_separation_m`
/// and stop once perception finds a cluster inside the pinch cone on the right fingertip (or
/// on both: `pinch_on_both_fingertips`, and `touched_at_start_needs_both` when the right one
/// was touched before the fingers moved), then squeeze `squeeze_m`
/// further (never past `closed_posture`). Stopping at the first sensed contact keeps the gels'
/// overlap — the lens in which anything is pinched — as small as the held object allows,
/// instead of squeezing a clump to a fixed separation (the XL430s' current limit does the same
/// on the real gripper, more crudely).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TactileClosing {
    /// Fingertip centre separation the fingers jump to before stepping, metres.
    pub start_separation_m: f64,
    /// Separation the fingers close to at most, metres. The two 15.5 mm hemispheres meet at
    /// 31 mm, and the simulated world has no gel–gel contact, so overlapping them much further
    /// is not a physical grasp there: at 22 mm (9 mm of overlap), on a pile of #4 screws
    /// (seed 0, 30 attempts), a screw rode along with the fingertips through five attempts and
    /// was "sorted" each time without leaving the bowl (at 26 mm this was seen once in 225
    /// attempts); 1 of the 30 attempts succeeded, against 0 of 30 at 26 mm.
    pub min_separation_m: f64,
    pub step_m: f64,
    /// How much further the fingers close after the first sensed contact, metres. 0: stop
    /// where the contact was sensed. Measured over 90 attempts of `pinch demo --attempts 30`
    /// on seeds 0, 1 and 3 each: a 1 mm squeeze rejected 15 attempts as two objects and
    /// succeeded in 31 (both fingertips), 0 mm rejected 5 and succeeded in 36. Pressing on
    /// past the first dent pinches the neighbours in the gels' lens too.
    /// Squeezing 1 mm further only once the object was lifted clear of the pile did not help
    /// either: on seed 1, 5 of 30 attempts succeeded against 17, and 7 single objects were
    /// misclassified, against none, since the classifier saw deeper dents than it was trained on.
    pub squeeze_m: f64,
    /// Only a cluster whose contact estimate lies within this angle of the gel's apex (+z of
    /// the fingertip frame, towards the other fingertip) counts as contact; None: any cluster.
    /// With the fingers pointing down, the descent presses the pile into the gels' undersides,
    /// 60–90° off the apex, while an object pinched between the fingertips is first touched
    /// within asin(lens radius / gel radius) ≈ 33° of it (an 8.4 mm lens at 26 mm separation,
    /// 15.5 mm gels). With None, any cluster stopped the closing: 145 attempts of `pinch demo`
    /// (seed 0) failed 50 grasps, mostly where the descent had already pressed the right gel;
    /// with the 45° cone the same seed's first 40 attempts failed 6 grasps instead of 19.
    /// (Counting a cluster only once it had deepened by 1 mm held clumps of 2–5 screws in 3 of
    /// 5 attempts.)
    pub pinch_cone_rad: Option<f64>,
    /// Whether a pinch needs a cluster inside the cone on both fingertips, not on the right one
    /// only (the paper's single sensor; pinch's use of the second sensor, the paper's future
    /// work). Off by default. An object held between the fingertips dents both gels alike, since
    /// the forces on it balance; a pile object pushed against one gel from below or the side
    /// dents that gel alone, and stops the right-only closing early (34 of the 36 failed grasps
    /// of `pinch sim grasp --attempts 100 --seed 1` stopped at 33–40 mm, 20 of them at the
    /// start). The pipeline in single-sensor mode reads the right fingertip whatever this says,
    /// and `pinch demo --one-sensor` clears it; `pinch sim grasp --both-fingertips` sets it.
    /// Measured against the right one alone, it grasps more but sorts less, because the
    /// closings it lets go on hold more objects: `pinch sim grasp --attempts 100 --seed 1`
    /// sensed 73 grasps against 64 (single objects 34 against 33, two or more 39 against 33);
    /// `pinch demo --attempts 225 --seed 0` failed 28 grasps against 47 but held two or more
    /// objects in 78 against 51, and sorted 29 right (12.9 %) against 36 (16.0 %). (30-attempt
    /// screens on seeds 0 and 1 had shown 15 right against 13.)
    pub pinch_on_both_fingertips: bool,
    /// A pinch the right fingertip senses already at `start_separation_m`, before the fingers
    /// have closed at all, was not made by the closing: the descent pressed a pile object
    /// against the gel. With this on (the default), such a closing goes on until both
    /// fingertips sense a pinch; a regrip, which starts where a sensed pinch left the fingers,
    /// never does, nor does a cell with one sensor ([`Self::for_sensors`]). Without it, 61 of
    /// 180 demo attempts (seeds 1, 3 and 4, 30 attempts each, with and without the joined
    /// perception) stopped at the start, and 34 of those 61 failed the grasp, against 11 of the
    /// 114 that stopped further in. Measured against it off: `pinch sim grasp --attempts 100
    /// --seed 1` sensed 59 grasps against 41 (one object 44 against 30, two or more 15 against
    /// 12, no disagreement against 1), and on seed 2 (`--no-inhand`) 57 against 43 (one object
    /// 46 against 37); `pinch demo --attempts 30` on seeds 3, 1 and 4 sorted 38
    /// of 90 right against 30 (failed grasps 18 against 28, two or more objects held 17
    /// against 9). (Closing at least one step past such a touch even where both fingertips
    /// sensed a pinch at the start did not pay: 55 grasps, 34 of one object, 21 of two or more;
    /// the demo screens sorted 38 of 90 again. Nor did a regrip that waits for both
    /// fingertips: 53 grasps, 39 of one object, on seed 1; 53 and 38 on seed 2.)
    pub touched_at_start_needs_both: bool,
    /// When nothing is sensed after the lift although the closing had stopped at a sensed
    /// pinch, close by touch again from there: an object lifted lightly held relaxes below
    /// perception's 3 mm and would count as a failed grasp, then fall back into the bowl when
    /// the fingers open. Closing again only in that case leaves every other grasp as it was.
    /// (The opposite move, opening the fingers in 0.5 mm steps by up to 3 mm while a fingertip
    /// sensed two or more clusters after the lift, to let the extra objects fall, did not
    /// singulate: on `pinch sim grasp --attempts 30 --seed 0` all 8 grasps it opened still held
    /// two to five objects by the ground truth, their dents only fell below perception's 3 mm,
    /// and disagreements rose from 1 to 5; `pinch demo --attempts 30` on seed 0 succeeded in
    /// 23.3 % instead of 40.0 %.)
    ///
    /// (Regripping the same way when the right fingertip lost the object during in-hand control,
    /// once per attempt, did not pay: on `pinch demo --attempts 30`, seeds 0 and 1, it found the
    /// object again in 1 of 6 losses, and the pile it disturbed gave 7 and 14 successes against
    /// 12 and 17 without it. Without it the ground truth at the loss still has the object
    /// touching a gel (seed 1: 5 of 5 losses), but on its way out: in a traced loss it slid from
    /// 33–41° off the right apex, 5 mm deep, to 69° and 1 mm within one 0.1 s control period,
    /// and fingertips turned back to face each other closed on nothing.)
    pub regrip_after_lift: bool,
}

/// The smallest closing step: below it, the separation stops changing in f64 before the loop
/// reaches its floor (and closing by micrometres is no closing).
const MIN_STEP_M: f64 = 1e-6;

impl TactileClosing {
    pub fn validate(&self) -> Result<(), String> {
        let lengths = [
            ("start_separation_m", self.start_separation_m),
            ("min_separation_m", self.min_separation_m),
            ("step_m", self.step_m),
        ];
        if let Some((name, v)) = first_not_positive(&lengths) {
            return Err(format!("`{name}` must be a positive length in metres, got {v}"));
        }
        if self.step_m < MIN_STEP_M {
            return Err(format!("`step_m` must be at least {MIN_STEP_M} m, got {}", self.step_m));
        }
        if self.min_separation_m > self.start_separation_m {
            return Err(format!(
                "`min_separation_m` ({}) must not exceed `start_separation_m` ({})",
                self.min_separation_m, self.start_separation_m
            ));
        }
        if !(self.squeeze_m.is_finite() && self.squeeze_m >= 0.0) {
            return Err(format!("`squeeze_m` must be a length ≥ 0 in metres, got {}", self.squeeze_m));
        }
        match self.pinch_cone_rad {
            Some(cone) if !(cone.is_finite() && cone > 0.0) => {
                Err(format!("`pinch_cone_rad` must be a positive angle in radians, got {cone}"))
            }
            _ => Ok(()),
        }
    }

    /// Whether a contact at `contact_m` (fingertip frame) is inside the pinch cone.
    pub fn counts_as_pinch(&self, contact_m: &Point3<f64>) -> bool {
        let Some(cone) = self.pinch_cone_rad else { return true };
        // A contact at the hemisphere centre has no direction: never a pinch.
        contact_m.coords.norm() > 0.0 && contact_m.coords.angle(&Vector3::z()) <= cone
    }

    /// The closing as a cell that reads `both_sensors` (or the right one only) runs it: a pinch
    /// on both fingertips, at any separation or after a touch at the start, needs both sensors.
    pub fn for_sensors(self, both_sensors: bool) -> Self {
        Self {
            pinch_on_both_fingertips: self.pinch_on_both_fingertips && both_sensors,
            touched_at_start_needs_both: self.touched_at_start_needs_both && both_sensors,
            ..self
        }
    }

    /// Whether one fingertip's clusters, given by their contact estimates, sense a pinch: any
    /// of them inside the cone.
    pub fn senses_pinch<'a>(&self, contacts_m: impl IntoIterator<Item = &'a Point3<f64>>) -> bool {
        contacts_m.into_iter().any(|p| self.counts_as_pinch(p))
    }
}

impl Default for TactileClosing {
    fn default() -> Self {
        Self {
            start_separation_m: 0.040,
            min_separation_m: 0.026,
            step_m: 0.001,
            squeeze_m: 0.0,
            pinch_cone_rad: Some(45f64.to_radians()),
            pinch_on_both_fingertips: false,
            touched_at_start_needs_both: true,
            regrip_after_lift: true,
        }
    }
}

/// Where a [`TactileClosing`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosingOutcome {
    /// A pinch was sensed before `min_separation_m` was reached.
    pub contact: bool,
    /// Separation at which the pinch was sensed (or the closing gave up), metres.
    pub sensed_at_m: f64,
    /// Separation the fingers were left at, after the squeeze, metres.
    pub closed_to_m: f64,
}

impl ClosingOutcome {
    /// A few words for a log or a state's exit reason, with a leading space.
    pub fn describe(&self) -> String {
        let mm = |m: f64| m * 1e3;
        if self.contact && self.closed_to_m == self.sensed_at_m {
            format!(" (pinch contact at {:.1} mm)", mm(self.sensed_at_m))
        } else if self.contact {
            format!(" (pinch contact at {:.1} mm, squeezed to {:.1} mm)", mm(self.sensed_at_m), mm(self.closed_to_m))
        } else {
            format!(" (no pinch contact down to {:.1} mm)", mm(self.closed_to_m))
        }
    }
}

impl TactileClosing {
    /// The closing that goes on one step inside where `stopped` left the fingers, for a
    /// regrip ([`Self::regrip_after_lift`]); None when it is off, or when the first closing
    /// sensed nothing or already reached `min_separation_m`.
    pub fn regrip(&self, stopped: &ClosingOutcome) -> Option<TactileClosing> {
        // The separations are sums of steps, so one step above the minimum may fall a rounding
        // error short of it: compare with a nanometre's slack and clamp.
        let next = stopped.closed_to_m - self.step_m;
        (self.regrip_after_lift && stopped.contact && next > self.min_separation_m - 1e-9).then_some(TactileClosing {
            start_separation_m: next.max(self.min_separation_m),
            touched_at_start_needs_both: false,
            ..*self
        })
    }

    /// Runs the closing on `cell` (whatever owns the gripper and the fingertip sensors):
    /// `close_to(cell, separation)` moves the fingers (and lets them settle, or move for one
    /// sensor frame), `senses_pinch(cell, side)` reads one fingertip (typically: perception
    /// finds a cluster whose contact estimate [`Self::counts_as_pinch`]). The right fingertip is
    /// read at every step, the left one (with `pinch_on_both_fingertips`, or after a touch at
    /// the start with `touched_at_start_needs_both`) only after the right one sensed a pinch.
    /// A closing that starts at `min_separation_m` and is touched only on the right there ends
    /// without contact (so no regrip follows).
    pub fn close<C, E>(
        &self,
        cell: &mut C,
        mut close_to: impl FnMut(&mut C, f64) -> Result<(), E>,
        mut senses_pinch: impl FnMut(&mut C, Side) -> Result<bool, E>,
    ) -> Result<ClosingOutcome, E> {
        let mut separation = self.start_separation_m;
        let mut on_both = self.pinch_on_both_fingertips;
        let mut at_start = true;
        let contact = loop {
            close_to(cell, separation)?;
            let right = senses_pinch(cell, Side::Right)?;
            on_both |= right && at_start && self.touched_at_start_needs_both;
            at_start = false;
            let sensed = right && (!on_both || senses_pinch(cell, Side::Left)?);
            if sensed || separation <= self.min_separation_m {
                break sensed;
            }
            separation = (separation - self.step_m).max(self.min_separation_m);
        };
        let squeezed = (separation - self.squeeze_m).max(self.min_separation_m);
        close_to(cell, squeezed)?;
        Ok(ClosingOutcome { contact, sensed_at_m: separation, closed_to_m: squeezed })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scripted fingertips that sense a pinch once the fingers are at or inside `contact_at_m`;
    /// records every commanded separation.
    fn run(closing: &TactileClosing, contact_at_m: f64) -> (ClosingOutcome, Vec<f64>) {
        let (outcome, commanded, _) = run_sides(closing, contact_at_m, contact_at_m);
        (outcome, commanded)
    }

    /// The same with the right and the left fingertip touching at their own separations; also
    /// returns which fingertip was read at each step.
    fn run_sides(closing: &TactileClosing, right_at_m: f64, left_at_m: f64) -> (ClosingOutcome, Vec<f64>, Vec<Side>) {
        let mut cell: (Vec<f64>, Vec<Side>) = Default::default();
        let outcome = closing
            .close(
                &mut cell,
                |(commanded, _), s| {
                    commanded.push(s);
                    Ok::<_, ()>(())
                },
                |(commanded, read), side| {
                    read.push(side);
                    let at = if side == Side::Right { right_at_m } else { left_at_m };
                    Ok(*commanded.last().unwrap() <= at + 1e-12)
                },
            )
            .unwrap();
        (outcome, cell.0, cell.1)
    }

    #[test]
    fn on_both_fingertips_the_closing_waits_for_the_second_and_reads_the_left_only_after_the_right() {
        let both = TactileClosing { pinch_on_both_fingertips: true, ..TactileClosing::default() };
        let (outcome, _, read) = run_sides(&both, 0.0385, 0.0365);
        assert!((outcome.sensed_at_m - 0.036).abs() < 1e-9, "the left touched last, at 36 mm: {outcome:?}");
        use Side::{Left, Right};
        assert_eq!(
            read,
            [Right, Right, Right, Left, Right, Left, Right, Left],
            "40, 39 mm: right only; 38–36 mm: both"
        );
        let (left_first, _, _) = run_sides(&both, 0.0345, 0.0385);
        assert!((left_first.sensed_at_m - 0.034).abs() < 1e-9, "the right touched last, at 34 mm: {left_first:?}");

        let right_only = TactileClosing { pinch_on_both_fingertips: false, ..both };
        let (outcome, _, read) = run_sides(&right_only, 0.0385, 0.0365);
        assert!((outcome.sensed_at_m - 0.038).abs() < 1e-9, "{outcome:?}");
        assert!(read.iter().all(|&side| side == Right));
    }

    #[test]
    fn a_touch_at_the_start_waits_for_both_fingertips_and_a_touch_later_does_not() {
        let closing = TactileClosing { touched_at_start_needs_both: true, ..TactileClosing::default() };
        let (pressed_before, _, read) = run_sides(&closing, 0.045, 0.0345);
        assert!(pressed_before.contact && (pressed_before.sensed_at_m - 0.034).abs() < 1e-9, "{pressed_before:?}");
        assert_eq!(read[..3], [Side::Right, Side::Left, Side::Right], "the left is read from the first step on");
        let (pinched, _, read) = run_sides(&closing, 0.0385, 0.0);
        assert!((pinched.sensed_at_m - 0.038).abs() < 1e-9, "a touch the closing made: {pinched:?}");
        assert!(read.iter().all(|&side| side == Side::Right));
        let one_sensor = closing.for_sensors(false);
        assert!(!one_sensor.touched_at_start_needs_both);
        let regrip = closing.regrip(&pinched).expect("a regrip below the first stop");
        assert!(!regrip.touched_at_start_needs_both, "a regrip starts on the object it held");
    }

    #[test]
    fn a_step_too_small_to_move_the_fingers_is_refused() {
        let err = TactileClosing { step_m: 1e-300, ..TactileClosing::default() }.validate().unwrap_err();
        assert!(err.contains("step_m") && err.contains("at least 0.000001"), "{err}");
    }

    #[test]
    fn stops_at_the_first_sensed_pinch_and_squeezes_no_further_by_default() {
        let closing = TactileClosing::default();
        let (outcome, commanded) = run(&closing, 0.0305);
        assert!(outcome.contact);
        assert!((outcome.sensed_at_m - 0.030).abs() < 1e-9, "{outcome:?}");
        assert_eq!(outcome.closed_to_m, outcome.sensed_at_m);
        assert_eq!(commanded.len(), 12, "40 → 30 mm in 1 mm steps, then the squeeze: {commanded:?}");
        assert_eq!(outcome.describe(), " (pinch contact at 30.0 mm)");
    }

    #[test]
    fn squeezes_but_never_past_the_minimum_and_reports_no_contact() {
        let closing = TactileClosing { squeeze_m: 0.002, ..TactileClosing::default() };
        let (squeezed, _) = run(&closing, 0.0271);
        assert!((squeezed.sensed_at_m - 0.027).abs() < 1e-9 && squeezed.closed_to_m == closing.min_separation_m);
        let (nothing, commanded) = run(&closing, 0.0);
        assert!(!nothing.contact && nothing.closed_to_m == closing.min_separation_m);
        assert!(commanded.iter().all(|&s| s >= closing.min_separation_m));
        assert_eq!(nothing.describe(), " (no pinch contact down to 26.0 mm)");
    }

    #[test]
    fn a_fingertip_senses_a_pinch_when_any_cluster_is_inside_the_cone() {
        let closing = TactileClosing::default();
        let (apex, underside) = (Point3::new(0.0, 0.003, 0.015), Point3::new(0.0, 0.015, 0.002));
        assert!(closing.senses_pinch([&underside, &apex]));
        assert!(!closing.senses_pinch([&underside]));
        assert!(!closing.senses_pinch(std::iter::empty()), "no cluster, no pinch");
    }

    #[test]
    fn a_regrip_goes_on_from_where_the_closing_stopped() {
        let closing = TactileClosing::default();
        let (first, _) = run(&closing, 0.0305);
        let regrip = closing.regrip(&first).expect("stopped at a pinch above the minimum");
        assert!((regrip.start_separation_m - 0.029).abs() < 1e-9);
        let (second, commanded) = run(&regrip, 0.0275);
        assert!(second.contact && (second.sensed_at_m - 0.027).abs() < 1e-9);
        assert!(commanded.iter().all(|&s| s < first.closed_to_m));
        let (nothing, _) = run(&closing, 0.0);
        assert_eq!(closing.regrip(&nothing), None, "nothing sensed: no regrip");
        let (near_minimum, _) = run(&closing, 0.0272);
        assert!((near_minimum.closed_to_m - 0.027).abs() < 1e-9, "{near_minimum:?}");
        let last_step = closing.regrip(&near_minimum).expect("one step above the minimum is left");
        assert_eq!(last_step.start_separation_m, closing.min_separation_m);
        let (at_minimum, _) = run(&closing, 0.0262);
        assert_eq!(closing.regrip(&at_minimum), None, "at the minimum already");
        assert_eq!(TactileClosing { regrip_after_lift: false, ..closing }.regrip(&first), None);
    }

    #[test]
    fn a_device_error_stops_the_closing() {
        let result = TactileClosing::default().close(
            &mut 0,
            |calls, _| {
                *calls += 1;
                if *calls == 3 { Err("servo overload") } else { Ok(()) }
            },
            |_, _| Ok(false),
        );
        assert_eq!(result, Err("servo overload"));
    }

    #[test]
    fn the_pinch_cone_admits_contacts_near_the_apex_only() {
        let closing = TactileClosing::default();
        assert!(closing.counts_as_pinch(&Point3::new(0.0, 0.005, 0.014)));
        assert!(!closing.counts_as_pinch(&Point3::new(0.0, 0.014, 0.005)));
        assert!(!closing.counts_as_pinch(&Point3::origin()));
        assert!(TactileClosing { pinch_cone_rad: None, ..closing }.counts_as_pinch(&Point3::new(0.0, 0.015, 0.0)));
        assert!(TactileClosing { step_m: 0.0, ..closing }.validate().is_err());
    }
}
