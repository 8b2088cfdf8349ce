//! Fixed-step RK4 in f64 with sub-steps inside each exchange period (docs/design.md §4).
//!
//! Exchange step k at t_k = k T: the plant's strut motions go out through the
//! [`DamperLink`], the forces come back, and the plant is integrated to t_k + T in
//! `substeps_per_exchange` RK4 steps with the linearised force law of [`StrutForce::at`].

use nalgebra::SVector;

use crate::coupling::{DamperLink, LinkError, StrutForce, StrutMotion};
use crate::model::{BodyMotion, Plant};

/// Step sizes of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSizes {
    /// Exchange period T [s]: how often the dampers are asked for a force.
    pub exchange_period_s: f64,
    /// RK4 sub-steps per exchange period.
    pub substeps_per_exchange: u32,
}

impl StepSizes {
    /// The defaults: 1 ms exchange (1 kHz, as on the bus), 0.1 ms RK4 sub-steps.
    pub const DEFAULT: Self = Self {
        exchange_period_s: 1.0e-3,
        substeps_per_exchange: 10,
    };

    /// The RK4 step h = T / substeps [s].
    pub fn substep_s(&self) -> f64 {
        self.exchange_period_s / f64::from(self.substeps_per_exchange)
    }

    /// Both steps halved (for convergence checks).
    pub fn halved(&self) -> Self {
        Self {
            exchange_period_s: self.exchange_period_s / 2.0,
            substeps_per_exchange: self.substeps_per_exchange,
        }
    }
}

impl Default for StepSizes {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The exchange with the dampers failed.
    #[error("exchange {step} at t = {time_s:.4} s: {source}")]
    Link {
        /// Exchange step.
        step: u64,
        /// Time [s].
        time_s: f64,
        /// Cause.
        source: LinkError,
    },
    /// A strut's gas column collapsed (V0 + Ar Z <= 0).
    #[error(
        "{strut} strut bottomed out at t = {time_s:.4} s (Z = {relative_displacement_m:.4} m)"
    )]
    BottomedOut {
        /// Strut name.
        strut: &'static str,
        /// Time [s].
        time_s: f64,
        /// Z at that time [m].
        relative_displacement_m: f64,
    },
    /// The run was cancelled (SIGINT/SIGTERM, see [`crate::cancel`]).
    #[error("interrupted at t = {time_s:.4} s by {}", .reason.signal_name())]
    Interrupted {
        /// The signal that cancelled it.
        reason: crate::cancel::Interruption,
        /// Time [s].
        time_s: f64,
    },
    /// The state stopped being finite: the integration is unstable.
    #[error("state not finite at t = {time_s:.4} s: the integration is unstable")]
    NotFinite {
        /// Time [s].
        time_s: f64,
    },
}

/// Sees a run as it happens. Both methods default to doing nothing.
pub trait Observer<const S: usize> {
    /// After each exchange: the motions sent and the forces received at `time_s`.
    fn exchange(&mut self, time_s: f64, motions: &[StrutMotion; S], forces: &[StrutForce; S]) {
        let _ = (time_s, motions, forces);
    }

    /// At the start of every RK4 sub-step: body motion and the strut forces applied.
    fn substep(
        &mut self,
        time_s: f64,
        body: &BodyMotion,
        motions: &[StrutMotion; S],
        damper_forces_n: &[f64; S],
    ) {
        let _ = (time_s, body, motions, damper_forces_n);
    }
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl<const S: usize> Observer<S> for NoObserver {}

/// A plant, its dampers and the state of a run.
#[derive(Debug)]
pub struct Simulator<'a, P, L, const D: usize, const S: usize> {
    plant: &'a P,
    link: L,
    state: SVector<f64, D>,
    step: u64,
    steps: StepSizes,
}

impl<'a, P, L, const D: usize, const S: usize> Simulator<'a, P, L, D, S>
where
    P: Plant<D, S>,
    L: DamperLink<S>,
{
    /// A run starting at t = 0 in `initial_state`.
    pub fn new(plant: &'a P, link: L, initial_state: SVector<f64, D>, steps: StepSizes) -> Self {
        Self {
            plant,
            link,
            state: initial_state,
            step: 0,
            steps,
        }
    }

    /// Time of the next exchange [s].
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.steps.exchange_period_s
    }

    /// Exchange steps taken.
    pub fn steps_taken(&self) -> u64 {
        self.step
    }

    /// Current state.
    pub fn state(&self) -> &SVector<f64, D> {
        &self.state
    }

    /// Ends the run and hands back the damper link.
    pub fn into_link(self) -> L {
        self.link
    }

    /// One exchange and the RK4 sub-steps to the next one.
    pub fn advance(&mut self, observer: &mut impl Observer<S>) -> Result<(), SimError> {
        let t0 = self.time_s();
        let motions = self.plant.strut_motions(t0, &self.state);
        let forces = self
            .link
            .exchange(self.step, &motions)
            .map_err(|source| SimError::Link {
                step: self.step,
                time_s: t0,
                source,
            })?;
        for (i, force) in forces.iter().enumerate() {
            if force.status.bottomed_out {
                return Err(SimError::BottomedOut {
                    strut: P::STRUT_NAMES.get(i).copied().unwrap_or("?"),
                    time_s: t0,
                    relative_displacement_m: motions
                        .get(i)
                        .map_or(f64::NAN, |m| m.relative_displacement_m),
                });
            }
        }
        observer.exchange(t0, &motions, &forces);

        let h = self.steps.substep_s();
        for j in 0..self.steps.substeps_per_exchange {
            let t = t0 + f64::from(j) * h;
            let x = self.state;
            let (k1, m1, f1) = self.rate(t, &x, &forces);
            observer.substep(t, &self.plant.body_motion(&x, &k1), &m1, &f1);
            let (k2, _, _) = self.rate(t + 0.5 * h, &(x + k1 * (0.5 * h)), &forces);
            let (k3, _, _) = self.rate(t + 0.5 * h, &(x + k2 * (0.5 * h)), &forces);
            let (k4, _, _) = self.rate(t + h, &(x + k3 * h), &forces);
            self.state = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        self.step += 1;
        if self.state.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(SimError::NotFinite {
                time_s: self.time_s(),
            })
        }
    }

    /// Advances until `time_s` (rounded up to a whole exchange period).
    pub fn run_until(
        &mut self,
        time_s: f64,
        observer: &mut impl Observer<S>,
    ) -> Result<(), SimError> {
        let last_step = (time_s / self.steps.exchange_period_s - 1e-9)
            .ceil()
            .max(0.0) as u64;
        while self.step < last_step {
            self.advance(observer)?;
        }
        Ok(())
    }

    fn rate(
        &self,
        t: f64,
        x: &SVector<f64, D>,
        forces: &[StrutForce; S],
    ) -> (SVector<f64, D>, [StrutMotion; S], [f64; S]) {
        let motions = self.plant.strut_motions(t, x);
        let mut damper = [0.0; S];
        for ((d, force), motion) in damper.iter_mut().zip(forces).zip(&motions) {
            *d = force.at(motion.relative_velocity_m_s);
        }
        (
            self.plant.derivative(t, x, &motions, &damper),
            motions,
            damper,
        )
    }
}
