//! The latency histograms of a closed-loop run as a PNG beside its other outputs.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::config::DamperKind;
use crate::model::road::Scenario;
use crate::output::plot::{draw_histograms, HistogramPanel};
use crate::studies::closed_loop::BusFigures;

use super::StudyError;
use crate::warning::warn;

/// Draws `latency-<scenario>-<damper>.png` in `dir`: Motion-to-Force latency and, in real
/// time, the host's wake-up lateness, both in 1 us bins on a log count axis. A missing font
/// is reported as a warning, as for the other plots.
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
    let mut panels = vec![HistogramPanel {
        title: format!(
            "{} over {} ({}): Motion-to-Force latency, {} frames, {} over the {} us cap",
            kind.name(),
            bus.interface,
            bus.mode,
            bus.stats.latency.count(),
            bus.stats.latency.overflow(),
            crate::coupling::bus::latency::CAP_US
        ),
        x_label: "latency [us]".into(),
        bins: bus.stats.latency.nonempty_bins().collect(),
        counted: "Force frames per 1 us bin".into(),
        marker: late.clone(),
    }];
    if bus.stats.wakeup_lateness.count() > 0 {
        panels.push(HistogramPanel {
            title: format!(
                "host wake-up lateness against the absolute deadline, {} exchanges",
                bus.stats.wakeup_lateness.count()
            ),
            x_label: "lateness [us]".into(),
            bins: bus.stats.wakeup_lateness.nonempty_bins().collect(),
            counted: "exchanges per 1 us bin".into(),
            marker: None,
        });
    }
    let png: PathBuf = dir.join(format!("latency-{}-{}.png", scenario.name(), kind.name()));
    match draw_histograms(&png, &panels) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no latency plot: {err}")),
    }
    Ok(())
}
