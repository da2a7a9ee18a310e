//! How sure a run's rates are: the binomial uncertainty of a success rate, and the paired test
//! of two classification settings scored on the same attempts.
//!
//! A demo run's attempts are chaotic (a 0.1 % change of the in-hand loop's period changes which
//! objects are grasped after the first few attempts), so each attempt is close to an independent
//! trial, and a rate of 100 attempts carries several points of uncertainty either way. The report
//! states it rather than leaving the reader to compare bare percentages.
//!
//! - **Wilson score interval** (Wilson 1927), the interval Brown, Cai and DasGupta (*Statistical
//!   Science* 16, 2001) recommend for a binomial proportion at any n: unlike the textbook
//!   p̂ ± z·√(p̂(1 − p̂)/n) it never leaves [0, 1] and keeps its coverage near 0 and 1 successes.
//! - **Exact McNemar test** (McNemar 1947): the two settings (right fingertip alone, both
//!   fingertips) score the same attempts, so only the attempts on which they disagree tell them
//!   apart. Under "no difference" each such attempt favours either setting with probability ½,
//!   and the two-sided p-value is the binomial tail of the smaller count, doubled.
//!
//! The normal quantile and the binomial distribution come from `statrs`; the two formulas above
//! are the whole of what is written here.

use serde::Serialize;
use statrs::distribution::{Binomial, ContinuousCDF, DiscreteCDF, Normal};

/// The confidence of the intervals pinch's reports give (the demo report and summary, `pinch sim
/// grasp`).
pub const REPORTED_CONFIDENCE: f64 = 0.95;

/// `successes` out of `trials`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Proportion {
    pub successes: usize,
    pub trials: usize,
}

/// A two-sided confidence interval of a proportion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub low: f64,
    pub high: f64,
    /// The confidence level, e.g. 0.95.
    pub confidence: f64,
}

/// As the reports write it: `95 % interval 21.0–38.5 %`.
impl std::fmt::Display for Interval {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pct = |x: f64| 100.0 * x;
        write!(f, "{:.0} % interval {:.1}–{:.1} %", pct(self.confidence), pct(self.low), pct(self.high))
    }
}

impl Proportion {
    pub fn new(successes: usize, trials: usize) -> Self {
        Self { successes, trials }
    }

    /// successes / trials; 0 without trials.
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.trials.max(1) as f64
    }

    /// The Wilson score interval at `confidence`; the whole of [0, 1] without trials or for a
    /// confidence outside (0, 1), where no narrower interval is meant.
    pub fn wilson_interval(&self, confidence: f64) -> Interval {
        let whole = Interval { low: 0.0, high: 1.0, confidence };
        if self.trials == 0 || !(confidence > 0.0 && confidence < 1.0) {
            return whole;
        }
        let z = Normal::standard().inverse_cdf(0.5 + 0.5 * confidence);
        let (n, p) = (self.trials as f64, self.rate());
        let z2n = z * z / n;
        let centre = (p + 0.5 * z2n) / (1.0 + z2n);
        let half = z * (p * (1.0 - p) / n + 0.25 * z2n / n).sqrt() / (1.0 + z2n);
        Interval { low: (centre - half).max(0.0), high: (centre + half).min(1.0), confidence }
    }
}

/// Two settings scored on the same attempts: how many only the first got right, how many only
/// the second, and the exact McNemar p-value of that split.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairedComparison {
    pub only_first: usize,
    pub only_second: usize,
    /// Two-sided; 1 when the settings never disagree.
    pub p_value: f64,
}

impl PairedComparison {
    /// Compares per-attempt outcomes (`(first succeeded, second succeeded)` per attempt).
    pub fn of(outcomes: impl IntoIterator<Item = (bool, bool)>) -> Self {
        let (mut only_first, mut only_second) = (0, 0);
        for (a, b) in outcomes {
            only_first += usize::from(a && !b);
            only_second += usize::from(b && !a);
        }
        Self { only_first, only_second, p_value: mcnemar_exact_p(only_first, only_second) }
    }
}

/// The exact two-sided McNemar p-value of `b` and `c` discordant attempts: 2·P(X ≤ min(b, c))
/// for X ~ Binomial(b + c, ½), at most 1.
pub fn mcnemar_exact_p(b: usize, c: usize) -> f64 {
    let n = (b + c) as u64;
    if n == 0 {
        return 1.0;
    }
    let tail = Binomial::new(0.5, n).expect("p = 0.5 is a probability").cdf(b.min(c) as u64);
    (2.0 * tail).min(1.0)
}

/// The median of values sorted in ascending order: the middle one, or the mean of the two middle
/// ones; None for no values. (`pinch sim grasp`'s and `pinch bench`'s medians, and the demo
/// report's extents.)
pub fn median_of_sorted(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median_of_sorted(&[]), None);
        assert_eq!(median_of_sorted(&[4.0]), Some(4.0));
        assert_eq!(median_of_sorted(&[1.0, 3.0]), Some(2.0));
        assert_eq!(median_of_sorted(&[1.0, 2.0, 9.0]), Some(2.0));
        assert_eq!(median_of_sorted(&[1.0, 2.0, 4.0, 9.0]), Some(3.0));
    }

    #[test]
    fn wilson_interval_matches_the_closed_form_at_known_points() {
        // 10 of 100 at 95 %, as scipy's `binomtest(10, 100).proportion_ci(0.95, "wilson")` gives it
        // (tests/stats_scipy.rs compares a grid of cases with scipy itself).
        let i = Proportion::new(10, 100).wilson_interval(0.95);
        assert!((i.low - 0.055_229_137).abs() < 1e-8 && (i.high - 0.174_365_662).abs() < 1e-8, "{i:?}");
        // No success and all successes stay inside [0, 1], with a bound at the end.
        let none = Proportion::new(0, 20).wilson_interval(0.95);
        assert_eq!(none.low, 0.0);
        assert!(none.high > 0.1 && none.high < 0.2, "{none:?}");
        let all = Proportion::new(20, 20).wilson_interval(0.95);
        assert!((all.high - 1.0).abs() < 1e-12 && all.low > 0.8, "{all:?}");
    }

    #[test]
    fn wilson_interval_narrows_with_trials_and_widens_with_confidence() {
        let small = Proportion::new(3, 10).wilson_interval(0.95);
        let large = Proportion::new(300, 1000).wilson_interval(0.95);
        assert!(large.high - large.low < small.high - small.low);
        let wider = Proportion::new(3, 10).wilson_interval(0.99);
        assert!(wider.low < small.low && wider.high > small.high);
        assert_eq!(Proportion::new(0, 0).wilson_interval(0.95), Interval { low: 0.0, high: 1.0, confidence: 0.95 });
    }

    #[test]
    fn mcnemar_p_is_the_doubled_binomial_tail() {
        assert_eq!(mcnemar_exact_p(0, 0), 1.0);
        assert_eq!(mcnemar_exact_p(4, 4), 1.0);
        // 0 against 6: 2 · 0.5⁶.
        assert!((mcnemar_exact_p(0, 6) - 2.0 / 64.0).abs() < 1e-12);
        // 1 against 9: 2 · (1 + 10) / 2¹⁰, either way round.
        assert!((mcnemar_exact_p(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact_p(9, 1), mcnemar_exact_p(1, 9));
    }

    #[test]
    fn paired_comparison_counts_only_the_disagreements() {
        let c = PairedComparison::of([(true, true), (true, false), (false, true), (false, true), (false, false)]);
        assert_eq!((c.only_first, c.only_second), (1, 2));
        assert_eq!(c.p_value, 1.0);
    }
}
