//! The Dormand-Prince 5(4) pair with its free dense output (Hairer, Nørsett, Wanner, *Solving
//! ODEs I*, §II.4-II.6, the `DOPRI5` code's constants): the continuous coupling's method where
//! the road's slope jumps between the stops (a random road, see `Method`).
//!
//! One [`attempt`] takes a trial step from (t, y) with the derivative `f0` at that
//! point (first same as last: the seventh stage of an accepted step is the next step's first)
//! and returns the new state, its derivative, the weighted error norm and the step's
//! interpolant. Six right-hand-side evaluations per attempt.

use nalgebra::SVector;

use super::adaptive::{weighted_error_norm, Interpolant, Tolerances, Trial};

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

/// One trial step of length `h_s` from (`t_s`, `y`) with `f0` = f(t_s, y) within
/// `tolerances`; `f` is the right-hand side, called six times (its last call is at the new
/// state).
pub fn attempt<const N: usize>(
    tolerances: &Tolerances,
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
    let error_norm = weighted_error_norm(tolerances, &error, y, &state);

    // Hairer's contd5 form r1 + th (r2 + (1 - th) (r3 + th (r4 + (1 - th) r5))), as monomials.
    let r2 = state - y;
    let r3 = k1 * h - r2;
    let r4 = r2 - k7 * h - r3;
    let r5 = (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h;
    let interpolant =
        Interpolant::from_monomials(t_s, h, [*y, r2 + r3, r4 + r5 - r3, -r4 - r5 * 2.0, r5]);
    Trial {
        state,
        derivative: k7,
        error_norm,
        interpolant,
    }
}
