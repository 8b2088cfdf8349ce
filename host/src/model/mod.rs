//! The vehicle models the dampers act in, as first-order systems x' = f(t, x, F_D).

pub mod half_car;
pub mod iso8608;
pub mod one_dof;
pub mod road;

use nalgebra::SVector;
use serde::Serialize;

pub use half_car::{HalfCar, HalfCarParams};
pub use one_dof::{OneDof, OneDofParams};

/// Which vehicle model a run drives (`--model` of `simulate` and `transmissibility`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum Model {
    /// The 1-DOF system of paper Table 1 (docs/design.md §3.2).
    #[value(name = "1dof")]
    #[serde(rename = "1dof")]
    OneDof,
    /// The 4-DOF half-car of paper Table 2 (docs/design.md §3.3).
    #[value(name = "halfcar")]
    #[serde(rename = "halfcar")]
    HalfCar,
}

impl Model {
    /// Its name on the command line and in the outputs: `1dof`, `halfcar`.
    pub fn name(self) -> &'static str {
        match self {
            Self::OneDof => "1dof",
            Self::HalfCar => "halfcar",
        }
    }

    /// The model's name in tables and messages.
    pub fn label(self) -> &'static str {
        match self {
            Self::OneDof => "1-DOF",
            Self::HalfCar => "half-car",
        }
    }
}

/// Relative motion of one strut, extension positive.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrutMotion {
    /// Relative displacement Z = x_s - x_u [m].
    pub relative_displacement_m: f64,
    /// Relative velocity dZ [m/s].
    pub relative_velocity_m_s: f64,
}

/// What the metrics look at: the body's heave, pitch and heave acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyMotion {
    /// Heave of the C.G. x [m], up positive.
    pub heave_m: f64,
    /// Pitch theta [rad], front up positive (0 for the 1-DOF model).
    pub pitch_rad: f64,
    /// Heave acceleration of the C.G. x'' [m/s^2].
    pub heave_accel_m_s2: f64,
}

/// Where the body's heave, pitch and heave velocity sit in a plant's state vector (for reading
/// their extrema off a solver's interpolant).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BodyStateIndices {
    /// Heave of the C.G. [m].
    pub heave: usize,
    /// Pitch [rad], if the plant has one.
    pub pitch: Option<usize>,
    /// Heave velocity [m/s] (its rate is the heave acceleration).
    pub heave_velocity: usize,
}

/// A corner of a road input: a time at which the road's slope under a wheel jumps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadCorner {
    /// When [s].
    pub time_s: f64,
    /// An obstacle's edge (where the solution's derivatives jump far: at a half-round's edge
    /// the road's slope is unbounded), after which a solver restarts from a small step; false
    /// for a stop that is not a corner (the end of a piece of the run).
    pub obstacle_edge: bool,
}

/// A plant with `D` states and `S` struts.
///
/// The integrator calls `strut_motions`, `derivative` and `body_motion` several times per RK4
/// sub-step, from another module (so, in a release build, often from another codegen unit,
/// where a function without `#[inline]` cannot be inlined): implementations mark them, and the
/// small functions they call per step (the road profile, the strut force law), `#[inline]`.
/// Without it the 5 s half-car run took 7.2 ms instead of 5.0 ms (`damper-host bench`).
pub trait Plant<const D: usize, const S: usize> {
    /// Names of the struts, for messages and column headers (e.g. "front", "rear").
    const STRUT_NAMES: [&'static str; S];

    /// Where heave, pitch and heave velocity are in the state.
    const BODY_STATES: BodyStateIndices;

    /// Relative motion of each strut at time `t_s` in state `state`.
    fn strut_motions(&self, t_s: f64, state: &SVector<f64, D>) -> [StrutMotion; S];

    /// State derivative with the given strut (damper) forces F_D [N].
    fn derivative(
        &self,
        t_s: f64,
        state: &SVector<f64, D>,
        motions: &[StrutMotion; S],
        damper_forces_n: &[f64; S],
    ) -> SVector<f64, D>;

    /// Rate of each strut's relative velocity, d(dZ)/dt [m/s^2], at `t_s` from the state's
    /// derivative there.
    fn strut_velocity_rates(&self, t_s: f64, derivative: &SVector<f64, D>) -> [f64; S];

    /// Body motion from a state and its derivative.
    fn body_motion(&self, state: &SVector<f64, D>, derivative: &SVector<f64, D>) -> BodyMotion;

    /// The corners of the input in [0, `until_s`] (where a road profile's slope jumps under a
    /// wheel), sorted, where an adaptive solver must stop a step. None by default: a smooth
    /// input.
    fn road_corners_s(&self, until_s: f64) -> Vec<RoadCorner> {
        let _ = until_s;
        Vec::new()
    }

    /// Whether the input is smooth between its corners (a random road's slope jumps at every
    /// sample of its profile, where no step stops). True by default.
    fn smooth_between_corners(&self) -> bool {
        true
    }

    /// Heave [m] the body settles to long after the input (the ramp's height, else 0): the
    /// final value of the heave's settling time.
    fn final_heave_m(&self) -> f64 {
        0.0
    }

    /// Mechanical energy of the plant's springs and masses relative to the road at `t_s`
    /// (kinetic + suspension + tyre springs) [J]; the dampers' gas columns are not included.
    fn mechanical_energy_j(&self, t_s: f64, state: &SVector<f64, D>) -> f64;
}

/// A plant whose [`Plant::strut_motions`] is linear in the state and does not depend on time
/// (no road term in Z or dZ): applied to each monomial coefficient of a solver's polynomial
/// interpolant it gives the struts' motions along the step as polynomials of the same degree,
/// which a peak search can evaluate for a few operations instead of interpolating the state.
/// Implementations promise that linearity (the half-car's test holds it to it).
pub trait LinearStrutMotions<const D: usize, const S: usize>: Plant<D, S> {}

/// Energy stored in a strut's gas column at relative displacement `z_m` [J]: the work of
/// F_a = P0 Ar [1 - (V0 / (V0 + Ar Z))^nu] from 0 to Z,
/// `P0 [Ar Z - V0^nu ((V0 + Ar Z)^(1 - nu) - V0^(1 - nu)) / (1 - nu)]`, in f64.
pub fn gas_column_energy_j(geometry: &damper_firmware::DamperGeometry, z_m: f64) -> f64 {
    let p0 = f64::from(geometry.gas_pressure_pa);
    let ar = f64::from(geometry.rod_area_m2);
    let v0 = f64::from(geometry.gas_volume_m3);
    let nu = f64::from(geometry.polytropic_index);
    let v = v0 + ar * z_m;
    p0 * (ar * z_m - v0.powf(nu) * (v.powf(1.0 - nu) - v0.powf(1.0 - nu)) / (1.0 - nu))
}
