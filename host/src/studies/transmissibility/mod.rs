//! Steady-state displacement transmissibility: amplitude of the body heave over the base
//! (road) amplitude under harmonic excitation, one frequency at a time.
//!
//! Each point runs whole excitation periods until the response is periodic: the heave
//! amplitude changes by less than [`SteadyState::relative_tolerance`] from one period to the
//! next for [`SteadyState::stable_periods`] periods in a row. A point that does not get there
//! within [`SteadyState::max_periods`] is reported as not periodic; one whose response grows
//! without bound (or bottoms out a strut, or becomes non-finite) as unbounded; one stopped by
//! a [`CancelToken`] as interrupted.

use std::marker::PhantomData;

use damper_firmware::{Strut, StrutConfig};
use nalgebra::SVector;
use serde::Serialize;

pub mod sweep;

use crate::cancel::{CancelToken, Interruption};
use crate::config::{Config, Coupling, DamperKind};
use crate::coupling::continuous::{
    ContinuousRun, Point as ContinuousPoint, Segment, SegmentObserver, Tolerances,
};
use crate::coupling::integrator::{Observer, SimError, Simulator, StepSizes};
use crate::coupling::{DamperLink, DirectLink, LinearDamperLink, StrutMotion};
use crate::model::road::RoadInput;
pub use crate::model::Model;
use crate::model::{BodyMotion, HalfCar, OneDof, Plant};
use crate::output::segment_peaks::component_extrema;

/// The damper a sweep uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SweepDamper {
    /// The firmware strut of this kind, configured from the [`Config`].
    Strut(DamperKind),
    /// A linear viscous damper F = c dZ (a reference with a closed-form answer).
    Linear {
        /// c [N s/m].
        damping_n_s_per_m: f64,
    },
}

/// When a point counts as periodic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyState {
    /// Largest relative change of the amplitude between consecutive periods.
    pub relative_tolerance: f64,
    /// Consecutive periods that must meet the tolerance.
    pub stable_periods: u32,
    /// Give up after this many periods.
    pub max_periods: u32,
    /// Give up after this much simulated time [s] (bounds low-frequency points).
    pub max_time_s: f64,
    /// Amplitude ratio above which the response counts as unbounded.
    pub unbounded_ratio: f64,
}

impl SteadyState {
    /// Fewest periods a point runs: the first, one to compare it with, and the stable ones.
    pub fn min_periods(&self) -> u32 {
        self.stable_periods + 2
    }

    /// Lowest frequency [Hz] whose [`Self::min_periods`] fit in [`Self::max_time_s`]; below
    /// it a point would run past the time cap.
    pub fn lowest_frequency_hz(&self) -> f64 {
        f64::from(self.min_periods()) / self.max_time_s
    }
}

impl Default for SteadyState {
    fn default() -> Self {
        Self {
            relative_tolerance: 1e-4,
            stable_periods: 3,
            max_periods: 3000,
            max_time_s: 2000.0,
            unbounded_ratio: 50.0,
        }
    }
}

/// The outcome at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "kebab-case")]
pub enum PointOutcome {
    /// A periodic steady state was reached.
    Periodic {
        /// Heave amplitude / base amplitude [-].
        transmissibility: f64,
        /// Periods simulated.
        periods: u32,
    },
    /// No periodic state within the limits.
    NotPeriodic {
        /// Periods simulated.
        periods: u32,
        /// Relative amplitude change over the last period.
        last_relative_change: f64,
    },
    /// No bounded steady state: the response grows, a strut bottoms out, or the state
    /// becomes non-finite.
    Unbounded {
        /// What happened.
        reason: String,
    },
    /// Stopped before it was decided, by a cancelled [`CancelToken`].
    Interrupted {
        /// Why.
        reason: Interruption,
        /// Periods simulated.
        periods: u32,
    },
}

impl PointOutcome {
    /// The transmissibility if the point is periodic.
    pub fn transmissibility(&self) -> Option<f64> {
        match self {
            Self::Periodic {
                transmissibility, ..
            } => Some(*transmissibility),
            _ => None,
        }
    }
}

/// The result at one frequency, with the state it ended in (for continuation).
#[derive(Debug, Clone, PartialEq)]
pub struct Point<const D: usize> {
    /// Excitation frequency [Hz].
    pub frequency_hz: f64,
    /// What happened.
    pub outcome: PointOutcome,
    /// State at the end of the last whole period (phase 0 of the excitation).
    pub final_state: SVector<f64, D>,
}

#[derive(Debug, Default)]
struct HeaveRange {
    min_m: f64,
    max_m: f64,
}

impl HeaveRange {
    /// A range nothing has widened yet.
    const EMPTY: Self = Self {
        min_m: f64::INFINITY,
        max_m: f64::NEG_INFINITY,
    };
}

impl<const S: usize> Observer<S> for HeaveRange {
    fn substep(&mut self, _t: f64, body: &BodyMotion, _m: &[StrutMotion; S], _f: &[f64; S]) {
        self.min_m = self.min_m.min(body.heave_m);
        self.max_m = self.max_m.max(body.heave_m);
    }
}

/// Exchange period used at a frequency: the largest one not above `nominal` that divides the
/// excitation period into a whole number of exchanges, so that periods end on exchanges.
pub fn aligned_steps(nominal: StepSizes, frequency_hz: f64) -> (StepSizes, u64) {
    let period_s = 1.0 / frequency_hz;
    let exchanges = (period_s / nominal.exchange_period_s).ceil().max(1.0);
    (
        StepSizes {
            exchange_period_s: period_s / exchanges,
            substeps_per_exchange: nominal.substeps_per_exchange,
        },
        exchanges as u64,
    )
}

/// The continuous coupling's relative tolerance for a steady-state point is at most this
/// fraction of the point's [`SteadyState::relative_tolerance`].
const STEADY_STATE_TOLERANCE_MARGIN: f64 = 1e-2;

/// Something that advances a point one excitation period at a time.
trait PeriodMarch<const D: usize> {
    /// Advances one period; the heave range over it.
    fn period(&mut self, cancel: &CancelToken) -> Result<HeaveRange, PeriodEnd>;
    /// The state now (at the end of the last whole period).
    fn state(&self) -> SVector<f64, D>;
}

/// The sampled-data coupling, one exchange-aligned period at a time.
struct SampledMarch<'a, P, L, const D: usize, const S: usize> {
    sim: Simulator<'a, P, L, D, S>,
    exchanges_per_period: u64,
}

impl<P: Plant<D, S>, L: DamperLink<S>, const D: usize, const S: usize> PeriodMarch<D>
    for SampledMarch<'_, P, L, D, S>
{
    fn period(&mut self, cancel: &CancelToken) -> Result<HeaveRange, PeriodEnd> {
        let mut range = HeaveRange::EMPTY;
        for _ in 0..self.exchanges_per_period {
            if let Some(reason) = cancel.interruption() {
                return Err(PeriodEnd::Interrupted(reason));
            }
            self.sim.advance(&mut range).map_err(PeriodEnd::Failed)?;
        }
        Ok(range)
    }

    fn state(&self) -> SVector<f64, D> {
        *self.sim.state()
    }
}

/// The continuous coupling, one period at a time (heave extrema read off the interpolants).
struct ContinuousMarch<'a, P, const D: usize, const S: usize> {
    run: ContinuousRun<'a, P, D, S>,
    period_s: f64,
    periods: u32,
}

impl<P: Plant<D, S>, const D: usize, const S: usize> PeriodMarch<D>
    for ContinuousMarch<'_, P, D, S>
{
    fn period(&mut self, cancel: &CancelToken) -> Result<HeaveRange, PeriodEnd> {
        let mut range = HeaveRange::EMPTY;
        self.periods += 1;
        let end_s = f64::from(self.periods) * self.period_s;
        match self
            .run
            .advance_to(end_s, &mut ContinuousHeave::<P>::new(&mut range), cancel)
        {
            Ok(()) => Ok(range),
            Err(SimError::Interrupted { reason, .. }) => Err(PeriodEnd::Interrupted(reason)),
            Err(e) => Err(PeriodEnd::Failed(e)),
        }
    }

    fn state(&self) -> SVector<f64, D> {
        self.run.point().state
    }
}

/// Widens a heave range with each continuous segment's end and interior extremum.
struct ContinuousHeave<'r, P> {
    range: &'r mut HeaveRange,
    plant: PhantomData<P>,
}

impl<'r, P> ContinuousHeave<'r, P> {
    fn new(range: &'r mut HeaveRange) -> Self {
        Self {
            range,
            plant: PhantomData,
        }
    }
}

impl<P: Plant<D, S>, const D: usize, const S: usize> SegmentObserver<D, S>
    for ContinuousHeave<'_, P>
{
    fn start(&mut self, _start: &ContinuousPoint<D, S>) {}

    fn segment(
        &mut self,
        segment: &Segment<'_, D, S>,
        _sample: &dyn Fn(f64) -> ContinuousPoint<D, S>,
    ) {
        let heave = P::BODY_STATES.heave;
        let mut widen = |value: f64| {
            self.range.min_m = self.range.min_m.min(value);
            self.range.max_m = self.range.max_m.max(value);
        };
        widen(segment.end.state.get(heave).copied().unwrap_or(0.0));
        let dense = segment.interpolant;
        for theta in component_extrema(dense, heave, segment.theta_end) {
            widen(dense.component(heave, theta));
        }
    }
}

fn run_point<const D: usize>(
    mut march: impl PeriodMarch<D>,
    amplitude_m: f64,
    run: PointRun<'_, D>,
) -> Point<D> {
    let PointRun {
        frequency_hz,
        settings,
        cancel,
        ..
    } = run;
    let mut previous: Option<f64> = None;
    let mut stable = 0;
    let mut last_change = f64::INFINITY;
    let max_periods = settings
        .max_periods
        .min((settings.max_time_s * frequency_hz).ceil() as u32)
        .max(settings.min_periods());
    for period in 1..=max_periods {
        let range = match march.period(cancel) {
            Ok(range) => range,
            Err(PeriodEnd::Interrupted(reason)) => {
                return Point {
                    frequency_hz,
                    outcome: PointOutcome::Interrupted {
                        reason,
                        periods: period - 1,
                    },
                    final_state: march.state(),
                }
            }
            Err(PeriodEnd::Failed(err)) => return unbounded(frequency_hz, &err, march.state()),
        };
        let amplitude = 0.5 * (range.max_m - range.min_m) / amplitude_m;
        if amplitude > settings.unbounded_ratio {
            return Point {
                frequency_hz,
                outcome: PointOutcome::Unbounded {
                    reason: format!("amplitude ratio {amplitude:.1} after {period} periods"),
                },
                final_state: march.state(),
            };
        }
        if let Some(prev) = previous {
            last_change = ((amplitude - prev) / amplitude.max(f64::MIN_POSITIVE)).abs();
            stable = if last_change < settings.relative_tolerance {
                stable + 1
            } else {
                0
            };
            if stable >= settings.stable_periods {
                return Point {
                    frequency_hz,
                    outcome: PointOutcome::Periodic {
                        transmissibility: amplitude,
                        periods: period,
                    },
                    final_state: march.state(),
                };
            }
        }
        previous = Some(amplitude);
    }
    Point {
        frequency_hz,
        outcome: PointOutcome::NotPeriodic {
            periods: max_periods,
            last_relative_change: last_change,
        },
        final_state: march.state(),
    }
}

/// Why a period of a point was not finished.
enum PeriodEnd {
    /// The cancellation came.
    Interrupted(Interruption),
    /// The integration failed (e.g. the damper bottomed out).
    Failed(SimError),
}

fn unbounded<const D: usize>(
    frequency_hz: f64,
    err: &SimError,
    state: SVector<f64, D>,
) -> Point<D> {
    Point {
        frequency_hz,
        outcome: PointOutcome::Unbounded {
            reason: err.to_string(),
        },
        final_state: state,
    }
}

/// One point of the 1-DOF sweep, starting from `start` (rest: zeros), run to its end.
pub fn one_dof_point(
    config: &Config,
    damper: SweepDamper,
    frequency_hz: f64,
    start: SVector<f64, 2>,
    settings: &SteadyState,
) -> Result<Point<2>, damper_firmware::ConfigError> {
    let never = CancelToken::new();
    one_dof_point_cancellable(config, damper, frequency_hz, start, settings, &never)
}

/// As [`one_dof_point`], ending as [`PointOutcome::Interrupted`] at the next exchange once
/// `cancel` is cancelled.
pub fn one_dof_point_cancellable(
    config: &Config,
    damper: SweepDamper,
    frequency_hz: f64,
    start: SVector<f64, 2>,
    settings: &SteadyState,
    cancel: &CancelToken,
) -> Result<Point<2>, damper_firmware::ConfigError> {
    let amplitude = config.road.harmonic_amplitude_m;
    let plant = OneDof::harmonic(
        config.one_dof,
        amplitude,
        2.0 * std::f64::consts::PI * frequency_hz,
    );
    let strut = |kind| [config.strut_config(kind, config.one_dof.spring_n_per_m)];
    let run = PointRun {
        frequency_hz,
        start,
        settings,
        cancel,
    };
    damped_point(&plant, strut, config, damper, run)
}

/// One point of the half-car sweep (front input X sin(w t), rear delayed by (l_f + l_r)/V),
/// ending as [`PointOutcome::Interrupted`] at the next exchange once `cancel` is cancelled.
pub fn half_car_point(
    config: &Config,
    damper: SweepDamper,
    frequency_hz: f64,
    start: SVector<f64, 8>,
    settings: &SteadyState,
    cancel: &CancelToken,
) -> Result<Point<8>, damper_firmware::ConfigError> {
    let amplitude = config.road.harmonic_amplitude_m;
    let plant = HalfCar::new(
        config.half_car,
        RoadInput::Harmonic {
            amplitude_m: amplitude,
            angular_frequency_rad_s: 2.0 * std::f64::consts::PI * frequency_hz,
            rear_delay_s: config.half_car.wheelbase_m() / config.road.speed_m_s,
        },
    );
    let struts = |kind| config.half_car_struts(kind);
    let run = PointRun {
        frequency_hz,
        start,
        settings,
        cancel,
    };
    damped_point(&plant, struts, config, damper, run)
}

/// What one point runs: its frequency, initial state, limits and cancellation.
#[derive(Clone, Copy)]
struct PointRun<'a, const D: usize> {
    frequency_hz: f64,
    start: SVector<f64, D>,
    settings: &'a SteadyState,
    cancel: &'a CancelToken,
}

/// One point of `plant` with the sweep's damper: the firmware struts `struts(kind)`, or a
/// linear viscous damper.
fn damped_point<P, const D: usize, const S: usize>(
    plant: &P,
    struts: impl FnOnce(DamperKind) -> [StrutConfig; S],
    config: &Config,
    damper: SweepDamper,
    run: PointRun<'_, D>,
) -> Result<Point<D>, damper_firmware::ConfigError>
where
    P: Plant<D, S>,
{
    let amplitude = config.road.harmonic_amplitude_m;
    let steps = config.steps();
    let (aligned, exchanges_per_period) = aligned_steps(steps, run.frequency_hz);
    Ok(match damper {
        SweepDamper::Strut(kind) if config.design_study_coupling() == Coupling::Continuous => {
            let configs = struts(kind);
            let mut built = [Strut::new(&StrutConfig::constant_orifice())?; S];
            for (strut, config) in built.iter_mut().zip(&configs) {
                *strut = Strut::new(config)?;
            }
            // The amplitude must settle to the steady-state tolerance from one period to the
            // next: the steps' own error stays 100 times below it.
            let mut settings = config.continuous_settings();
            let steady = run.settings.relative_tolerance * STEADY_STATE_TOLERANCE_MARGIN;
            if steady < settings.tolerances.relative {
                settings.tolerances = Tolerances::relative(steady);
            }
            match ContinuousRun::new(plant, built, run.start, &settings) {
                Ok(continuous) => {
                    let march = ContinuousMarch {
                        run: continuous,
                        period_s: 1.0 / run.frequency_hz,
                        periods: 0,
                    };
                    run_point(march, amplitude, run)
                }
                Err(refused) => Point {
                    frequency_hz: run.frequency_hz,
                    outcome: PointOutcome::Unbounded {
                        reason: refused.to_string(),
                    },
                    final_state: run.start,
                },
            }
        }
        SweepDamper::Strut(kind) => {
            let link = DirectLink::new(&struts(kind), aligned.exchange_period_s)?;
            let sim = Simulator::new(plant, link, run.start, aligned);
            run_point(
                SampledMarch {
                    sim,
                    exchanges_per_period,
                },
                amplitude,
                run,
            )
        }
        SweepDamper::Linear { damping_n_s_per_m } => {
            let link = LinearDamperLink { damping_n_s_per_m };
            let sim = Simulator::new(plant, link, run.start, aligned);
            run_point(
                SampledMarch {
                    sim,
                    exchanges_per_period,
                },
                amplitude,
                run,
            )
        }
    })
}

/// `points` frequencies spaced evenly on a log axis from `from_hz` to `to_hz`.
pub fn log_frequencies(from_hz: f64, to_hz: f64, points: usize) -> Vec<f64> {
    if points <= 1 {
        return vec![from_hz];
    }
    let ratio = (to_hz / from_hz).ln() / (points - 1) as f64;
    (0..points)
        .map(|i| from_hz * (ratio * i as f64).exp())
        .collect()
}

/// Closed-form displacement transmissibility of a linear 1-DOF system with damping ratio
/// `damping_ratio` at frequency ratio `r = w / w_n`.
pub fn linear_transmissibility(frequency_ratio: f64, damping_ratio: f64) -> f64 {
    let r = frequency_ratio;
    let two_xi_r = 2.0 * damping_ratio * r;
    ((1.0 + two_xi_r * two_xi_r) / ((1.0 - r * r).powi(2) + two_xi_r * two_xi_r)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_model_is_named_as_on_the_command_line() {
        use clap::ValueEnum;
        for model in Model::value_variants() {
            assert_eq!(model.name(), model.to_possible_value().unwrap().get_name());
        }
    }
}
