//! Locating a sign change of a scalar function of the step fraction theta.

/// Most Illinois iterations (each at least halves the bracket every other step).
const MAX_ROOT_ITERATIONS: u32 = 60;

/// A sign change's bracket: the ends `lo` < `hi` and `g` there (the caller has them already).
#[derive(Debug, Clone, Copy)]
pub struct Bracket {
    /// Its lower end.
    pub lo: f64,
    /// Its upper end.
    pub hi: f64,
    /// g(`lo`).
    pub g_lo: f64,
    /// g(`hi`).
    pub g_hi: f64,
}

/// The root of `g` in (lo, hi] of `bracket`, with g(lo) < 0 <= g(hi), by the Illinois method;
/// returns a point where g >= 0 within `tolerance` of the root (`lo` itself if g(lo) >= 0).
pub fn locate_root(g: impl Fn(f64) -> f64, bracket: Bracket, tolerance: f64) -> f64 {
    let Bracket {
        mut lo,
        mut hi,
        mut g_lo,
        mut g_hi,
    } = bracket;
    if g_lo >= 0.0 {
        return lo.max(f64::MIN_POSITIVE);
    }
    let mut side = 0_i8;
    for _ in 0..MAX_ROOT_ITERATIONS {
        if hi - lo <= tolerance {
            break;
        }
        let secant = hi - g_hi * (hi - lo) / (g_hi - g_lo);
        let mid = if secant.is_finite() && secant > lo && secant < hi {
            secant
        } else {
            0.5 * (lo + hi)
        };
        let g_mid = g(mid);
        if g_mid >= 0.0 {
            (hi, g_hi) = (mid, g_mid);
            if side == 1 {
                g_lo *= 0.5;
            }
            side = 1;
        } else {
            (lo, g_lo) = (mid, g_mid);
            if side == -1 {
                g_hi *= 0.5;
            }
            side = -1;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_is_located_on_its_far_side_to_the_tolerance() {
        let g = |x: f64| x * x * x - 0.2;
        let bracket = Bracket {
            lo: 0.0,
            hi: 1.0,
            g_lo: g(0.0),
            g_hi: g(1.0),
        };
        let root = locate_root(g, bracket, 1e-12);
        let exact = 0.2_f64.cbrt();
        assert!(root >= exact - 1e-15 && root - exact < 1e-11, "{root}");
    }
}
