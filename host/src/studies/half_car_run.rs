//! The half-car over one of the paper's road inputs: a run, its trace and its metrics, with the
//! dampers in-process or behind any other damper link.

use damper_firmware::ConfigError;
use nalgebra::SVector;

use crate::cancel::CancelToken;
use crate::config::{Config, Coupling, DamperKind};
use crate::coupling::continuous::{
    integrate, ContinuousError, ContinuousRunError, SegmentObserver, SolverStats,
};
use crate::coupling::integrator::{SimError, Simulator};
use crate::coupling::{DamperLink, DirectLink};
use crate::model::iso8608::{check_road_covers, RoadTooShort};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Plant};
use crate::output::metrics::{Metrics, PeakTracker};
use crate::output::segment_metrics::SegmentMetrics;
use crate::output::segment_peaks::{Peaks, SegmentPeaks};
use crate::output::trace::Trace;
use crate::output::trace_grid::GridRecorder;

/// Default simulated duration of `simulate` [s].
pub const DEFAULT_DURATION_S: f64 = 5.0;

/// A finished run of a plant with `S` struts.
#[derive(Debug)]
pub struct PlantRun<const S: usize> {
    /// Samples at every exchange instant.
    pub trace: Trace<S>,
    /// Metrics of docs/design.md §3.5.
    pub metrics: Metrics,
}

/// A finished half-car run.
pub type HalfCarRun = PlantRun<2>;

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The strut configuration was rejected by the damper core.
    #[error("damper configuration rejected: {0}")]
    Damper(ConfigError),
    /// The integration stopped early.
    #[error(transparent)]
    Simulation(#[from] SimError),
    /// The continuous coupling cannot run this configuration.
    #[error(transparent)]
    Continuous(#[from] ContinuousError),
    /// The 1-DOF model over a road runs the sampled coupling only.
    #[error(
        "the 1-DOF model runs the sampled coupling only (numerics.coupling = \"sampled\", \
         --coupling sampled); the continuous coupling is for the half-car"
    )]
    OneDofContinuous,
    /// The streamed time series could not be written.
    #[error("time series CSV: {0}")]
    Trace(csv::Error),
}

/// Refuses a random-road run of `duration_s` that drives past the end of the road (the one
/// road-length rule, [`check_road_covers`]; other scenarios pass).
pub fn check_on_the_road(
    config: &Config,
    scenario: Scenario,
    duration_s: f64,
) -> Result<(), RoadTooShort> {
    match scenario {
        Scenario::Random => {
            let road = &config.road;
            check_road_covers(road.random_length_m, road.speed_m_s, duration_s)
        }
        _ => Ok(()),
    }
}

/// The half-car plant of a scenario (a random road's generation stops on `cancel`: see
/// [`Config::road_input`]).
pub fn half_car(config: &Config, scenario: Scenario, cancel: &CancelToken) -> HalfCar {
    HalfCar::new(config.half_car, config.road_input(scenario, cancel))
}

/// A run that may have stopped early: what it recorded up to then, and why it stopped.
#[derive(Debug)]
pub struct PartialRun<L, const S: usize = 2> {
    /// Trace and metrics up to the stop.
    pub run: PlantRun<S>,
    /// The damper link, handed back.
    pub link: L,
    /// Why the run stopped before its end, if it did.
    pub error: Option<SimError>,
    /// Why the streamed CSV could not be written, if it could not.
    pub trace_error: Option<csv::Error>,
}

impl<L, const S: usize> PartialRun<L, S> {
    /// The run without its link (an in-process link, which no one needs back).
    pub fn without_link(self) -> PartialRun<(), S> {
        PartialRun {
            run: self.run,
            link: (),
            error: self.error,
            trace_error: self.trace_error,
        }
    }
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
    let plant = half_car(config, scenario, cancel);
    run_plant_traced(config, &plant, link, duration_s, trace, cancel)
}

/// Runs `plant` from rest for `duration_s` with the dampers behind `link` under the sampled
/// coupling, recording into `trace`; stops at the next
/// exchange with [`SimError::Interrupted`] once `cancel` is cancelled, keeping what was
/// recorded.
pub fn run_plant_traced<P, L, const D: usize, const S: usize>(
    config: &Config,
    plant: &P,
    link: L,
    duration_s: f64,
    trace: Trace<S>,
    cancel: &CancelToken,
) -> PartialRun<L, S>
where
    P: Plant<D, S>,
    L: DamperLink<S>,
{
    let mut observers = (PeakTracker::<S>::default(), trace);
    let mut sim = Simulator::new(plant, link, SVector::zeros(), config.steps());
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
    let metrics = peaks.metrics(P::STRUT_NAMES, trace.rows(), plant.final_heave_m());
    PartialRun {
        run: PlantRun { trace, metrics },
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
/// The coupling is the configuration's (`numerics.coupling`), sampled if unset.
pub fn simulate_half_car_partial(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    trace: Trace<2>,
    cancel: &CancelToken,
) -> Result<PartialRun<()>, RunError> {
    if config.coupling_or(Coupling::Sampled) == Coupling::Continuous {
        let (partial, _) =
            continuous_half_car(config, scenario, kind, duration_s, Some(trace), cancel)?;
        return Ok(partial);
    }
    let link = DirectLink::new(
        &config.half_car_struts(kind),
        config.numerics.exchange_period_s,
    )
    .map_err(RunError::Damper)?;
    let partial = run_half_car_traced(config, scenario, link, duration_s, trace, cancel);
    Ok(partial.without_link())
}

/// The half-car with both struts of `kind` under the continuous coupling: metrics from the
/// solver's segments, the time series into `trace` if given (an empty trace otherwise), and
/// the solver's cost. A run that stops early keeps what was recorded up to then.
pub fn continuous_half_car(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    trace: Option<Trace<2>>,
    cancel: &CancelToken,
) -> Result<(PartialRun<()>, SolverStats), RunError> {
    let plant = half_car(config, scenario, cancel);
    let period_s = config.numerics.exchange_period_s;
    let mut observers = (
        SegmentMetrics::<HalfCar, 8, 2>::new(&plant, period_s),
        trace.map(|trace| GridRecorder::new(&plant, trace, period_s)),
    );
    let (stats, error) =
        integrate_half_car(config, &plant, kind, duration_s, &mut observers, cancel)?;
    let (metrics, recorder) = observers;
    let mut trace = recorder.map_or_else(|| Trace::new(HalfCar::STRUT_NAMES), |r| r.into_trace());
    let trace_error = trace.finish().err();
    let run = HalfCarRun {
        metrics: metrics.metrics(plant.final_heave_m()),
        trace,
    };
    let partial = PartialRun {
        run,
        link: (),
        error,
        trace_error,
    };
    Ok((partial, stats))
}

/// The peaks alone of a continuous half-car run, and its cost: the fast path of the solver
/// benchmark, which times the integration and every peak metrics.json reports.
pub fn continuous_half_car_peaks(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    cancel: &CancelToken,
) -> Result<(Peaks<2>, SolverStats), RunError> {
    let plant = half_car(config, scenario, cancel);
    let mut peaks = SegmentPeaks::<HalfCar, 8, 2>::new(&plant);
    match integrate_half_car(config, &plant, kind, duration_s, &mut peaks, cancel)? {
        (stats, None) => Ok((peaks.peaks(), stats)),
        (_, Some(e)) => Err(e.into()),
    }
}

/// Integrates `plant` with both struts of `kind` for `duration_s`: the solver's cost, and why
/// it stopped early if it did (the cost of a run that stopped is not reported).
fn integrate_half_car(
    config: &Config,
    plant: &HalfCar,
    kind: DamperKind,
    duration_s: f64,
    observer: &mut impl SegmentObserver<8, 2>,
    cancel: &CancelToken,
) -> Result<(SolverStats, Option<SimError>), RunError> {
    let [front, rear] = config.half_car_struts(kind);
    let struts = [
        damper_firmware::Strut::new(&front).map_err(RunError::Damper)?,
        damper_firmware::Strut::new(&rear).map_err(RunError::Damper)?,
    ];
    let outcome = integrate(
        plant,
        struts,
        SVector::zeros(),
        duration_s,
        &config.continuous_settings(),
        observer,
        cancel,
    );
    match outcome {
        Ok(stats) => Ok((stats, None)),
        Err(ContinuousRunError::Setup(e)) => Err(e.into()),
        Err(ContinuousRunError::Stopped(e)) => Ok((SolverStats::default(), Some(e))),
    }
}
