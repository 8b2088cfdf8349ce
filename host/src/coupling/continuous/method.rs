//! Which Runge-Kutta pair a continuous run takes, decided once from its input: Tsitouras 5(4)
//! where the solution is smooth between the steps' stops (the paper's obstacles, harmonic
//! inputs), Dormand-Prince 5(4) where the road's slope jumps between them (a random road).
//!
//! Measured (docs/performance.md): on the six paper cases Tsitouras' pair takes about 5 % fewer
//! evaluations at every tolerance with lower peak errors; on 20 s class C random roads at the
//! default tolerance about 36 % more than Dormand-Prince (its error estimate, larger weights
//! that cancel only on smooth solutions, sees every slope jump), so campaigns keep
//! Dormand-Prince.

use nalgebra::SVector;

use super::adaptive::{Tolerances, Trial};
use super::{dopri5, tsit5};

/// A Runge-Kutta pair of the continuous coupling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Tsitouras 5(4): inputs smooth between the stops.
    Tsitouras,
    /// Dormand-Prince 5(4): inputs whose slope jumps between the stops.
    DormandPrince,
}

impl Method {
    /// The pair for an input that is (or is not) smooth between the stops.
    pub fn for_input(smooth_between_stops: bool) -> Self {
        if smooth_between_stops {
            Self::Tsitouras
        } else {
            Self::DormandPrince
        }
    }

    /// The rule, as metrics.json records it.
    pub const RECORDED: &str = "Tsitouras 5(4) (Dormand-Prince 5(4) on random roads)";
}

/// Takes trial steps of the chosen pair.
#[derive(Debug, Clone, Copy)]
pub enum Stepper {
    /// Tsitouras' pair.
    Tsitouras(tsit5::Stepper),
    /// Dormand-Prince's pair.
    DormandPrince(dopri5::Stepper),
}

impl Stepper {
    /// A stepper of `method` with these tolerances.
    pub fn new(method: Method, tolerances: Tolerances) -> Self {
        match method {
            Method::Tsitouras => Self::Tsitouras(tsit5::Stepper::new(tolerances)),
            Method::DormandPrince => Self::DormandPrince(dopri5::Stepper::new(tolerances)),
        }
    }

    /// One trial step of length `h_s` from (`t_s`, `y`) with `f0` = f(t_s, y); `f` is the
    /// right-hand side, called six times (its last call is at the new state).
    #[inline]
    pub fn attempt<const N: usize>(
        &self,
        f: &mut impl FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
        t_s: f64,
        y: &SVector<f64, N>,
        f0: &SVector<f64, N>,
        h_s: f64,
    ) -> Trial<N> {
        match self {
            Self::Tsitouras(stepper) => stepper.attempt(f, t_s, y, f0, h_s),
            Self::DormandPrince(stepper) => stepper.attempt(f, t_s, y, f0, h_s),
        }
    }
}
