//! The run report: success (the single held object sorted into its own bin, counted over all
//! attempts), the paper's own count beside it, the breakdown, the confusion of the predictions
//! against the simulator's ground truth, and the time spent per state.
//!
//! The paper's 88 % (§IV-B) is 198 of 225 attempts that "resulted in successful object
//! extraction from the cluttered environment and subsequent object classification": the 198
//! grasps that were neither failed (12) nor classified as two screws or a plane (12). Its Fig. 9
//! confusion is over those 198 and holds misnamed screws (1 and 7 taken for 5, 3 and 8 for 6),
//! so a wrong label still counts there. [`SettingScore::extracted`] is that count: one object
//! held (by the simulator's ground truth, since the paper calls a grasp of two screws a failed
//! trial) and sorted into a bin, whatever the label. [`SettingScore::successes`] is the stricter
//! count, right label only, which the paper does not report.
//!
//! Every classification is made twice, from the right fingertip alone (the paper's setting) and
//! from both fingertips (late fusion), so one run scores both. The machine acts on one of them;
//! the other is scored as if it had been acted on, which is exact for the classification and
//! sorting decision (what happens after sorting does not feed back into the score).
//!
//! Each success rate comes with its 95 % Wilson interval, and the two settings are compared on
//! the attempts where they disagree (exact McNemar test, [`crate::stats`]): a run's attempts
//! diverge chaotically, so two runs' bare percentages differ by several points by chance alone.

use crate::stats::{Interval, PairedComparison, Proportion, REPORTED_CONFIDENCE, median_of_sorted};
use crate::{AttemptRecord, Outcome, Prediction, State};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's demonstration figures (§IV-B, Fig. 9).
pub mod paper {
    pub const ATTEMPTS: usize = 225;
    pub const SUCCESSFUL_GRASPS: usize = 198;
    pub const FAILED_GRASPS: usize = 12;
    pub const TWO_SCREWS_OR_PLANE: usize = 12;
    /// 198 / 225: attempts that extracted one object and classified it (right or wrong).
    pub const SUCCESS_RATE: f64 = 0.88;
    pub const CONFUSION: &str = "labels 1 and 7 taken for 5, and 3 and 8 taken for 6 (a grasp on the head only)";
}

/// The class a ground truth stands for: the object's label, 21 for two or more objects, 22 for
/// nothing between the fingertips.
pub fn truth_class(labels: &[u8]) -> u8 {
    match labels {
        [] => 22,
        [one] => *one,
        _ => 21,
    }
}

/// How one classification setting scores over a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingScore {
    /// `right only` or `both fingertips`.
    pub name: String,
    /// Attempts whose single held object was sorted into its own bin.
    pub successes: usize,
    pub success_rate: f64,
    /// The Wilson interval of `success_rate` over the run's attempts, at [`REPORTED_CONFIDENCE`].
    pub success_interval: Interval,
    /// Attempts that sorted a single held object into a bin, right or wrong: the paper's count of
    /// a successful attempt (module docs).
    pub extracted: usize,
    pub extracted_rate: f64,
    pub extracted_interval: Interval,
    /// Classified as two objects or a plane (21, 22) and released.
    pub rejected: usize,
    /// Sorted into the wrong bin, or sorted while holding two objects or none.
    pub misclassified: usize,
    /// Classified attempts whose single held object got its own label.
    pub correct_classifications: usize,
    pub classified: usize,
    /// `(truth class, predicted label) → count` over classified attempts. In JSON a list of
    /// `{truth, predicted, count}`, since JSON keys are strings.
    #[serde(serialize_with = "confusion_entries")]
    pub confusion: BTreeMap<(u8, u8), usize>,
}

/// One cell of a confusion matrix, as the JSON report lists it.
#[derive(Serialize)]
struct ConfusionEntry {
    truth: u8,
    predicted: u8,
    count: usize,
}

fn confusion_entries<S: serde::Serializer>(map: &BTreeMap<(u8, u8), usize>, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(map.iter().map(|(&(truth, predicted), &count)| ConfusionEntry { truth, predicted, count }))
}

/// Time per state over a run, wall-clock seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateTime {
    pub state: State,
    pub visits: usize,
    pub total_s: f64,
    pub mean_s: f64,
}

/// How the single objects of one label were held at the classification: the spread of their
/// pinch extents ([`AttemptRecord::pinch_extent_m`]), millimetres. A #10-24 screw pinched across
/// its head measures about 9.5 mm, one held along its axis its length.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeldExtent {
    pub label: u8,
    /// Classified attempts that held this object alone and recorded an extent.
    pub attempts: usize,
    pub min_mm: f64,
    pub median_mm: f64,
    pub max_mm: f64,
}

/// [`HeldExtent`] per label held alone, in label order.
fn held_extents(records: &[AttemptRecord]) -> Vec<HeldExtent> {
    let mut by_label: BTreeMap<u8, Vec<f64>> = BTreeMap::new();
    for r in records.iter().filter(|r| holds_one_object(r)) {
        if let Some(extent_m) = r.pinch_extent_m {
            by_label.entry(truth_of(r)).or_default().push(extent_m * 1e3);
        }
    }
    by_label
        .into_iter()
        .map(|(label, mut mm)| {
            mm.sort_by(f64::total_cmp);
            let median_mm = median_of_sorted(&mm).expect("a label is listed with its first extent");
            HeldExtent { label, attempts: mm.len(), min_mm: mm[0], median_mm, max_mm: mm[mm.len() - 1] }
        })
        .collect()
}

/// What the attempts that singulated ([`crate::singulation`]) came to, by their last
/// classification.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SingulationSummary {
    /// Attempts that loosened the hold and closed it again at least once.
    pub attempts: usize,
    /// Of those, the ones whose ground truth held one object at the end.
    pub one_object_after: usize,
    /// Sorted into some bin, and into the object's own bin (the setting the machine acted on).
    pub sorted: usize,
    pub succeeded: usize,
    /// Released after all: nothing held after closing again, or two objects named again.
    pub released: usize,
    pub lost_in_control: usize,
}

impl SingulationSummary {
    fn of(records: &[AttemptRecord], reject: &[u8]) -> Self {
        let mut s = Self::default();
        for r in records.iter().filter(|r| r.singulations > 0) {
            s.attempts += 1;
            s.one_object_after += usize::from(holds_one_object(r));
            s.sorted += usize::from(matches!(r.outcome, Outcome::Sorted { .. }));
            s.succeeded += usize::from(succeeded(r, reject, |r| r.prediction.as_ref()));
            s.released += usize::from(matches!(r.outcome, Outcome::Rejected { .. }));
            s.lost_in_control += usize::from(r.outcome == Outcome::LostInControl);
        }
        s
    }
}

/// What the attempts whose plane (22) the joints overruled ([`crate::overrule_plane`]) came
/// to, in the setting the machine acted on; each would have been released without the rule.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct PlaneOverrules {
    pub attempts: usize,
    /// Of those, the ones whose ground truth held one object.
    pub one_object_held: usize,
    /// Sorted into the object's own bin.
    pub succeeded: usize,
}

impl PlaneOverrules {
    fn of(records: &[AttemptRecord], reject: &[u8]) -> Self {
        let mut s = Self::default();
        for r in records.iter().filter(|r| r.prediction.as_ref().is_some_and(|p| p.overruled_plane().is_some())) {
            s.attempts += 1;
            s.one_object_held += usize::from(holds_one_object(r));
            s.succeeded += usize::from(succeeded(r, reject, |r| r.prediction.as_ref()));
        }
        s
    }
}

/// The summary of a run's records.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    pub attempts: usize,
    /// Attempts whose lift left something on the fingertips (perception's verdict).
    pub grasps_sensed: usize,
    pub failed_grasps: usize,
    pub lost_in_control: usize,
    /// Attempts in which the left fingertip led in-hand control for at least one step (the
    /// right one saw no contact).
    pub left_led_control: usize,
    pub safe_stops: usize,
    /// Grasps that held two or more objects (ground truth).
    pub multiple_objects_held: usize,
    pub right_only: SettingScore,
    pub both: SettingScore,
    /// Both fingertips (first) against the right one alone (second), attempt by attempt.
    pub both_against_right: PairedComparison,
    /// Which setting the machine acted on.
    pub acted_on_both: bool,
    pub state_times: Vec<StateTime>,
    /// How the single objects were held, per label.
    pub held_extents: Vec<HeldExtent>,
    pub singulation: SingulationSummary,
    pub plane_overrules: PlaneOverrules,
    pub wall_s: f64,
    pub mean_attempt_wall_s: f64,
}

/// The class an attempt's ground truth stands for ([`truth_class`]; nothing recorded: 22).
fn truth_of(record: &AttemptRecord) -> u8 {
    truth_class(record.ground_truth_labels.as_deref().unwrap_or(&[]))
}

/// Whether acting on `predicted` was a success: the single held object sorted into its own bin.
fn is_success(truth: u8, predicted: u8, reject: &[u8]) -> bool {
    truth == predicted && !reject.contains(&predicted)
}

/// Whether the simulator's ground truth has exactly one object between the fingertips.
fn holds_one_object(record: &AttemptRecord) -> bool {
    record.ground_truth_labels.as_ref().is_some_and(|l| l.len() == 1)
}

fn succeeded(record: &AttemptRecord, reject: &[u8], pick: fn(&AttemptRecord) -> Option<&Prediction>) -> bool {
    pick(record).is_some_and(|p| is_success(truth_of(record), p.label, reject))
}

fn score(
    name: &str,
    records: &[AttemptRecord],
    reject: &[u8],
    pick: fn(&AttemptRecord) -> Option<&Prediction>,
) -> SettingScore {
    let no_interval = Proportion::new(0, 0).wilson_interval(REPORTED_CONFIDENCE);
    let mut s = SettingScore {
        name: name.into(),
        successes: 0,
        success_rate: 0.0,
        success_interval: no_interval,
        extracted: 0,
        extracted_rate: 0.0,
        extracted_interval: no_interval,
        rejected: 0,
        misclassified: 0,
        correct_classifications: 0,
        classified: 0,
        confusion: BTreeMap::new(),
    };
    for record in records {
        let Some(prediction) = pick(record) else { continue };
        let truth = truth_of(record);
        s.classified += 1;
        *s.confusion.entry((truth, prediction.label)).or_default() += 1;
        s.correct_classifications += usize::from(truth == prediction.label);
        if reject.contains(&prediction.label) {
            s.rejected += 1;
            continue;
        }
        s.extracted += usize::from(holds_one_object(record));
        if is_success(truth, prediction.label, reject) {
            s.successes += 1;
        } else {
            s.misclassified += 1;
        }
    }
    let rate = |n: usize| {
        let p = Proportion::new(n, records.len());
        (p.rate(), p.wilson_interval(REPORTED_CONFIDENCE))
    };
    (s.success_rate, s.success_interval) = rate(s.successes);
    (s.extracted_rate, s.extracted_interval) = rate(s.extracted);
    s
}

fn state_times(records: &[AttemptRecord]) -> Vec<StateTime> {
    let mut times: Vec<StateTime> = Vec::new();
    for visit in records.iter().flat_map(|r| &r.states) {
        let entry = match times.iter_mut().position(|t| t.state == visit.state) {
            Some(i) => &mut times[i],
            None => {
                times.push(StateTime { state: visit.state, visits: 0, total_s: 0.0, mean_s: 0.0 });
                times.last_mut().expect("just pushed")
            }
        };
        entry.visits += 1;
        entry.total_s += visit.duration_s;
    }
    for t in &mut times {
        t.mean_s = t.total_s / t.visits.max(1) as f64;
    }
    times.sort_by_key(|t| t.state as u8);
    times
}

impl RunReport {
    /// Scores `records` (with simulator ground truth); `reject` are the labels the machine
    /// releases (21, 22).
    pub fn new(records: &[AttemptRecord], reject: &[u8], acted_on_both: bool) -> Self {
        let count = |f: fn(&Outcome) -> bool| records.iter().filter(|r| f(&r.outcome)).count();
        let state_times = state_times(records);
        let wall_s: f64 = records.iter().flat_map(|r| &r.states).map(|v| v.duration_s).sum();
        Self {
            attempts: records.len(),
            grasps_sensed: records.iter().filter(|r| r.grasp_sensed == Some(true)).count(),
            failed_grasps: count(|o| *o == Outcome::GraspFailed),
            lost_in_control: count(|o| *o == Outcome::LostInControl),
            left_led_control: records.iter().filter(|r| r.left_led_control_steps > 0).count(),
            safe_stops: count(Outcome::is_safe_stop),
            multiple_objects_held: records
                .iter()
                .filter(|r| r.ground_truth_labels.as_ref().is_some_and(|l| l.len() > 1))
                .count(),
            right_only: score("right fingertip only (paper)", records, reject, |r| r.prediction_right_only.as_ref()),
            both: score("both fingertips (late fusion)", records, reject, |r| r.prediction_both.as_ref()),
            both_against_right: PairedComparison::of(records.iter().map(|r| {
                (
                    succeeded(r, reject, |r| r.prediction_both.as_ref()),
                    succeeded(r, reject, |r| r.prediction_right_only.as_ref()),
                )
            })),
            acted_on_both,
            state_times,
            held_extents: held_extents(records),
            singulation: SingulationSummary::of(records, reject),
            plane_overrules: PlaneOverrules::of(records, reject),
            wall_s,
            mean_attempt_wall_s: wall_s / records.len().max(1) as f64,
        }
    }

    /// The classes that occur in either setting's confusion, sorted.
    pub fn confusion_labels(&self) -> Vec<u8> {
        let mut labels: Vec<u8> =
            [&self.right_only, &self.both].iter().flat_map(|s| s.confusion.keys().flat_map(|&(t, p)| [t, p])).collect();
        labels.sort_unstable();
        labels.dedup();
        labels
    }

    /// A setting's confusion as a square matrix over [`Self::confusion_labels`] (rows: truth).
    pub fn confusion_matrix(&self, setting: &SettingScore) -> (Vec<u8>, Vec<Vec<usize>>) {
        let labels = self.confusion_labels();
        let index = |l: u8| labels.iter().position(|&x| x == l).expect("label listed");
        let mut counts = vec![vec![0; labels.len()]; labels.len()];
        for (&(truth, predicted), &n) in &setting.confusion {
            counts[index(truth)][index(predicted)] += n;
        }
        (labels, counts)
    }
}

/// Files that go with the report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportFigures {
    /// Confusion PNGs (right only, both), relative to the report.
    pub confusion: Vec<PathBuf>,
    /// Sample tactile frames, relative to the report: (caption, path).
    pub frames: Vec<(String, PathBuf)>,
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

/// What the paired comparison of the two settings says, in a sentence.
pub fn comparison_sentence(c: &PairedComparison) -> String {
    let verdict = if c.p_value < 0.05 { "unlikely to be chance" } else { "within what chance gives" };
    let attempts = |n: usize| if n == 1 { "1 attempt".to_string() } else { format!("{n} attempts") };
    format!(
        "Both fingertips against the right one alone: {} succeeded with both only, {} with the right one only \
         (exact McNemar test p = {:.3}: {verdict}).",
        attempts(c.only_first),
        attempts(c.only_second),
        c.p_value
    )
}

/// The report as Markdown. `title_line` says what ran (seed, model, pile).
pub fn markdown(report: &RunReport, title_line: &str, figures: &ReportFigures) -> String {
    let mut md = String::new();
    let scaled = |n: usize| n as f64 * paper::ATTEMPTS as f64 / report.attempts.max(1) as f64;
    let _ = writeln!(md, "# pinch demo report\n\n{title_line}\n");
    let _ = writeln!(md, "## Summary\n");
    let _ = writeln!(md, "Success: the single held object was sorted into its own bin, over all attempts. The paper's");
    let _ = writeln!(md, "88 % counts every attempt that extracted one object and classified it, right or wrong");
    let _ = writeln!(md, "(198 of 225, §IV-B; its Fig. 9 confusion over those 198 holds misnamed screws): the");
    let _ = writeln!(
        md,
        "\"extracted and sorted\" rows. The machine acted on the {} setting.\n",
        if report.acted_on_both { "two-fingertip" } else { "right-fingertip" }
    );
    let _ = writeln!(md, "| | this run | per 225 attempts | paper (§IV-B) |\n|---|---:|---:|---:|");
    let _ = writeln!(md, "| attempts | {} | 225 | {} |", report.attempts, paper::ATTEMPTS);
    let _ = writeln!(
        md,
        "| grasps sensed | {} | {:.0} | {} |",
        report.grasps_sensed,
        scaled(report.grasps_sensed),
        paper::SUCCESSFUL_GRASPS
    );
    let _ = writeln!(
        md,
        "| failed grasps | {} | {:.0} | {} |",
        report.failed_grasps,
        scaled(report.failed_grasps),
        paper::FAILED_GRASPS
    );
    for s in [&report.right_only, &report.both] {
        let _ = writeln!(
            md,
            "| two objects or plane (21/22), {} | {} | {:.0} | {} |",
            s.name,
            s.rejected,
            scaled(s.rejected),
            paper::TWO_SCREWS_OR_PLANE
        );
        let _ =
            writeln!(md, "| misclassified, {} | {} | {:.0} | — |", s.name, s.misclassified, scaled(s.misclassified));
        let _ = writeln!(
            md,
            "| extracted and sorted (one object, any bin: the paper's count), {} | {} ({}) | {:.0} | {} ({}) |",
            s.name,
            pct(s.extracted_rate),
            s.extracted_interval,
            scaled(s.extracted),
            paper::SUCCESSFUL_GRASPS,
            pct(paper::SUCCESS_RATE)
        );
        let _ = writeln!(
            md,
            "| **success (sorted into its own bin), {}** | **{}** ({}) | **{:.0}** | ≤ {} |",
            s.name,
            pct(s.success_rate),
            s.success_interval,
            scaled(s.successes),
            paper::SUCCESSFUL_GRASPS
        );
    }
    let _ = writeln!(
        md,
        "| lost during in-hand control | {} | {:.0} | — |",
        report.lost_in_control,
        scaled(report.lost_in_control)
    );
    let _ = writeln!(
        md,
        "| in-hand control led by the left fingertip (right one saw nothing) | {} | {:.0} | — |",
        report.left_led_control,
        scaled(report.left_led_control)
    );
    let _ = writeln!(
        md,
        "| grasps holding two or more objects (truth) | {} | {:.0} | — |",
        report.multiple_objects_held,
        scaled(report.multiple_objects_held)
    );
    let _ = writeln!(md, "| safe stops | {} | | — |\n", report.safe_stops);
    let _ = writeln!(md, "{}\n", comparison_sentence(&report.both_against_right));
    let _ = writeln!(md, "The paper's confusion in its demonstration: {}.\n", paper::CONFUSION);
    let _ = writeln!(md, "## Confusion (rows: ground truth; 21 = two or more objects held, 22 = nothing held)\n");
    for (setting, png) in [&report.right_only, &report.both]
        .into_iter()
        .zip(figures.confusion.iter().map(Some).chain(std::iter::repeat(None)))
    {
        let _ = writeln!(
            md,
            "### {}\n\n{} of {} classifications correct.\n",
            setting.name, setting.correct_classifications, setting.classified
        );
        if let Some(png) = png {
            let _ = writeln!(md, "![{}]({})\n", setting.name, png.display());
        }
        let mistakes: Vec<String> = setting
            .confusion
            .iter()
            .filter(|((t, p), _)| t != p)
            .map(|((t, p), n)| format!("{t} → {p} ×{n}"))
            .collect();
        let _ = writeln!(md, "Mistakes: {}.\n", if mistakes.is_empty() { "none".into() } else { mistakes.join(", ") });
    }
    let _ =
        writeln!(md, "## Time per state (wall clock)\n\n| state | visits | total s | mean s |\n|---|---:|---:|---:|");
    for t in &report.state_times {
        let _ = writeln!(md, "| {:?} | {} | {:.1} | {:.3} |", t.state, t.visits, t.total_s, t.mean_s);
    }
    let _ = writeln!(md, "\nWhole run: {:.1} s, {:.2} s per attempt.\n", report.wall_s, report.mean_attempt_wall_s);
    held_extents_section(&mut md, &report.held_extents);
    singulation_section(&mut md, &report.singulation);
    plane_overrules_section(&mut md, &report.plane_overrules);
    if !figures.frames.is_empty() {
        let _ = writeln!(md, "## Sample tactile frames (at classification)\n");
        for (caption, path) in &figures.frames {
            let _ = writeln!(md, "![{caption}]({})\n", path.display());
        }
    }
    md
}

/// The report's table of [`HeldExtent`]s; nothing when no attempt recorded an extent.
fn held_extents_section(md: &mut String, extents: &[HeldExtent]) {
    if extents.is_empty() {
        return;
    }
    let _ = writeln!(md, "## How single objects were held (extent between the fingertips at classification)\n");
    let _ =
        writeln!(md, "The fingertip centres' distance less both gel radii plus both dents: an object's width along");
    let _ = writeln!(md, "the line through the fingertip centres (a #10-24 screw across its head: about 9.5 mm).\n");
    let _ = writeln!(md, "| label | attempts | min mm | median mm | max mm |\n|---:|---:|---:|---:|---:|");
    for e in extents {
        let _ =
            writeln!(md, "| {} | {} | {:.1} | {:.1} | {:.1} |", e.label, e.attempts, e.min_mm, e.median_mm, e.max_mm);
    }
    let _ = writeln!(md);
}

/// The report's paragraph on [`SingulationSummary`]; nothing when no attempt singulated.
fn singulation_section(md: &mut String, s: &SingulationSummary) {
    if s.attempts == 0 {
        return;
    }
    let _ = writeln!(md, "## Singulation (beyond the paper: two objects held)\n");
    let _ = writeln!(
        md,
        "{} attempts named two objects and loosened the hold to let all but one fall, then classified again: \
         {} held one object at the end (ground truth), {} were sorted ({} into their own bin), {} released \
         after all and {} lost in control. The tables above count each by its last classification.\n",
        s.attempts, s.one_object_after, s.sorted, s.succeeded, s.released, s.lost_in_control
    );
}

/// The report's paragraph on [`PlaneOverrules`]; nothing when no plane was overruled.
fn plane_overrules_section(md: &mut String, s: &PlaneOverrules) {
    if s.attempts == 0 {
        return;
    }
    let _ = writeln!(
        md,
        "## Planes overruled (beyond the paper: the joints hold the fingertips apart)
"
    );
    let _ = writeln!(
        md,
        "{} attempts scored a plane or nothing (22) highest while the fingertips were held apart, and were \
         sorted under their next class instead of released: {} held one object (ground truth), {} went into \
         its own bin.\n",
        s.attempts, s.one_object_held, s.succeeded
    );
}

/// Writes the confusion PNGs beside `report.md` in `dir`, and the report itself (atomically).
pub fn write_report(
    dir: &Path,
    report: &RunReport,
    title_line: &str,
    frames: Vec<(String, PathBuf)>,
) -> Result<PathBuf, String> {
    let mut figures = ReportFigures { confusion: Vec::new(), frames };
    for (setting, file) in [(&report.right_only, "confusion_right.png"), (&report.both, "confusion_both.png")] {
        let (labels, counts) = report.confusion_matrix(setting);
        if labels.is_empty() {
            continue;
        }
        pinch_viz::confusion::draw_confusion_png(&dir.join(file), &setting.name, &labels, &counts)
            .map_err(|e| format!("{}: {e}", dir.join(file).display()))?;
        figures.confusion.push(PathBuf::from(file));
    }
    let path = dir.join("report.md");
    pinch_core::fs::write_atomic(&path, markdown(report, title_line, &figures).as_bytes())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StateVisit;

    fn record(truth: &[u8], right: Option<u8>, both: Option<u8>, outcome: Outcome) -> AttemptRecord {
        let p = |l: Option<u8>| l.map(|label| Prediction::new(label, 0.9));
        AttemptRecord {
            attempt: 0,
            states: vec![StateVisit { state: State::Grasp, duration_s: 2.0, exit_reason: String::new() }],
            grasp_sensed: Some(outcome != Outcome::GraspFailed),
            ground_truth_labels: Some(truth.to_vec()),
            prediction: p(right),
            prediction_right_only: p(right),
            prediction_both: p(both),
            control_steps: None,
            left_led_control_steps: 0,
            pinch_extent_m: None,
            singulations: 0,
            outcome,
            frames: vec![],
            backend: Default::default(),
        }
    }

    #[test]
    fn singulated_attempts_are_summarised_by_their_last_classification() {
        let singulated = |truth: &[u8], label: Option<u8>, outcome: Outcome| AttemptRecord {
            singulations: 1,
            ..record(truth, label, label, outcome)
        };
        let records = vec![
            singulated(&[8], Some(8), Outcome::Sorted { label: 8 }),
            singulated(&[3], Some(8), Outcome::Sorted { label: 8 }),
            singulated(&[], Some(21), Outcome::Rejected { label: 21 }),
            singulated(&[6, 8], Some(21), Outcome::Rejected { label: 21 }),
            record(&[3, 6], Some(21), Some(21), Outcome::Rejected { label: 21 }),
        ];
        let report = RunReport::new(&records, &[21, 22], true);
        let expected = SingulationSummary {
            attempts: 4,
            one_object_after: 2,
            sorted: 2,
            succeeded: 1,
            released: 2,
            lost_in_control: 0,
        };
        assert_eq!(report.singulation, expected);
        let md = markdown(&report, "test", &ReportFigures::default());
        assert!(
            md.contains("4 attempts named two objects") && md.contains("2 were sorted (1 into their own bin)"),
            "{md}"
        );
        let none = RunReport::new(&records[4..], &[21, 22], true);
        assert!(!markdown(&none, "test", &ReportFigures::default()).contains("Singulation"));
    }

    #[test]
    fn overruled_planes_are_counted_by_what_they_came_to() {
        let scored = |truth: &[u8], label: u8, plane: f32| {
            let p = Prediction { label, confidence: 0.3, probabilities: [(label, 0.3), (22, plane)].into() };
            let outcome = if label == 22 { Outcome::Rejected { label } } else { Outcome::Sorted { label } };
            AttemptRecord {
                prediction: Some(p.clone()),
                prediction_both: Some(p),
                ..record(truth, None, None, outcome)
            }
        };
        let records = vec![
            scored(&[7], 7, 0.5),
            scored(&[7], 1, 0.6),
            scored(&[3, 8], 3, 0.4),
            scored(&[5], 5, 0.2),
            scored(&[], 22, 0.3),
        ];
        let report = RunReport::new(&records, &[21, 22], true);
        assert_eq!(report.plane_overrules, PlaneOverrules { attempts: 3, one_object_held: 2, succeeded: 1 });
        let md = markdown(&report, "test", &ReportFigures::default());
        assert!(md.contains("3 attempts scored a plane") && md.contains("1 went into its own bin"), "{md}");
        let none = RunReport::new(&records[3..], &[21, 22], true);
        assert!(!markdown(&none, "test", &ReportFigures::default()).contains("Planes overruled"));
    }

    #[test]
    fn the_extents_of_single_objects_are_summarised_per_label() {
        let held = |truth: &[u8], extent_mm: Option<f64>| AttemptRecord {
            pinch_extent_m: extent_mm.map(|mm| mm * 1e-3),
            ..record(truth, Some(truth[0]), Some(truth[0]), Outcome::Sorted { label: truth[0] })
        };
        let records = vec![
            held(&[3], Some(9.5)),
            held(&[3], Some(16.0)),
            held(&[3], Some(9.4)),
            held(&[8], Some(9.47)),
            held(&[8], Some(12.0)),
            held(&[8], None),
            held(&[3, 8], Some(19.0)),
        ];
        let report = RunReport::new(&records, &[21, 22], true);
        let summary: Vec<(u8, usize, f64, f64, f64)> =
            report.held_extents.iter().map(|e| (e.label, e.attempts, e.min_mm, e.median_mm, e.max_mm)).collect();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert_eq!(summary.len(), 2, "two objects held together are not a label's: {summary:?}");
        let (l3, l8) = (summary[0], summary[1]);
        assert!(l3.0 == 3 && l3.1 == 3 && close(l3.2, 9.4) && close(l3.3, 9.5) && close(l3.4, 16.0), "{l3:?}");
        assert!(l8.0 == 8 && l8.1 == 2 && close(l8.3, 0.5 * (9.47 + 12.0)), "the even count's median: {l8:?}");
        let md = markdown(&report, "test", &ReportFigures::default());
        assert!(md.contains("| 3 | 3 | 9.4 | 9.5 | 16.0 |"), "{md}");
    }

    #[test]
    fn success_counts_only_correctly_sorted_single_objects_over_all_attempts() {
        let records = vec![
            record(&[5], Some(5), Some(5), Outcome::Sorted { label: 5 }),
            record(&[7], Some(5), Some(7), Outcome::Sorted { label: 5 }),
            record(&[3, 6], Some(6), Some(21), Outcome::Sorted { label: 6 }),
            record(&[], None, None, Outcome::GraspFailed),
        ];
        let report = RunReport::new(&records, &[21, 22], false);
        assert_eq!(
            (report.right_only.successes, report.right_only.misclassified, report.right_only.rejected),
            (1, 2, 0)
        );
        assert_eq!((report.both.successes, report.both.misclassified, report.both.rejected), (2, 0, 1));
        assert_eq!(report.right_only.success_rate, 0.25);
        assert_eq!((report.right_only.extracted, report.both.extracted), (2, 2), "one object sorted, right or wrong");
        assert_eq!(report.right_only.extracted_rate, 0.5);
        assert_eq!((report.failed_grasps, report.multiple_objects_held), (1, 1));
        assert_eq!(report.both.confusion[&(21, 21)], 1, "two held objects are class 21");
        assert_eq!(report.state_times[0].total_s, 8.0);
        let (labels, counts) = report.confusion_matrix(&report.right_only);
        assert_eq!(labels, vec![5, 6, 7, 21]);
        assert_eq!(counts[2][0], 1, "7 taken for 5");
        let md = markdown(&report, "test", &ReportFigures::default());
        assert!(
            md.contains(
                "| **success (sorted into its own bin), right fingertip only (paper)** | **25.0 %** (95 % interval 4.6–69.9 %)"
            ),
            "{md}"
        );
        assert!(
            md.contains(
                "| extracted and sorted (one object, any bin: the paper's count), right fingertip only (paper) | 50.0 %"
            ),
            "{md}"
        );
        assert_eq!((report.both_against_right.only_first, report.both_against_right.only_second), (1, 0));
        assert!(md.contains("1 attempt succeeded with both only, 0 attempts with the right one only"), "{md}");
        assert!(md.contains("7 → 5 ×1"), "{md}");
        assert!(report.held_extents.is_empty() && !md.contains("How single objects were held"), "no extent recorded");
        let json = serde_json::to_value(&report).expect("the report serialises to JSON");
        let entry = serde_json::json!({"truth": 7, "predicted": 5, "count": 1});
        assert!(json["right_only"]["confusion"].as_array().unwrap().contains(&entry), "{json}");
    }
}
