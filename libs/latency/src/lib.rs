//! Latency histograms (HdrHistogram, 3 significant digits, ns resolution up to 1 hour) and the
//! percentile summary every report in PixelNav prints.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

const MAX_TRACKABLE_NS: u64 = 3_600_000_000_000;

/// Collects nanosecond samples.
#[derive(Clone)]
pub struct LatencyRecorder {
    hist: Histogram<u64>,
}

impl Default for LatencyRecorder {
    fn default() -> Self {
        LatencyRecorder::new()
    }
}

impl LatencyRecorder {
    pub fn new() -> LatencyRecorder {
        LatencyRecorder {
            hist: Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, 3)
                .expect("valid histogram bounds"),
        }
    }

    /// Records one sample; values beyond an hour are clamped, zero counts as 1 ns.
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns.max(1));
    }

    pub fn len(&self) -> u64 {
        self.hist.len()
    }

    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    pub fn merge(&mut self, other: &LatencyRecorder) {
        self.hist
            .add(&other.hist)
            .expect("histograms with the same bounds merge");
    }

    /// Percentile in ns, `q` in 0..=100.
    pub fn percentile_ns(&self, q: f64) -> u64 {
        self.hist.value_at_percentile(q)
    }

    pub fn summary(&self) -> LatencySummary {
        let us = |ns: u64| ns as f64 / 1000.0;
        LatencySummary {
            count: self.hist.len(),
            p50_us: us(self.hist.value_at_quantile(0.5)),
            p90_us: us(self.hist.value_at_quantile(0.9)),
            p99_us: us(self.hist.value_at_quantile(0.99)),
            p999_us: us(self.hist.value_at_quantile(0.999)),
            max_us: us(self.hist.max()),
            mean_us: self.hist.mean() / 1000.0,
        }
    }

    /// (value in ns, cumulative fraction) at `points` evenly spaced quantiles, for plots.
    pub fn cdf(&self, points: usize) -> Vec<(u64, f64)> {
        (0..=points)
            .map(|i| {
                let q = i as f64 / points as f64;
                (self.hist.value_at_quantile(q), q)
            })
            .collect()
    }
}

/// Percentiles of one latency distribution, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

impl LatencySummary {
    /// One table row: `count p50 p90 p99 p99.9 max`, in the unit that reads best.
    pub fn row(&self) -> String {
        format!(
            "{:>7} {:>10} {:>10} {:>10} {:>10} {:>10}",
            self.count,
            fmt_us(self.p50_us),
            fmt_us(self.p90_us),
            fmt_us(self.p99_us),
            fmt_us(self.p999_us),
            fmt_us(self.max_us)
        )
    }

    pub fn header() -> String {
        format!(
            "{:>7} {:>10} {:>10} {:>10} {:>10} {:>10}",
            "n", "p50", "p90", "p99", "p99.9", "max"
        )
    }
}

/// Formats microseconds as us below 10 ms, as ms above.
pub fn fmt_us(us: f64) -> String {
    if us < 10_000.0 {
        format!("{us:.1}us")
    } else {
        format!("{:.2}ms", us / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut r = LatencyRecorder::new();
        for v in 1..=1000u64 {
            r.record_ns(v * 1000);
        }
        let s = r.summary();
        assert_eq!(s.count, 1000);
        assert!((s.p50_us - 500.0).abs() <= 1.0, "{s:?}");
        assert!((s.p99_us - 990.0).abs() <= 1.0, "{s:?}");
        assert!((s.max_us - 1000.0).abs() <= 1.0, "{s:?}");
    }
}
