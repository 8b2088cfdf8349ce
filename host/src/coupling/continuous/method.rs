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
pub struct Stepper {
    method: Method,
    tolerances: Tolerances,
}

impl Stepper {
    /// A stepper of `method` with these tolerances.
    pub fn new(method: Method, tolerances: Tolerances) -> Self {
        Self { method, tolerances }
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
        let tolerances = &self.tolerances;
        match self.method {
            Method::Tsitouras => tsit5::attempt(tolerances, f, t_s, y, f0, h_s),
            Method::DormandPrince => dopri5::attempt(tolerances, f, t_s, y, f0, h_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOTH: [Method; 2] = [Method::Tsitouras, Method::DormandPrince];

    /// y' = -y, y(0) = 1 over [0, 1] in steps of 0.1: fifth order, error far below 1e-7.
    #[test]
    fn exponential_decay_is_fifth_order_accurate() {
        for method in BOTH {
            let stepper = Stepper::new(method, Tolerances::relative(1e-6));
            let mut f = |_t: f64, y: &SVector<f64, 1>| -y;
            let mut y = SVector::<f64, 1>::new(1.0);
            let mut f0 = f(0.0, &y);
            for step in 0..10 {
                let trial = stepper.attempt(&mut f, f64::from(step) * 0.1, &y, &f0, 0.1);
                y = trial.state;
                f0 = trial.derivative;
            }
            assert!(
                (y[0] - (-1.0_f64).exp()).abs() < 1e-7,
                "{method:?}: {}",
                y[0]
            );
        }
    }

    /// The interpolant meets the step's ends and their derivatives and is accurate inside.
    #[test]
    fn interpolant_matches_ends_and_is_accurate_inside() {
        for method in BOTH {
            let stepper = Stepper::new(method, Tolerances::relative(1e-6));
            let mut f = |_t: f64, y: &SVector<f64, 2>| SVector::<f64, 2>::new(y[1], -y[0]);
            let y0 = SVector::<f64, 2>::new(0.0, 1.0);
            let f0 = f(0.0, &y0);
            let trial = stepper.attempt(&mut f, 0.0, &y0, &f0, 0.1);
            let dense = trial.interpolant;
            assert_eq!(dense.component(0, 0.0), 0.0);
            assert!((dense.component(0, 1.0) - trial.state[0]).abs() < 1e-15);
            assert!((dense.component_rate(0, 0.0) - 1.0).abs() < 1e-14);
            for (i, derivative) in trial.derivative.iter().enumerate() {
                assert!((dense.component_rate(i, 1.0) - derivative).abs() < 1e-13);
            }
            for theta in [0.25, 0.5, 0.75] {
                let t = 0.1 * theta;
                // Fourth order: the error of one step of 0.1 is of order 0.1^5 / 5! = 1e-7.
                assert!(
                    (dense.component(0, theta) - t.sin()).abs() < 1e-7,
                    "{method:?}"
                );
                assert!((dense.state(t)[1] - t.cos()).abs() < 1e-7, "{method:?}");
            }
        }
    }

    #[test]
    fn random_roads_take_dormand_prince_and_smooth_inputs_tsitouras() {
        assert_eq!(Method::for_input(false), Method::DormandPrince);
        assert_eq!(Method::for_input(true), Method::Tsitouras);
    }
}
