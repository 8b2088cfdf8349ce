//! Latency histograms the way rig engineers read them (cyclictest's `--histogram`): 1 us bins
//! up to a cap, everything above the cap counted as overflow, the maximum kept exactly, so
//! memory stays flat however long a run is.

use std::time::Duration;

use serde::{Serialize, Serializer};

/// Width of a bin [us].
pub const BIN_US: u32 = 1;
/// Latencies at or above this are counted as overflow (their maximum is still exact) [us].
pub const CAP_US: u32 = 20_000;

/// A histogram of latencies in 1 us bins up to [`CAP_US`].
#[derive(Clone, PartialEq)]
pub struct LatencyHistogram {
    bins: Vec<u64>,
    count: u64,
    overflow: u64,
    max_us: u32,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            bins: vec![0; (CAP_US / BIN_US) as usize],
            count: 0,
            overflow: 0,
            max_us: 0,
        }
    }
}

impl std::fmt::Debug for LatencyHistogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatencyHistogram")
            .field("count", &self.count)
            .field("overflow", &self.overflow)
            .field("p50_us", &self.percentile_us(50.0))
            .field("p99_us", &self.percentile_us(99.0))
            .field("max_us", &self.max_us)
            .finish()
    }
}

impl LatencyHistogram {
    /// Records one latency (whole microseconds, rounded down, as cyclictest does).
    pub fn record(&mut self, latency: Duration) {
        let us = u32::try_from(latency.as_micros()).unwrap_or(u32::MAX);
        match self.bins.get_mut((us / BIN_US) as usize) {
            Some(bin) => *bin += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Latencies recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Latencies at or above [`CAP_US`].
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// Latencies at or above `threshold_us` (exact below the cap; every overflow counts).
    pub fn count_at_or_above_us(&self, threshold_us: u32) -> u64 {
        let from = (threshold_us / BIN_US) as usize;
        self.bins.iter().skip(from).sum::<u64>() + self.overflow
    }

    /// The p-th percentile [us] (0 < p <= 100): the smallest bin value with at least p % of the
    /// latencies at or below it; the 100th is the exact maximum; `None` if empty.
    pub fn percentile_us(&self, p: f64) -> Option<u32> {
        if self.count == 0 {
            return None;
        }
        if p >= 100.0 {
            return Some(self.max_us);
        }
        // The epsilon keeps 99.9 % of 1000 at rank 999 despite rounding in p / 100.
        let rank = ((p / 100.0) * self.count as f64 - 1e-9).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return Some((i as u32 * BIN_US).min(self.max_us));
            }
        }
        Some(self.max_us)
    }

    /// The non-empty bins as (lower edge [us], count), in order.
    pub fn nonempty_bins(&self) -> impl Iterator<Item = (u32, u64)> + '_ {
        self.bins
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(i, n)| (i as u32 * BIN_US, *n))
    }

    /// The summary and non-empty bins, as written to metrics.json.
    pub fn summary(&self) -> HistogramSummary {
        HistogramSummary {
            bin_us: BIN_US,
            cap_us: CAP_US,
            count: self.count,
            overflow: self.overflow,
            p50_us: self.percentile_us(50.0),
            p99_us: self.percentile_us(99.0),
            p99_9_us: self.percentile_us(99.9),
            max_us: self.percentile_us(100.0),
            bins: self.nonempty_bins().collect(),
        }
    }
}

impl Serialize for LatencyHistogram {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.summary().serialize(serializer)
    }
}

/// A histogram as metrics.json holds it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HistogramSummary {
    /// Bin width [us].
    pub bin_us: u32,
    /// Values at or above this are overflow [us].
    pub cap_us: u32,
    /// Values recorded.
    pub count: u64,
    /// Values at or above the cap.
    pub overflow: u64,
    /// Median [us].
    pub p50_us: Option<u32>,
    /// 99th percentile [us].
    pub p99_us: Option<u32>,
    /// 99.9th percentile [us].
    pub p99_9_us: Option<u32>,
    /// Maximum, exact [us].
    pub max_us: Option<u32>,
    /// Non-empty bins: (lower edge [us], count).
    pub bins: Vec<(u32, u64)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of(values_us: &[u64]) -> LatencyHistogram {
        let mut h = LatencyHistogram::default();
        for &v in values_us {
            h.record(Duration::from_micros(v));
        }
        h
    }

    #[test]
    fn percentiles_are_exact_at_one_microsecond() {
        let h = of(&(1..=1000).collect::<Vec<_>>());
        assert_eq!(h.percentile_us(50.0), Some(500));
        assert_eq!(h.percentile_us(99.0), Some(990));
        assert_eq!(h.percentile_us(99.9), Some(999));
        assert_eq!(h.percentile_us(100.0), Some(1000));
        assert_eq!(h.count_at_or_above_us(800), 201);
    }

    #[test]
    fn overflow_is_counted_and_the_maximum_stays_exact() {
        let h = of(&[5, 25_000, 1_000_000]);
        assert_eq!(h.overflow(), 2);
        assert_eq!(h.count(), 3);
        assert_eq!(h.percentile_us(100.0), Some(1_000_000));
        assert_eq!(h.count_at_or_above_us(CAP_US), 2);
        let summary = h.summary();
        assert_eq!(summary.bins, vec![(5, 1)]);
        assert_eq!(summary.p50_us, Some(1_000_000));
    }

    #[test]
    fn empty_has_no_percentiles() {
        let h = LatencyHistogram::default();
        assert_eq!(h.percentile_us(50.0), None);
        assert_eq!(h.summary().max_us, None);
    }
}
