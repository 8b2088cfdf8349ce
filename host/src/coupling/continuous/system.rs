//! The continuous-time right-hand side: the plant with each strut's force from the firmware's
//! force law (`damper_firmware::Strut::evaluate`, the f32 code a node runs) evaluated at every
//! call, and the relief valves as latches that change only at located events.

use damper_firmware::{Strut, StrutStatus};
use nalgebra::SVector;

use crate::coupling::StrutMotion;
use crate::model::{BodyMotion, Plant};

/// The plant and its struts at one instant: everything an observer may read there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point<const D: usize, const S: usize> {
    /// Time [s].
    pub time_s: f64,
    /// State.
    pub state: SVector<f64, D>,
    /// Its derivative.
    pub derivative: SVector<f64, D>,
    /// Relative motion of each strut.
    pub motions: [StrutMotion; S],
    /// Strut forces F_D [N].
    pub damper_forces_n: [f64; S],
    /// Each strut's flags (relief latched open, bottomed out).
    pub status: [StrutStatus; S],
}

impl<const D: usize, const S: usize> Point<D, S> {
    /// Heave, pitch and heave acceleration of the body.
    pub fn body<P: Plant<D, S>>(&self, plant: &P) -> BodyMotion {
        plant.body_motion(&self.state, &self.derivative)
    }
}

/// A plant, its struts and the latch state of their relief valves.
#[derive(Debug, Clone)]
pub struct System<'a, P, const D: usize, const S: usize> {
    /// The plant.
    pub plant: &'a P,
    /// The struts' force laws.
    pub struts: [Strut; S],
    /// Each strut's relief valve: latched open (true) or closed.
    pub relief_open: [bool; S],
}

impl<P: Plant<D, S>, const D: usize, const S: usize> System<'_, P, D, S> {
    /// The state derivative at (`t_s`, `state`) and, through `forces`, the strut forces.
    #[inline]
    pub fn derivative(
        &self,
        t_s: f64,
        state: &SVector<f64, D>,
        forces: &mut [f64; S],
    ) -> SVector<f64, D> {
        let motions = self.plant.strut_motions(t_s, state);
        *forces = self.strut_forces(&motions);
        self.plant.derivative(t_s, state, &motions, forces)
    }

    /// The strut forces F_D [N] at `motions`, the valves in their latch state.
    #[inline]
    pub fn strut_forces(&self, motions: &[StrutMotion; S]) -> [f64; S] {
        let mut forces = [0.0; S];
        for ((force, strut), (motion, &open)) in forces
            .iter_mut()
            .zip(&self.struts)
            .zip(motions.iter().zip(&self.relief_open))
        {
            *force = latched_force_n(strut, motion, open);
        }
        forces
    }

    /// Strut `i`'s force F_D [N] at `motion`, its valve in its latch state (0 for an index
    /// past the struts).
    #[inline]
    pub fn strut_force(&self, i: usize, motion: &StrutMotion) -> f64 {
        match (self.struts.get(i), self.relief_open.get(i)) {
            (Some(strut), Some(&open)) => latched_force_n(strut, motion, open),
            _ => 0.0,
        }
    }

    /// The point at the end of a step from what its last stage computed there (no new
    /// evaluation); the flags are the latches' (a strut that bottomed out ends the run at the
    /// located event instead).
    pub fn point_from_stage(
        &self,
        t_s: f64,
        state: SVector<f64, D>,
        derivative: SVector<f64, D>,
        damper_forces_n: [f64; S],
    ) -> Point<D, S> {
        let mut status = [StrutStatus::default(); S];
        for ((flags, strut), &open) in status.iter_mut().zip(&self.struts).zip(&self.relief_open) {
            flags.relief_open =
                open && strut.config().mode == damper_firmware::DamperMode::Sequential;
        }
        Point {
            time_s: t_s,
            state,
            derivative,
            motions: self.plant.strut_motions(t_s, &state),
            damper_forces_n,
            status,
        }
    }

    /// Everything at (`t_s`, `state`): one right-hand-side evaluation.
    pub fn point(&self, t_s: f64, state: SVector<f64, D>) -> Point<D, S> {
        let motions = self.plant.strut_motions(t_s, &state);
        let mut damper_forces_n = [0.0; S];
        let mut status = [StrutStatus::default(); S];
        for (i, ((strut, motion), &open)) in self
            .struts
            .iter()
            .zip(&motions)
            .zip(&self.relief_open)
            .enumerate()
        {
            if let (Some(force), Some(flags)) = (damper_forces_n.get_mut(i), status.get_mut(i)) {
                (*force, *flags) = strut_force(strut, motion, open);
            }
        }
        let derivative = self
            .plant
            .derivative(t_s, &state, &motions, &damper_forces_n);
        Point {
            time_s: t_s,
            state,
            derivative,
            motions,
            damper_forces_n,
            status,
        }
    }
}

/// The firmware's force law F_D [N] alone for a valve latched `open` (fully open) or closed.
#[inline]
fn latched_force_n(strut: &Strut, motion: &StrutMotion, open: bool) -> f64 {
    let opening = if open { 1.0 } else { 0.0 };
    let (law, _) = strut.force_n(
        motion.relative_displacement_m as f32,
        motion.relative_velocity_m_s as f32,
        opening,
    );
    f64::from(law)
}

/// The firmware's force law for a valve latched `open` (fully open) or closed.
#[inline]
fn strut_force(strut: &Strut, motion: &StrutMotion, open: bool) -> (f64, StrutStatus) {
    let opening = if open { 1.0 } else { 0.0 };
    let output = strut.evaluate(
        motion.relative_displacement_m as f32,
        motion.relative_velocity_m_s as f32,
        opening,
        open,
    );
    (f64::from(output.force_n), output.status)
}
