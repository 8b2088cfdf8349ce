//! The Dormand-Prince 5(4) pair with its free dense output and a PI step-size controller
//! (Hairer, Nørsett, Wanner, *Solving ODEs I*, §II.4-II.6, the `DOPRI5` code's constants).
//!
//! One [`Stepper::attempt`] takes a trial step from (t, y) with the derivative `f0` at that
//! point (first same as last: the seventh stage of an accepted step is the next step's first)
//! and returns the new state, its derivative, the weighted error norm and the step's
//! interpolant. Six right-hand-side evaluations per attempt.

use nalgebra::SVector;

// Nodes c_i, the coupling coefficients a_ij and the fifth-order weights b_i (= a_7j).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// The error estimate: fifth- minus fourth-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// The dense output's fourth-order term.
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Relative and absolute error tolerances of the adaptive steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub relative: f64,
    /// Absolute tolerance, in each state's own unit (m, rad, m/s, rad/s).
    pub absolute: f64,
}

impl Tolerances {
    /// `relative` with the absolute tolerance 1e-3 of it (1 um where the relative tolerance
    /// is 1e-3: the states are metres and radians of order 1e-2 to 1e-1).
    pub fn relative(relative: f64) -> Self {
        Self {
            relative,
            absolute: relative * 1e-3,
        }
    }
}

/// The interpolant of one step: `y(t0 + theta h)` for theta in [0, 1], fourth order, matching
/// the state and its derivative at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interpolant<const N: usize> {
    /// Start of the step [s].
    pub t0_s: f64,
    /// Length of the step [s].
    pub h_s: f64,
    /// Monomial coefficients in theta: `y = c[0] + c[1] theta + ... + c[4] theta^4`.
    coefficients: [SVector<f64, N>; 5],
}

impl<const N: usize> Interpolant<N> {
    /// Interpolated state at `t_s` (within the step).
    pub fn state(&self, t_s: f64) -> SVector<f64, N> {
        let theta = (t_s - self.t0_s) / self.h_s;
        let c = &self.coefficients;
        c[0] + (c[1] + (c[2] + (c[3] + c[4] * theta) * theta) * theta) * theta
    }

    /// The monomial coefficients in theta, each a state vector: `y = c[0] + c[1] theta + ...
    /// + c[4] theta^4`.
    pub fn coefficients(&self) -> &[SVector<f64, N>; 5] {
        &self.coefficients
    }

    /// Component `i` at `theta` in [0, 1].
    #[inline]
    pub fn component(&self, i: usize, theta: f64) -> f64 {
        let [c0, c1, c2, c3, c4] = self.monomials(i);
        c0 + (c1 + (c2 + (c3 + c4 * theta) * theta) * theta) * theta
    }

    /// Time derivative of component `i` at `theta` [unit/s].
    #[inline]
    pub fn component_rate(&self, i: usize, theta: f64) -> f64 {
        let [_, c1, c2, c3, c4] = self.monomials(i);
        (c1 + (2.0 * c2 + (3.0 * c3 + 4.0 * c4 * theta) * theta) * theta) / self.h_s
    }

    /// The monomial coefficients of component `i` (0 for an index past the state).
    #[inline]
    pub fn monomials(&self, i: usize) -> [f64; 5] {
        let c = &self.coefficients;
        let at = |k: usize| c.get(k).and_then(|v| v.get(i)).copied().unwrap_or(0.0);
        [at(0), at(1), at(2), at(3), at(4)]
    }
}

/// A trial step's outcome.
#[derive(Debug, Clone, Copy)]
pub struct Trial<const N: usize> {
    /// The fifth-order state at t + h.
    pub state: SVector<f64, N>,
    /// Its derivative (the seventh stage).
    pub derivative: SVector<f64, N>,
    /// Weighted RMS error norm: the step is acceptable when it is at most 1.
    pub error_norm: f64,
    /// The step's interpolant.
    pub interpolant: Interpolant<N>,
}

/// Takes trial steps of the Dormand-Prince pair.
#[derive(Debug, Clone, Copy)]
pub struct Stepper {
    tolerances: Tolerances,
}

impl Stepper {
    /// A stepper with these tolerances.
    pub fn new(tolerances: Tolerances) -> Self {
        Self { tolerances }
    }

    /// One trial step of length `h_s` from (`t_s`, `y`) with `f0` = f(t_s, y); `f` is the
    /// right-hand side, called six times (its last call is at the new state).
    pub fn attempt<const N: usize>(
        &self,
        f: &mut impl FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
        t_s: f64,
        y: &SVector<f64, N>,
        f0: &SVector<f64, N>,
        h_s: f64,
    ) -> Trial<N> {
        let h = h_s;
        let k1 = *f0;
        let k2 = f(t_s + C2 * h, &(y + k1 * (h * A21)));
        let k3 = f(t_s + C3 * h, &(y + (k1 * A31 + k2 * A32) * h));
        let k4 = f(t_s + C4 * h, &(y + (k1 * A41 + k2 * A42 + k3 * A43) * h));
        let k5 = f(
            t_s + C5 * h,
            &(y + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
        );
        let k6 = f(
            t_s + h,
            &(y + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
        );
        let state = y + (k1 * B1 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h;
        let k7 = f(t_s + h, &state);
        let error = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
        let Tolerances { relative, absolute } = self.tolerances;
        let sum: f64 = error
            .iter()
            .zip(y.iter().zip(state.iter()))
            .map(|(e, (a, b))| {
                let scale = absolute + relative * a.abs().max(b.abs());
                (e / scale) * (e / scale)
            })
            .sum();
        let error_norm = (sum / N as f64).sqrt();

        // Hairer's contd5 form r1 + th (r2 + (1 - th) (r3 + th (r4 + (1 - th) r5))), as monomials.
        let r2 = state - y;
        let r3 = k1 * h - r2;
        let r4 = r2 - k7 * h - r3;
        let r5 = (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h;
        let interpolant = Interpolant {
            t0_s: t_s,
            h_s: h,
            coefficients: [*y, r2 + r3, r4 + r5 - r3, -r4 - r5 * 2.0, r5],
        };
        Trial {
            state,
            derivative: k7,
            error_norm,
            interpolant,
        }
    }
}

/// The PI step-size controller of `DOPRI5`: the next step from this step's error and the
/// last accepted one's.
#[derive(Debug, Clone, Copy)]
pub struct StepController {
    /// The last accepted step's error norm to the power BETA (the PI controller's memory).
    previous_error_term: f64,
    rejected_last: bool,
}

/// Safety factor on the predicted step.
const SAFETY: f64 = 0.9;
/// Largest shrink and growth per step.
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// The PI controller's weight of the previous error (Hairer's beta).
const BETA: f64 = 0.04;

impl Default for StepController {
    fn default() -> Self {
        Self {
            previous_error_term: 1e-4_f64.powf(BETA),
            rejected_last: false,
        }
    }
}

impl StepController {
    /// Whether a step with `error_norm` is accepted, and the next step to try after it.
    pub fn judge(&mut self, h_s: f64, error_norm: f64) -> (bool, f64) {
        let exponent = 0.2 - BETA * 0.75;
        let error = error_norm.max(1e-10);
        let proportional = error.powf(exponent);
        if error_norm <= 1.0 {
            let factor = (proportional / self.previous_error_term / SAFETY)
                .clamp(1.0 / MAX_FACTOR, 1.0 / MIN_FACTOR);
            let mut next = h_s / factor;
            if self.rejected_last {
                next = next.min(h_s);
            }
            self.previous_error_term = error_norm.max(1e-4).powf(BETA);
            self.rejected_last = false;
            (true, next)
        } else {
            let factor = (proportional / SAFETY).min(1.0 / MIN_FACTOR);
            self.rejected_last = true;
            // A NaN error (an overflowing trial) shrinks the step as far as allowed.
            let next = if error_norm.is_finite() {
                h_s / factor
            } else {
                h_s * MIN_FACTOR
            };
            (false, next)
        }
    }

    /// Forgets the last rejection (after a discontinuity the next step starts afresh).
    pub fn restart(&mut self) {
        self.rejected_last = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = -y, y(0) = 1 over [0, 1] in steps of 0.1: fifth order, error far below 1e-7.
    #[test]
    fn exponential_decay_is_fifth_order_accurate() {
        let stepper = Stepper::new(Tolerances::relative(1e-6));
        let mut f = |_t: f64, y: &SVector<f64, 1>| -y;
        let mut y = SVector::<f64, 1>::new(1.0);
        let mut f0 = f(0.0, &y);
        for step in 0..10 {
            let trial = stepper.attempt(&mut f, f64::from(step) * 0.1, &y, &f0, 0.1);
            y = trial.state;
            f0 = trial.derivative;
        }
        assert!((y[0] - (-1.0_f64).exp()).abs() < 1e-7, "{}", y[0]);
    }

    /// The interpolant meets the step's ends and their derivatives and is accurate inside.
    #[test]
    fn interpolant_matches_ends_and_is_accurate_inside() {
        let stepper = Stepper::new(Tolerances::relative(1e-6));
        let mut f = |_t: f64, y: &SVector<f64, 2>| SVector::<f64, 2>::new(y[1], -y[0]);
        let y0 = SVector::<f64, 2>::new(0.0, 1.0);
        let f0 = f(0.0, &y0);
        let trial = stepper.attempt(&mut f, 0.0, &y0, &f0, 0.1);
        let dense = trial.interpolant;
        assert_eq!(dense.component(0, 0.0), 0.0);
        assert!((dense.component(0, 1.0) - trial.state[0]).abs() < 1e-15);
        assert!((dense.component_rate(0, 0.0) - 1.0).abs() < 1e-14);
        assert!((dense.component_rate(0, 1.0) - trial.derivative[0]).abs() < 1e-13);
        for (i, derivative) in trial.derivative.iter().enumerate() {
            assert!((dense.component_rate(i, 1.0) - derivative).abs() < 1e-13);
        }
        for theta in [0.25, 0.5, 0.75] {
            let t = 0.1 * theta;
            // Fourth order: the error of one step of 0.1 is of order 0.1^5 / 5! = 1e-7.
            assert!((dense.component(0, theta) - t.sin()).abs() < 1e-7);
            assert!((dense.state(t)[1] - t.cos()).abs() < 1e-7);
        }
    }

    #[test]
    fn controller_shrinks_after_a_rejection_and_grows_after_a_small_error() {
        let mut controller = StepController::default();
        let (accepted, smaller) = controller.judge(1e-3, 30.0);
        assert!(!accepted && (0.2e-3..1e-3).contains(&smaller));
        let (accepted, next) = controller.judge(smaller, 1e-6);
        assert!(accepted);
        assert_eq!(next, smaller, "no growth right after a rejection");
        let (_, grown) = controller.judge(next, 1e-6);
        assert!(grown > next && grown <= 10.0 * next);
        let (accepted, shrunk) = controller.judge(1e-3, f64::NAN);
        assert!(!accepted && (shrunk - 0.2e-3).abs() < 1e-12);
    }
}
