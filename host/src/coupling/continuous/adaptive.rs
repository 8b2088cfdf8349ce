//! What an adaptive embedded Runge-Kutta pair of order 5(4) with a free dense output needs
//! around its tableau (`tsit5`): the tolerances, a trial step's outcome and interpolant, the
//! weighted error norm, and the PI step-size controller of Hairer, Nørsett and Wanner's
//! `DOPRI5` (*Solving ODEs I*, §II.4).

use nalgebra::SVector;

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

/// The interpolant of one step: `y(t0 + theta h)` for theta in [0, 1], a quartic in theta,
/// fourth order, matching the state and its derivative at both ends.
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

    /// The interpolant of the step of `h_s` from `t0_s` with these monomial coefficients in
    /// theta.
    pub fn from_monomials(t0_s: f64, h_s: f64, coefficients: [SVector<f64, N>; 5]) -> Self {
        Self {
            t0_s,
            h_s,
            coefficients,
        }
    }
}

/// The weighted RMS norm of a step's `error` from `y` to `state`: each component scaled by
/// atol + rtol max(|y|, |state|); the step is acceptable when it is at most 1.
pub fn weighted_error_norm<const N: usize>(
    tolerances: &Tolerances,
    error: &SVector<f64, N>,
    y: &SVector<f64, N>,
    state: &SVector<f64, N>,
) -> f64 {
    let Tolerances { relative, absolute } = *tolerances;
    let sum: f64 = error
        .iter()
        .zip(y.iter().zip(state.iter()))
        .map(|(e, (a, b))| {
            let scale = absolute + relative * a.abs().max(b.abs());
            (e / scale) * (e / scale)
        })
        .sum();
    (sum / N as f64).sqrt()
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
