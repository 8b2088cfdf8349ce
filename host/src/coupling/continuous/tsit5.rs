//! Tsitouras' 5(4) pair with its free fourth-order dense output (Ch. Tsitouras, "Runge-Kutta
//! pairs of order 5(4) satisfying only the first column simplifying assumption", *Computers
//! & Mathematics with Applications* 62 (2011) 770-775; the decimals as published there and
//! carried by `OrdinaryDiffEq.jl`'s `Tsit5`).
//!
//! One [`attempt`] takes a trial step from (t, y) with the derivative `f0` at that
//! point (first same as last: the seventh stage of an accepted step is the next step's first)
//! and returns the new state, its derivative, the weighted error norm and the step's
//! interpolant. Six right-hand-side evaluations per attempt.

use nalgebra::SVector;

use super::adaptive::{weighted_error_norm, Interpolant, Tolerances, Trial};

// Nodes c_i and the coupling coefficients a_ij; the fifth-order weights are a_7j.
const C2: f64 = 0.161;
const C3: f64 = 0.327;
const C4: f64 = 0.9;
const C5: f64 = 0.980_025_540_904_509_7;
const A21: f64 = 0.161;
const A31: f64 = -0.008_480_655_492_356_989;
const A32: f64 = 0.335_480_655_492_357;
const A41: f64 = 2.897_153_057_105_493_5;
const A42: f64 = -6.359_448_489_975_075;
const A43: f64 = 4.362_295_432_869_581_5;
const A51: f64 = 5.325_864_828_439_257;
const A52: f64 = -11.748_883_564_062_828;
const A53: f64 = 7.495_539_342_889_836_5;
const A54: f64 = -0.092_495_066_361_755_25;
const A61: f64 = 5.861_455_442_946_42;
const A62: f64 = -12.920_969_317_847_11;
const A63: f64 = 8.159_367_898_576_159;
const A64: f64 = -0.071_584_973_281_401;
const A65: f64 = -0.028_269_050_394_068_383;
const B1: f64 = 0.096_460_766_818_065_23;
const B2: f64 = 0.01;
const B3: f64 = 0.479_889_650_414_499_6;
const B4: f64 = 1.379_008_574_103_742;
const B5: f64 = -3.290_069_515_436_081;
const B6: f64 = 2.324_710_524_099_774;
// The error estimate: fifth- minus fourth-order weights.
const E1: f64 = -0.001_780_011_052_225_777;
const E2: f64 = -0.000_816_434_459_656_746_9;
const E3: f64 = 0.007_880_878_010_261_995;
const E4: f64 = -0.144_711_007_173_262_9;
const E5: f64 = 0.582_357_165_452_555_2;
const E6: f64 = -0.458_082_105_929_186_97;
const E7: f64 = 1.0 / 66.0;
// The dense output: y(theta) = y + h sum_i b_i(theta) k_i, b_i = R_i1 theta + R_i2 theta^2 +
// R_i3 theta^3 + R_i4 theta^4 (R_11 = 1, R_i1 = 0 otherwise); the theta^4 term is what is
// left to meet the new state at theta = 1 (the published decimals' row sums are the weights
// to 4.5e-15).
const R12: f64 = -2.763_706_197_274_826;
const R22: f64 = 0.131_7;
const R32: f64 = 3.930_296_236_894_751_6;
const R42: f64 = -12.411_077_166_933_676;
const R52: f64 = 37.509_313_416_511_04;
const R62: f64 = -27.896_526_289_197_286;
const R72: f64 = 1.5;
const R13: f64 = 2.913_255_461_821_912_6;
const R23: f64 = -0.223_4;
const R33: f64 = -5.941_033_872_131_505;
const R43: f64 = 30.338_188_630_282_32;
const R53: f64 = -88.178_904_894_766_4;
const R63: f64 = 65.091_894_674_793_66;
const R73: f64 = -4.0;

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
    let increment = (k1 * B1 + k2 * B2 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h;
    let state = y + increment;
    let k7 = f(t_s + h, &state);
    let error = (k1 * E1 + k2 * E2 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
    let error_norm = weighted_error_norm(tolerances, &error, y, &state);
    let c1 = k1 * h;
    let c2 = (k1 * R12 + k2 * R22 + k3 * R32 + k4 * R42 + k5 * R52 + k6 * R62 + k7 * R72) * h;
    let c3 = (k1 * R13 + k2 * R23 + k3 * R33 + k4 * R43 + k5 * R53 + k6 * R63 + k7 * R73) * h;
    let c4 = increment - c1 - c2 - c3;
    Trial {
        state,
        derivative: k7,
        error_norm,
        interpolant: Interpolant::from_monomials(t_s, h, [*y, c1, c2, c3, c4]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weights' row sums, the error weights' sum and each stage's consistency (its
    /// coupling coefficients sum to its node): the published decimals, to their rounding.
    #[test]
    fn tableau_is_consistent() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-14;
        assert!(close(A21, C2));
        assert!(close(A31 + A32, C3));
        assert!(close(A41 + A42 + A43, C4));
        assert!(close(A51 + A52 + A53 + A54, C5));
        assert!(close(A61 + A62 + A63 + A64 + A65, 1.0));
        assert!(close(B1 + B2 + B3 + B4 + B5 + B6, 1.0));
        assert!(close(E1 + E2 + E3 + E4 + E5 + E6 + E7, 0.0));
    }
}
