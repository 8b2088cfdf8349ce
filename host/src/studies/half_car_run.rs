//! The half-car over one of the paper's road inputs: a run, its trace and its metrics, with the
//! dampers in-process or behind any other damper link.

use damper_firmware::ConfigError;
use nalgebra::SVector;

use crate::cancel::CancelToken;
use crate::config::{Config, DamperKind};
use crate::coupling::integrator::{SimError, Simulator};
use crate::coupling::{DamperLink, DirectLink};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Plant};
use crate::output::metrics::{Metrics, PeakTracker};
use crate::output::trace::Trace;

/// Default simulated duration of `simulate` [s].
pub const DEFAULT_DURATION_S: f64 = 5.0;

/// A finished half-car run.
#[derive(Debug)]
pub struct HalfCarRun {
    /// Samples at every exchange instant.
    pub trace: Trace<2>,
    /// Metrics of docs/design.md §3.5.
    pub metrics: Metrics,
}

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The strut configuration was rejected by the damper core.
    #[error("damper configuration rejected: {0}")]
    Damper(ConfigError),
    /// The integration stopped early.
    #[error(transparent)]
    Simulation(#[from] SimError),
    /// The streamed time series could not be written.
    #[error("time series CSV: {0}")]
    Trace(csv::Error),
}

/// The half-car plant of a scenario.
pub fn half_car(config: &Config, scenario: Scenario) -> HalfCar {
    HalfCar::new(config.half_car, config.road_input(scenario))
}

/// A run that may have stopped early: what it recorded up to then, and why it stopped.
#[derive(Debug)]
pub struct PartialRun<L> {
    /// Trace and metrics up to the stop.
    pub run: HalfCarRun,
    /// The damper link, handed back.
    pub link: L,
    /// Why the run stopped before its end, if it did.
    pub error: Option<SimError>,
    /// Why the streamed CSV could not be written, if it could not.
    pub trace_error: Option<csv::Error>,
}

/// Runs the half-car from rest over `scenario` for `duration_s`, keeping what was recorded
/// if the run stops early (link failure, bottoming out, a signal cancelling
/// [`CancelToken::process`]).
pub fn run_half_car_partial<L: DamperLink<2>>(
    config: &Config,
    scenario: Scenario,
    link: L,
    duration_s: f64,
) -> PartialRun<L> {
    run_half_car_traced(
        config,
        scenario,
        link,
        duration_s,
        Trace::new(HalfCar::STRUT_NAMES),
        &CancelToken::process(),
    )
}

/// As [`run_half_car_partial`], recording into `trace` (e.g. one that streams its CSV) and
/// stopping at the next exchange with [`SimError::Interrupted`] once `cancel` is cancelled.
pub fn run_half_car_traced<L: DamperLink<2>>(
    config: &Config,
    scenario: Scenario,
    link: L,
    duration_s: f64,
    trace: Trace<2>,
    cancel: &CancelToken,
) -> PartialRun<L> {
    let plant = half_car(config, scenario);
    let mut observers = (PeakTracker::<2>::default(), trace);
    let mut sim = Simulator::new(&plant, link, SVector::zeros(), config.steps());
    let last_step = (duration_s / config.numerics.exchange_period_s - 1e-9)
        .ceil()
        .max(0.0) as u64;
    let mut error = None;
    while sim.steps_taken() < last_step {
        if let Some(reason) = cancel.interruption() {
            error = Some(SimError::Interrupted {
                reason,
                time_s: sim.time_s(),
            });
            break;
        }
        if let Err(e) = sim.advance(&mut observers) {
            error = Some(e);
            break;
        }
    }
    let (peaks, mut trace) = observers;
    let trace_error = trace.finish().err();
    let metrics = peaks.metrics(
        HalfCar::STRUT_NAMES,
        trace.rows(),
        plant.road().final_height_m(),
    );
    PartialRun {
        run: HalfCarRun { trace, metrics },
        link: sim.into_link(),
        error,
        trace_error,
    }
}

/// Runs the half-car from rest over `scenario` for `duration_s` with the dampers behind `link`.
pub fn run_half_car<L: DamperLink<2>>(
    config: &Config,
    scenario: Scenario,
    link: L,
    duration_s: f64,
) -> Result<(HalfCarRun, L), SimError> {
    let partial = run_half_car_partial(config, scenario, link, duration_s);
    match partial.error {
        Some(e) => Err(e),
        None => Ok((partial.run, partial.link)),
    }
}

/// Runs the half-car with both struts of `kind`, called in-process (stopped by a signal
/// cancelling [`CancelToken::process`]).
pub fn simulate_half_car(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
) -> Result<HalfCarRun, RunError> {
    let partial = simulate_half_car_partial(
        config,
        scenario,
        kind,
        duration_s,
        Trace::new(HalfCar::STRUT_NAMES),
        &CancelToken::process(),
    )?;
    if let Some(e) = partial.error {
        return Err(e.into());
    }
    if let Some(e) = partial.trace_error {
        return Err(RunError::Trace(e));
    }
    Ok(partial.run)
}

/// As [`simulate_half_car`], recording into `trace` (e.g. one that streams its CSV) and
/// stopping once `cancel` is cancelled; a run that stops early is returned with its reason.
pub fn simulate_half_car_partial(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    trace: Trace<2>,
    cancel: &CancelToken,
) -> Result<PartialRun<DirectLink<2>>, RunError> {
    let link = DirectLink::new(
        &config.half_car_struts(kind),
        config.numerics.exchange_period_s,
    )
    .map_err(RunError::Damper)?;
    Ok(run_half_car_traced(
        config, scenario, link, duration_s, trace, cancel,
    ))
}
