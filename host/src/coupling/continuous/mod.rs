//! The continuous-time coupling for the in-process design studies: the paper's equations with
//! the damper law inside the right-hand side, solved by an adaptive 5(4) Runge-Kutta pair
//! (Tsitouras', or Dormand-Prince's on a random road: `method`; docs/design.md §4.6).
//!
//! The sampled-data [`integrator`](crate::coupling::integrator) stays the reference for what a
//! node on a bus does; this module answers "what do the continuous equations give", fast:
//!
//! - steps adapt to [`Tolerances`]; no step crosses a corner of the road profile (the
//!   obstacle's start and end under each wheel, every sample of a random road), where the
//!   solution's higher derivatives jump;
//! - no step crosses an event either: a relief valve cracking open or reseating (the force
//!   law's kink, or its jump with a reseat below the cracking pressure) or a gas column reaching
//!   its limit; each is located on the step's interpolant to 1e-12 of the step, the step is cut
//!   there and the valve's latch flips (one extra right-hand-side evaluation per event);
//! - each accepted step is handed to a [`SegmentObserver`] with its interpolant, so peaks can
//!   be read between the steps (see `output::segment_metrics`).
//!
//! A valve with a time constant (a lagged opening) is not modelled here: such a run needs the
//! sampled-data coupling, and [`integrate`] refuses it.

pub mod adaptive;
pub mod dopri5;
pub mod events;
pub mod method;
pub mod roots;
pub mod system;
pub mod tsit5;

use damper_firmware::Strut;
use nalgebra::SVector;

use crate::cancel::CancelToken;
use crate::coupling::integrator::SimError;
use crate::coupling::StrutMotion;
use crate::model::{Plant, RoadCorner};
pub use adaptive::Tolerances;
use adaptive::{Interpolant, StepController};
use events::{first_event, Event, EventKind, StrutEvents};
use method::{Method, Stepper};
pub use system::{Point, System};

/// Settings of a continuous run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousSettings {
    /// Error tolerances of the adaptive steps.
    pub tolerances: Tolerances,
    /// Longest step [s].
    pub max_step_s: f64,
}

impl ContinuousSettings {
    /// The default relative tolerance: the cheapest at which every peak of the six paper
    /// cases is within 0.05 % of the tight reference (docs/performance.md).
    pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-5;

    /// The defaults: [`Self::DEFAULT_RELATIVE_TOLERANCE`], steps of at most 10 ms.
    pub const DEFAULT: Self = Self {
        tolerances: Tolerances {
            relative: Self::DEFAULT_RELATIVE_TOLERANCE,
            absolute: Self::DEFAULT_RELATIVE_TOLERANCE * 1e-3,
        },
        max_step_s: 0.1,
    };
}

impl Default for ContinuousSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One accepted step, or the part of it up to an event.
pub struct Segment<'a, const D: usize, const S: usize> {
    /// The step's interpolant (over the whole trial step).
    pub interpolant: &'a Interpolant<D>,
    /// The part of the step that was kept: theta in [0, `theta_end`].
    pub theta_end: f64,
    /// The segment's start.
    pub start: &'a Point<D, S>,
    /// Its end (exact: the right-hand side evaluated there).
    pub end: &'a Point<D, S>,
    /// Strut `i`'s force F_D [N] at a given relative motion, its valve latched as during the
    /// segment (the force law of that strut alone, cheaper than a right-hand-side evaluation).
    pub strut_force: &'a dyn Fn(usize, &StrutMotion) -> f64,
}

impl<const D: usize, const S: usize> std::fmt::Debug for Segment<'_, D, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Segment")
            .field("interpolant", self.interpolant)
            .field("theta_end", &self.theta_end)
            .field("start", self.start)
            .field("end", self.end)
            .finish_non_exhaustive()
    }
}

/// Sees the accepted segments of a continuous run, in order.
pub trait SegmentObserver<const D: usize, const S: usize> {
    /// At the start of the run.
    fn start(&mut self, start: &Point<D, S>);
    /// After every accepted segment; `sample` evaluates the right-hand side exactly at a time
    /// within it (for an observer that records rows at a fixed interval).
    fn segment(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>);
}

/// Feeds two observers at once.
impl<const D: usize, const S: usize, A, B> SegmentObserver<D, S> for (A, B)
where
    A: SegmentObserver<D, S>,
    B: SegmentObserver<D, S>,
{
    fn start(&mut self, start: &Point<D, S>) {
        self.0.start(start);
        self.1.start(start);
    }

    fn segment(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>) {
        self.0.segment(segment, sample);
        self.1.segment(segment, sample);
    }
}

/// An observer that may be absent.
impl<const D: usize, const S: usize, A: SegmentObserver<D, S>> SegmentObserver<D, S> for Option<A> {
    fn start(&mut self, start: &Point<D, S>) {
        if let Some(observer) = self {
            observer.start(start);
        }
    }

    fn segment(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>) {
        if let Some(observer) = self {
            observer.segment(segment, sample);
        }
    }
}

/// What a continuous run cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct SolverStats {
    /// Accepted steps (an event cuts a step into one accepted segment).
    pub accepted_steps: u64,
    /// Rejected trial steps.
    pub rejected_steps: u64,
    /// Right-hand-side evaluations by the integration (not by observers' samples).
    pub rhs_evaluations: u64,
    /// Relief-valve events located.
    pub valve_events: u64,
}

/// Why a continuous run could not start.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ContinuousError {
    /// A strut's relief valve has a time constant.
    #[error(
        "strut {strut}: the continuous coupling models an instantaneous relief valve; a valve \
         time constant ({time_constant_s} s) needs the sampled-data coupling"
    )]
    ValveLag {
        /// Strut name.
        strut: &'static str,
        /// The time constant [s].
        time_constant_s: f32,
    },
}

/// Why a continuous run stopped.
#[derive(Debug, thiserror::Error)]
pub enum ContinuousRunError {
    /// It could not start.
    #[error(transparent)]
    Setup(#[from] ContinuousError),
    /// It stopped early (bottoming out, instability, a signal).
    #[error(transparent)]
    Stopped(#[from] SimError),
}

/// How far past a rejected trial's event estimate the next trial aims.
const PAST_EVENT_FACTOR: f64 = 1.02;
/// The next trial after a rejected one that crossed an event is between these fractions of it.
const MIN_EVENT_RETRY: f64 = 0.05;
const MAX_EVENT_RETRY: f64 = 0.95;

/// Smallest step before the run is declared unstable [s].
const MIN_STEP_S: f64 = 1e-12;
/// The first step [s] (the controller grows it by up to 10x per step).
const INITIAL_STEP_S: f64 = 1e-5;

/// Integrates `plant` with `struts` from `initial_state` at t = 0 to `duration_s`.
pub fn integrate<P: Plant<D, S>, const D: usize, const S: usize>(
    plant: &P,
    struts: [Strut; S],
    initial_state: SVector<f64, D>,
    duration_s: f64,
    settings: &ContinuousSettings,
    observer: &mut impl SegmentObserver<D, S>,
    cancel: &CancelToken,
) -> Result<SolverStats, ContinuousRunError> {
    let mut run = ContinuousRun::new(plant, struts, initial_state, settings)?;
    observer.start(run.point());
    run.advance_to(duration_s, observer, cancel)?;
    Ok(run.stats())
}

/// A continuous run that can be advanced in pieces (e.g. one excitation period at a time),
/// keeping its step size, controller and valve latches between them.
#[derive(Debug)]
pub struct ContinuousRun<'a, P, const D: usize, const S: usize> {
    system: System<'a, P, D, S>,
    events: [StrutEvents; S],
    stepper: Stepper,
    controller: StepController,
    max_step_s: f64,
    h: f64,
    point: Point<D, S>,
    stats: SolverStats,
}

impl<'a, P: Plant<D, S>, const D: usize, const S: usize> ContinuousRun<'a, P, D, S> {
    /// A run of `plant` with `struts` at t = 0 in `initial_state`, valves closed.
    pub fn new(
        plant: &'a P,
        struts: [Strut; S],
        initial_state: SVector<f64, D>,
        settings: &ContinuousSettings,
    ) -> Result<Self, ContinuousError> {
        check_struts(&struts, P::STRUT_NAMES)?;
        let system = System {
            plant,
            struts,
            relief_open: [false; S],
        };
        let point = system.point(0.0, initial_state);
        Ok(Self {
            events: system.struts.map(|s| StrutEvents::new(&s)),
            system,
            stepper: Stepper::new(
                Method::for_input(plant.smooth_between_corners()),
                settings.tolerances,
            ),
            controller: StepController::default(),
            max_step_s: settings.max_step_s,
            h: INITIAL_STEP_S.min(settings.max_step_s),
            point,
            stats: SolverStats {
                rhs_evaluations: 1,
                ..SolverStats::default()
            },
        })
    }

    /// Where the run is.
    pub fn point(&self) -> &Point<D, S> {
        &self.point
    }

    /// What it cost so far.
    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// Integrates to `end_s`, stopping at the road's corners on the way.
    pub fn advance_to(
        &mut self,
        end_s: f64,
        observer: &mut impl SegmentObserver<D, S>,
        cancel: &CancelToken,
    ) -> Result<(), SimError> {
        let from_s = self.point.time_s;
        let mut stops: Vec<RoadCorner> = self
            .system
            .plant
            .road_corners_s(end_s)
            .into_iter()
            .filter(|c| c.time_s > from_s && c.time_s < end_s)
            .collect();
        stops.push(RoadCorner {
            time_s: end_s,
            obstacle_edge: false,
        });
        for stop in stops {
            while self.point.time_s < stop.time_s {
                if let Some(reason) = cancel.interruption() {
                    return Err(SimError::Interrupted {
                        reason,
                        time_s: self.point.time_s,
                    });
                }
                self.step(stop.time_s, observer)?;
            }
            if stop.obstacle_edge {
                // Past an obstacle's edge the solution's derivatives jump (at a half-round's
                // they are unbounded) and the embedded error estimate of a long first step is
                // unreliable: start again from a small step.
                self.h = self.h.min(INITIAL_STEP_S);
                self.controller.restart();
            }
        }
        Ok(())
    }

    /// One trial step towards `stop`: rejected, accepted, or accepted up to an event.
    fn step(
        &mut self,
        stop: f64,
        observer: &mut impl SegmentObserver<D, S>,
    ) -> Result<(), SimError> {
        let t = self.point.time_s;
        let reaches_stop = t + self.h.min(self.max_step_s) >= stop;
        let h_try = if reaches_stop {
            stop - t
        } else {
            self.h.min(self.max_step_s)
        };
        let mut end_forces = [0.0; S];
        let system = &self.system;
        let mut rhs = |t_s: f64, y: &SVector<f64, D>| system.derivative(t_s, y, &mut end_forces);
        let trial = self.stepper.attempt(
            &mut rhs,
            t,
            &self.point.state,
            &self.point.derivative,
            h_try,
        );
        self.stats.rhs_evaluations += 6;
        let (accepted, h_next) = self.controller.judge(h_try, trial.error_norm);
        self.h = h_next;
        let end_time = if reaches_stop { stop } else { t + h_try };
        // The seventh stage was evaluated at the new state: its forces are the end's.
        let stage_end =
            system.point_from_stage(end_time, trial.state, trial.derivative, end_forces);
        let event = first_event(
            system.plant,
            &self.events,
            &system.relief_open,
            &trial.interpolant,
            &self.point,
            &stage_end,
        );
        if !accepted {
            self.stats.rejected_steps += 1;
            // A trial that crossed an event is mostly wrong past it (a closed valve's force
            // continued beyond the cap grows with dZ^2): rather than shrinking blindly, aim the
            // next trial just past where this one sees the event.
            if let Some(event) = event {
                let aim = (event.theta * PAST_EVENT_FACTOR).clamp(MIN_EVENT_RETRY, MAX_EVENT_RETRY);
                self.h = aim * h_try;
            }
            return if self.h < MIN_STEP_S {
                Err(SimError::NotFinite { time_s: t })
            } else {
                Ok(())
            };
        }
        self.stats.accepted_steps += 1;
        match event {
            None => {
                let sample = |time_s: f64| system.point(time_s, trial.interpolant.state(time_s));
                let strut_force = |i: usize, motion: &StrutMotion| system.strut_force(i, motion);
                let segment = Segment {
                    interpolant: &trial.interpolant,
                    theta_end: 1.0,
                    start: &self.point,
                    end: &stage_end,
                    strut_force: &strut_force,
                };
                observer.segment(&segment, &sample);
                self.point = stage_end;
                Ok(())
            }
            Some(event) => self.cut_at(event, &trial.interpolant, observer),
        }
    }

    /// Ends the accepted step at `event`: hands the segment up to it to `observer`, then flips
    /// the valve's latch (or stops the run at a strut that bottomed out).
    fn cut_at(
        &mut self,
        event: Event,
        dense: &Interpolant<D>,
        observer: &mut impl SegmentObserver<D, S>,
    ) -> Result<(), SimError> {
        let system = &self.system;
        let event_time = dense.t0_s + event.theta * dense.h_s;
        let end = system.point(event_time, dense.state(event_time));
        self.stats.rhs_evaluations += 1;
        if let EventKind::BottomsOut { strut } = event.kind {
            return Err(SimError::BottomedOut {
                strut: P::STRUT_NAMES.get(strut).copied().unwrap_or("?"),
                time_s: event_time,
                relative_displacement_m: end
                    .motions
                    .get(strut)
                    .map_or(f64::NAN, |m| m.relative_displacement_m),
            });
        }
        let sample = |time_s: f64| system.point(time_s, dense.state(time_s));
        let strut_force = |i: usize, motion: &StrutMotion| system.strut_force(i, motion);
        let segment = Segment {
            interpolant: dense,
            theta_end: event.theta,
            start: &self.point,
            end: &end,
            strut_force: &strut_force,
        };
        observer.segment(&segment, &sample);
        if let EventKind::ReliefOpens { strut } | EventKind::ReliefCloses { strut } = event.kind {
            if let Some(open) = self.system.relief_open.get_mut(strut) {
                *open = !*open;
            }
            self.stats.valve_events += 1;
        }
        // The force law changed: the next step starts from the right-hand side in the new state.
        self.point = self.system.point(event_time, end.state);
        self.stats.rhs_evaluations += 1;
        self.controller.restart();
        Ok(())
    }
}

/// Refuses struts whose relief valve has a time constant.
fn check_struts<const S: usize>(
    struts: &[Strut; S],
    names: [&'static str; S],
) -> Result<(), ContinuousError> {
    for (strut, name) in struts.iter().zip(names) {
        let config = strut.config();
        let tau = config.valve.time_constant_s;
        if config.mode == damper_firmware::DamperMode::Sequential && tau > 0.0 {
            return Err(ContinuousError::ValveLag {
                strut: name,
                time_constant_s: tau,
            });
        }
    }
    Ok(())
}
