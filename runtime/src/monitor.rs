//! The deadline monitor: an HdrHistogram (ns) per path, a miss counted the moment it happens,
//! and output in HdrHistogram's percentile-distribution format (`.hgrm`).

use hdrhistogram::Histogram;
use std::fmt::Write as _;

/// Values above this (60 s) are clamped into the top bucket.
const HIGHEST_NS: u64 = 60_000_000_000;

/// The histograms' precision: significant decimal digits of every recorded value.
pub const SIGNIFICANT_DIGITS: u8 = 3;

/// The loop's timed paths, as their histograms and the reports name them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PathId {
    /// Plant: joint state k published → torque k received (the torque deadline).
    TorqueRoundTrip,
    /// The same during the warm-up, kept apart from the budget.
    WarmupTorqueRoundTrip,
    /// Plant: how late it woke for its tick (an overrun past one period).
    PlantWakeupLateness,
    PlantStep,
    /// Observer: frame captured → estimate published (the vision deadline).
    VisionCaptureToEstimate,
    /// Observer: joint state published → received.
    ObserverInputAge,
    ObserverStep,
    /// Controller: joint state published → torque published.
    StateToTorquePublished,
    /// Controller: how long it waited for the estimate of the tick.
    ControllerEstimateWait,
    ControllerStep,
}

impl PathId {
    pub const ALL: [PathId; 10] = [
        PathId::TorqueRoundTrip,
        PathId::WarmupTorqueRoundTrip,
        PathId::PlantWakeupLateness,
        PathId::PlantStep,
        PathId::VisionCaptureToEstimate,
        PathId::ObserverInputAge,
        PathId::ObserverStep,
        PathId::StateToTorquePublished,
        PathId::ControllerEstimateWait,
        PathId::ControllerStep,
    ];

    /// Its name in `<node>.json`, `report.json` and the `.hgrm` file names.
    pub fn name(self) -> &'static str {
        match self {
            PathId::TorqueRoundTrip => "torque_round_trip",
            PathId::WarmupTorqueRoundTrip => "warmup_torque_round_trip",
            PathId::PlantWakeupLateness => "plant_wakeup_lateness",
            PathId::PlantStep => "plant_step",
            PathId::VisionCaptureToEstimate => "vision_capture_to_estimate",
            PathId::ObserverInputAge => "observer_input_age",
            PathId::ObserverStep => "observer_step",
            PathId::StateToTorquePublished => "state_to_torque_published",
            PathId::ControllerEstimateWait => "controller_estimate_wait",
            PathId::ControllerStep => "controller_step",
        }
    }

    pub fn from_name(name: &str) -> Option<PathId> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// One timed path: its histogram, its deadline and its misses.
#[derive(Clone, Debug)]
pub struct Path {
    pub name: String,
    /// None: measured, not enforced (compute times, wake-up lateness).
    pub deadline_ns: Option<u64>,
    hist: Histogram<u64>,
    pub misses: u64,
    /// Samples that could not be measured at all (the input never came) count as misses too.
    pub lost: u64,
}

impl Path {
    /// Allocates the histogram once (1 ns to 60 s, 3 significant digits); `record` never
    /// allocates.
    pub fn new(id: PathId, deadline_ns: Option<u64>) -> Self {
        Self::named(id.name(), deadline_ns)
    }

    /// A path outside the loop's own (benchmarks, tests).
    pub fn named(name: &str, deadline_ns: Option<u64>) -> Self {
        let mut hist = Histogram::new_with_bounds(1, HIGHEST_NS, SIGNIFICANT_DIGITS)
            .expect("constant, valid bounds");
        hist.auto(false);
        Self {
            name: name.to_string(),
            deadline_ns,
            hist,
            misses: 0,
            lost: 0,
        }
    }

    /// Records one value; returns true when it missed the deadline.
    #[inline]
    pub fn record(&mut self, ns: u64) -> bool {
        self.hist.saturating_record(ns.clamp(1, HIGHEST_NS));
        let miss = self.deadline_ns.is_some_and(|d| ns > d);
        if miss {
            self.misses += 1;
        }
        miss
    }

    /// A sample that never arrived: a miss without a value.
    #[inline]
    pub fn record_lost(&mut self) {
        self.lost += 1;
        self.misses += 1;
    }

    pub fn samples(&self) -> u64 {
        self.hist.len()
    }

    pub fn quantile(&self, q: f64) -> u64 {
        if self.hist.is_empty() {
            0
        } else {
            self.hist.value_at_quantile(q)
        }
    }

    /// The mean of the values (0 before any).
    pub fn mean_ns(&self) -> f64 {
        if self.hist.is_empty() {
            0.0
        } else {
            self.hist.mean()
        }
    }

    pub fn max(&self) -> u64 {
        if self.hist.is_empty() {
            0
        } else {
            self.hist.max()
        }
    }

    pub fn histogram(&self) -> &Histogram<u64> {
        &self.hist
    }

    /// The percentile distribution in microseconds, as HdrHistogram's
    /// `outputPercentileDistribution` writes it (5 ticks per half distance).
    pub fn hgrm(&self) -> String {
        hgrm(&self.hist, 1000.0)
    }
}

/// HdrHistogram's percentile-distribution text for `h`, values divided by `scale`.
pub fn hgrm(h: &Histogram<u64>, scale: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if !h.is_empty() {
        let mut total = 0u64;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = h.highest_equivalent(v.value_iterated_to()) as f64 / scale;
            if q < 1.0 {
                let _ = writeln!(
                    s,
                    "{value:12.3} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(s, "{value:12.3} {q:2.12} {total:10}");
            }
        }
    }
    let (mean, sd, max) = if h.is_empty() {
        (0.0, 0.0, 0.0)
    } else {
        (h.mean() / scale, h.stdev() / scale, h.max() as f64 / scale)
    };
    let _ = writeln!(s, "#[Mean    = {mean:12.3}, StdDeviation   = {sd:12.3}]");
    let _ = writeln!(
        s,
        "#[Max     = {max:12.3}, Total count    = {:12}]",
        h.len()
    );
    let _ = writeln!(
        s,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        h.distinct_values()
    );
    s
}

/// Every distinct recorded value with its count, as CSV (`value_ns,count`): the histogram
/// without loss, so that runs can be merged (the `.hgrm` percentile text cannot be).
pub fn counts_csv(h: &Histogram<u64>) -> String {
    let mut s = String::from("value_ns,count\n");
    for v in h.iter_recorded() {
        let _ = writeln!(s, "{},{}", v.value_iterated_to(), v.count_at_value());
    }
    s
}

/// A line of a counts text that is not `value_ns,count` (its first 80 characters).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadCountsLine {
    pub line: usize,
    pub text: String,
}

impl std::fmt::Display for BadCountsLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {}: `{}` is not value_ns,count",
            self.line, self.text
        )
    }
}

impl std::error::Error for BadCountsLine {}

/// Adds the counts of a [`counts_csv`] text to `h`; an unreadable line is an error naming it.
pub fn add_counts_csv(h: &mut Histogram<u64>, text: &str) -> Result<(), BadCountsLine> {
    for (i, line) in text.lines().enumerate().skip(1) {
        let parsed = line.split_once(',').and_then(|(v, c)| {
            Some((v.trim().parse::<u64>().ok()?, c.trim().parse::<u64>().ok()?))
        });
        let Some((v, c)) = parsed else {
            return Err(BadCountsLine {
                line: i + 1,
                text: line.chars().take(80).collect(),
            });
        };
        h.saturating_record_n(v, c);
    }
    Ok(())
}

/// Reads back the (value, percentile, total count) rows of an `.hgrm` text.
pub fn parse_hgrm(text: &str) -> Vec<(f64, f64, u64)> {
    text.lines()
        .filter(|l| {
            !l.trim().is_empty() && !l.starts_with('#') && !l.trim_start().starts_with("Value")
        })
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let v = it.next()?.parse().ok()?;
            let p = it.next()?.parse().ok()?;
            let c = it.next()?.parse().ok()?;
            Some((v, p, c))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_names_are_distinct_and_read_back() {
        let names: std::collections::HashSet<_> = PathId::ALL.map(PathId::name).into();
        assert_eq!(names.len(), PathId::ALL.len());
        for p in PathId::ALL {
            assert_eq!(PathId::from_name(p.name()), Some(p));
        }
        assert_eq!(PathId::from_name("torque"), None);
    }

    #[test]
    fn misses_are_counted_as_they_happen() {
        let mut p = Path::named("rt", Some(1000));
        assert!(!p.record(999));
        assert!(!p.record(1000));
        assert!(p.record(1001));
        p.record_lost();
        assert_eq!(p.misses, 2);
        assert_eq!(p.samples(), 3);
    }

    #[test]
    fn percentiles_of_a_known_distribution() {
        // 1..=10000 ns uniformly: p50 ≈ 5000, p99 ≈ 9900, max 10000, within 0.1 %.
        let mut p = Path::named("u", None);
        for v in 1..=10_000 {
            p.record(v);
        }
        let near = |a: u64, b: u64| (a as f64 - b as f64).abs() <= 0.001 * b as f64 + 1.0;
        assert!(near(p.quantile(0.5), 5000), "{}", p.quantile(0.5));
        assert!(near(p.quantile(0.99), 9900), "{}", p.quantile(0.99));
        assert!(near(p.max(), 10_000));
    }

    #[test]
    fn counts_read_back_into_the_same_histogram() {
        let mut p = Path::named("c", None);
        for v in [1, 5, 5, 700, 123_456, 9_999_999] {
            p.record(v);
        }
        let mut back = Histogram::new_from(p.histogram());
        add_counts_csv(&mut back, &counts_csv(p.histogram())).unwrap();
        assert_eq!(&back, p.histogram());
        assert!(
            add_counts_csv(&mut back, "value_ns,count\n12;3\n")
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
    }

    #[test]
    fn hgrm_reads_back_with_monotone_rows_ending_at_the_total() {
        let mut p = Path::named("u", None);
        for v in [1000u64, 2000, 2000, 3000, 50_000] {
            p.record(v);
        }
        let text = p.hgrm();
        assert!(text.contains("#[Max     ="));
        let rows = parse_hgrm(&text);
        assert!(rows.len() > 3);
        for w in rows.windows(2) {
            assert!(w[1].0 >= w[0].0 && w[1].1 >= w[0].1 && w[1].2 >= w[0].2);
        }
        let last = rows.last().unwrap();
        assert_eq!(last.2, 5);
        assert!((last.1 - 1.0).abs() < 1e-12);
        // 50 µs, the maximum, within the histogram's 3 significant digits.
        assert!((last.0 - 50.0).abs() < 0.05, "{}", last.0);
        assert!((rows[0].0 - 1.0).abs() < 0.001);
    }
}
