//! The latency histograms of a closed-loop run as a PNG beside its other outputs.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::config::DamperKind;
use crate::coupling::bus::latency::{LatencyHistogram, CAP_US};
use crate::model::road::Scenario;
use crate::output::plot::{draw_histograms, HistogramPanel};
use crate::studies::closed_loop::BusFigures;

use super::StudyError;
use crate::warning::warn;

/// Where a histogram's x axis ends: past its p99.9 bin (and past the marker, if there is
/// one), at most at the histogram's cap, and how many values lie at or beyond it (not drawn);
/// `None` when nothing does.
fn clip(histogram: &LatencyHistogram, marker_us: Option<u32>) -> Option<(u32, u64)> {
    let p99_9 = histogram.percentile_us(99.9)?;
    let clip_at = (p99_9.saturating_add(1))
        .max(marker_us.map_or(0, |m| m.saturating_add(1)))
        .min(CAP_US);
    let beyond = histogram.count_at_or_above_us(clip_at);
    (beyond > 0).then_some((clip_at, beyond))
}

/// What a title says of the values [`clip`] left out.
fn clipped_words(clipped: Option<(u32, u64)>, histogram: &LatencyHistogram) -> String {
    match clipped {
        Some((clip_at, beyond)) => format!(
            "; {beyond} at or past {clip_at} us (max {} us) not drawn",
            histogram.percentile_us(100.0).unwrap_or(0)
        ),
        None => String::new(),
    }
}

/// Draws `latency-<scenario>-<damper>.png` in `dir`: Motion-to-Force latency and, in real
/// time, the host's wake-up lateness, both in 1 us bins on a log count axis, each x axis
/// ending past its p99.9 (the outliers beyond it counted in the title). A missing font is
/// reported as a warning, as for the other plots.
pub fn write_latency_histograms(
    out: &mut impl Write,
    dir: &Path,
    scenario: Scenario,
    kind: DamperKind,
    bus: &BusFigures,
) -> Result<(), StudyError> {
    let late = bus
        .late_threshold_us
        .map(|us| (us, format!("late after {us} us (0.8 T)")));
    let latency = &bus.stats.latency;
    let latency_clip = clip(latency, bus.late_threshold_us);
    let mut panels = vec![HistogramPanel {
        title: format!(
            "{} on {} over {} ({}): Motion-to-Force latency, {} frames{}",
            kind.name(),
            scenario.name(),
            bus.interface,
            bus.mode,
            latency.count(),
            clipped_words(latency_clip, latency)
        ),
        x_label: "latency [us]".into(),
        bins: latency.nonempty_bins().collect(),
        counted: "Force frames / 1 us bin".into(),
        marker: late.clone(),
        clip_at: latency_clip.map(|(at, _)| at),
    }];
    let wakeup = &bus.stats.wakeup_lateness;
    if wakeup.count() > 0 {
        let wakeup_clip = clip(wakeup, None);
        panels.push(HistogramPanel {
            title: format!(
                "host wake-up lateness, {} exchanges{}",
                wakeup.count(),
                clipped_words(wakeup_clip, wakeup)
            ),
            x_label: "lateness [us]".into(),
            bins: wakeup.nonempty_bins().collect(),
            counted: "exchanges / 1 us bin".into(),
            marker: None,
            clip_at: wakeup_clip.map(|(at, _)| at),
        });
    }
    let png: PathBuf = dir.join(format!("latency-{}-{}.png", scenario.name(), kind.name()));
    match draw_histograms(&png, &panels) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no latency plot: {err}")),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn one_outlier_is_left_out_of_the_axis_and_counted() {
        let mut h = LatencyHistogram::default();
        for _ in 0..2000 {
            h.record(Duration::from_micros(80));
        }
        h.record(Duration::from_micros(4085));
        let (clip_at, beyond) = clip(&h, Some(800)).unwrap();
        assert_eq!((clip_at, beyond), (801, 1));
        let words = clipped_words(Some((clip_at, beyond)), &h);
        assert!(
            words.contains("1 at or past 801 us (max 4085 us)"),
            "{words}"
        );
        assert_eq!(clip(&h, Some(5000)), None, "nothing beyond the marker");
    }

    #[test]
    fn values_over_the_cap_are_counted_past_it() {
        let mut h = LatencyHistogram::default();
        for us in [10, 30_000, 40_000] {
            h.record(Duration::from_micros(us));
        }
        assert_eq!(clip(&h, None), Some((CAP_US, 2)));
    }
}
