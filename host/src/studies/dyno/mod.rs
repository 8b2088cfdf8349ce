//! Damper dynamometer: sinusoidal relative motion Z = A sin(w t) driven straight into a strut
//! (no vehicle), as a damper dyno does, recording force against velocity and displacement.

use serde::Serialize;

pub mod rig;

use crate::cancel::CancelToken;
use crate::coupling::{DamperLink, LinkError, StrutMotion};

/// One sample of a dyno run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DynoSample {
    /// Excitation frequency [Hz].
    pub frequency_hz: f64,
    /// Time since the start of the recorded cycles [s].
    pub time_s: f64,
    /// Relative displacement Z [m].
    pub relative_displacement_m: f64,
    /// Relative velocity dZ [m/s].
    pub relative_velocity_m_s: f64,
    /// Strut force F_D [N].
    pub force_n: f64,
}

/// Peaks of one frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DynoPeak {
    /// Excitation frequency [Hz].
    pub frequency_hz: f64,
    /// Peak |dZ| [m/s].
    pub peak_velocity_m_s: f64,
    /// Peak |F_D| [N].
    pub peak_force_n: f64,
}

/// Drives `link` (one strut) at `frequency_hz` with amplitude `amplitude_m` for one warm-up
/// cycle and `cycles` recorded cycles, one exchange every `period_s`; returns the recorded
/// samples and the next step. `first_step` numbers the exchanges (keep it increasing across
/// calls on one link). Once `cancel` is cancelled it stops at the next exchange and returns
/// what it recorded.
pub fn drive<L: DamperLink<1>>(
    link: &mut L,
    first_step: u64,
    amplitude_m: f64,
    frequency_hz: f64,
    cycles: u32,
    period_s: f64,
    cancel: &CancelToken,
) -> Result<(Vec<DynoSample>, u64), LinkError> {
    let w = 2.0 * std::f64::consts::PI * frequency_hz;
    let per_cycle = (1.0 / (frequency_hz * period_s)).round().max(4.0) as u64;
    let total = per_cycle * u64::from(cycles + 1);
    // Reserved up to a million samples (40 MB): long runs grow as they go, and stop early on
    // cancellation without having claimed all their memory up front.
    let expected = (per_cycle * u64::from(cycles)).min(1 << 20);
    let mut samples = Vec::with_capacity(expected as usize);
    for k in 0..total {
        if cancel.is_cancelled() {
            return Ok((samples, first_step + k));
        }
        let t = k as f64 * period_s;
        let motion = StrutMotion {
            relative_displacement_m: amplitude_m * (w * t).sin(),
            relative_velocity_m_s: amplitude_m * w * (w * t).cos(),
        };
        let [force] = link.exchange(first_step + k, &[motion])?;
        if k >= per_cycle {
            samples.push(DynoSample {
                frequency_hz,
                time_s: t - per_cycle as f64 * period_s,
                relative_displacement_m: motion.relative_displacement_m,
                relative_velocity_m_s: motion.relative_velocity_m_s,
                force_n: force.force_n,
            });
        }
    }
    Ok((samples, first_step + total))
}

/// Peak velocity and force of the samples of one frequency.
pub fn peaks(samples: &[DynoSample]) -> Option<DynoPeak> {
    let first = samples.first()?;
    Some(DynoPeak {
        frequency_hz: first.frequency_hz,
        peak_velocity_m_s: samples
            .iter()
            .map(|s| s.relative_velocity_m_s.abs())
            .fold(0.0, f64::max),
        peak_force_n: samples.iter().map(|s| s.force_n.abs()).fold(0.0, f64::max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::DirectLink;
    use damper_firmware::StrutConfig;

    #[test]
    fn sequential_force_is_capped_where_constant_keeps_rising() {
        let freqs = [1.0, 8.0];
        let peak_of = |config: StrutConfig| {
            let mut link = DirectLink::new(&[config], 1e-3).unwrap();
            let mut step = 0;
            freqs
                .iter()
                .map(|&f| {
                    let (samples, next) =
                        drive(&mut link, step, 0.025, f, 2, 1e-3, &CancelToken::new()).unwrap();
                    step = next;
                    peaks(&samples).unwrap()
                })
                .collect::<Vec<_>>()
        };
        let constant = peak_of(StrutConfig::constant_orifice());
        let sequential = peak_of(StrutConfig::sequential(6.04524e5));
        // 8 Hz at 25 mm: 1.26 m/s peak velocity.
        assert!(
            (constant[1].peak_velocity_m_s - 0.025 * 2.0 * std::f64::consts::PI * 8.0).abs() < 0.01
        );
        assert!(constant[1].peak_force_n > 10_000.0);
        assert!(
            sequential[1].peak_force_n < 1226.4 + 10.0,
            "{}",
            sequential[1].peak_force_n
        );
        // Below the cap both agree (1 Hz: 0.157 m/s, P12 below the relief pressure).
        assert!((constant[0].peak_force_n - sequential[0].peak_force_n).abs() < 0.01);
    }

    #[test]
    fn a_cancelled_drive_stops_at_once_with_what_it_recorded() {
        let cancel = CancelToken::new();
        cancel.cancel(crate::cancel::Interruption::by_signal(15));
        let mut link = DirectLink::new(&[StrutConfig::constant_orifice()], 1e-3).unwrap();
        let (samples, next) = drive(&mut link, 7, 0.025, 1.0, 2, 1e-3, &cancel).unwrap();
        assert!(samples.is_empty());
        assert_eq!(next, 7);
    }
}
