//! Every peak of a continuous run read off each step's interpolant, not at the steps' ends
//! alone: heave, pitch and C.G. acceleration, and each strut's |F_D| and |dZ|.
//!
//! One rule for all of them: a quantity's peak over a segment is at one of its ends or where
//! its rate along the interpolant changes sign. The rate is sampled at [`RATE_SAMPLES`]
//! equal parts of the segment and each sign change is located to [`EXTREMUM_TOLERANCE`] of
//! the step, where the quantity is then evaluated (a peak is flat to second order, so the
//! located place's error does not reach the value). A sign change is missed only if the
//! rate changes sign twice within one part, i.e. a maximum and a minimum closer than a
//! quarter of a step: a ripple far faster than the step's own error control lets through.
//!
//! The rates: a state component's is the interpolant's own; each strut's Z and dZ are
//! polynomials along the step (the plant's motions are linear in the state,
//! [`LinearStrutMotions`], so they are its motions of the interpolant's monomial
//! coefficients), their rates those polynomials' derivatives; the C.G. acceleration's extrema
//! are the roots of its (quadratic) rate, the acceleration evaluated exactly there by the
//! right-hand side; |F_D|'s is a central difference of the force law along those polynomials
//! (the law is f32: its rounding moves the located place, not the value). The force law is
//! only searched where it could raise the peak: it is nondecreasing in Z and in dZ, so over a
//! segment |F_D| is at most that of the segment's largest (or smallest) Z and dZ together.
//! A strut is not searched at all where bounds of its Z and dZ over the segment, read off the
//! polynomials' coefficients, show that neither its |dZ| nor its |F_D| can pass its peak.

use crate::coupling::continuous::adaptive::Interpolant;
use crate::coupling::continuous::roots::{locate_root, Bracket};
use crate::coupling::continuous::{Point, Segment, SegmentObserver};
use crate::coupling::StrutMotion;
use crate::model::LinearStrutMotions;
use crate::output::metrics::StrutMetrics;

/// Equal parts of a segment at which a quantity's rate is sampled for sign changes.
pub const RATE_SAMPLES: usize = 4;

/// How closely an extremum is located, as a fraction of the step (the value there is flat to
/// second order: 1e-9 of the step moves it by far less than rounding).
pub const EXTREMUM_TOLERANCE: f64 = 1e-9;

/// Half the step of the central difference of a strut force along the interpolant, as a
/// fraction of the step: small against the step (its truncation moves a located extremum by
/// ~1e-6 of the step), large against the f32 force law's rounding (~1e-7 of F_D).
const FORCE_DIFFERENCE_THETA: f64 = 1e-3;

/// The peaks of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peaks<const S: usize> {
    /// Peak |x| of the C.G. [m].
    pub heave_m: f64,
    /// Peak |theta| [rad].
    pub pitch_rad: f64,
    /// Peak |x''| of the C.G. [m/s^2].
    pub heave_accel_m_s2: f64,
    /// Peak |F_D| per strut [N].
    pub damper_force_n: [f64; S],
    /// Peak |dZ| per strut [m/s].
    pub relative_velocity_m_s: [f64; S],
}

impl<const S: usize> Peaks<S> {
    /// The per-strut peaks, named `names`.
    pub fn strut_metrics(&self, names: [&'static str; S]) -> Vec<StrutMetrics> {
        names
            .iter()
            .zip(self.damper_force_n.iter().zip(&self.relative_velocity_m_s))
            .map(|(name, (force, velocity))| StrutMetrics {
                name,
                peak_damper_force_n: *force,
                peak_relative_velocity_m_s: *velocity,
            })
            .collect()
    }
}

/// Finds the peaks of a continuous run of `plant` on each segment's interpolant (see the
/// module doc).
#[derive(Debug, Clone)]
pub struct SegmentPeaks<'a, P, const D: usize, const S: usize> {
    peaks: Peaks<S>,
    plant: &'a P,
    /// Per strut: where its force law is known to stay within its peak.
    force_envelopes: [ForceEnvelope; S],
}

/// Two motions of one strut between which its |F_D| is known to be at most its peak: the law
/// is nondecreasing in Z and dZ, so F_D <= F_D(`ceiling`) <= peak at any motion at most
/// `ceiling` in both, and F_D >= F_D(`floor`) >= -peak at any motion at least `floor` in both
/// (peaks only grow, so an envelope stays true).
#[derive(Debug, Clone, Copy, Default)]
struct ForceEnvelope {
    ceiling: Option<StrutMotion>,
    floor: Option<StrutMotion>,
}

/// How far past a segment's corner motion the envelope is tried, as a multiple of the corner's
/// magnitude (so that later segments of a smaller oscillation fall inside it).
const ENVELOPE_REACH: f64 = 1.0;

/// `motion` moved outwards by [`ENVELOPE_REACH`] of its magnitude, towards `sign`.
fn reach(motion: &StrutMotion, sign: f64) -> StrutMotion {
    let out = |x: f64| x + sign * ENVELOPE_REACH * x.abs();
    StrutMotion {
        relative_displacement_m: out(motion.relative_displacement_m),
        relative_velocity_m_s: out(motion.relative_velocity_m_s),
    }
}

/// The largest and the smallest motion of ranges of Z and dZ: (both maxima, both minima).
fn corners(displacement: &Range, velocity: &Range) -> (StrutMotion, StrutMotion) {
    let high = StrutMotion {
        relative_displacement_m: displacement.max,
        relative_velocity_m_s: velocity.max,
    };
    let low = StrutMotion {
        relative_displacement_m: displacement.min,
        relative_velocity_m_s: velocity.min,
    };
    (high, low)
}

/// Whether `motion` is at most `bound` in both Z and dZ.
fn at_most(motion: &StrutMotion, bound: &StrutMotion) -> bool {
    motion.relative_displacement_m <= bound.relative_displacement_m
        && motion.relative_velocity_m_s <= bound.relative_velocity_m_s
}

impl<'a, P: LinearStrutMotions<D, S>, const D: usize, const S: usize> SegmentPeaks<'a, P, D, S> {
    /// No peaks yet, of a run of `plant`.
    pub fn new(plant: &'a P) -> Self {
        Self {
            peaks: Peaks {
                heave_m: 0.0,
                pitch_rad: 0.0,
                heave_accel_m_s2: 0.0,
                damper_force_n: [0.0; S],
                relative_velocity_m_s: [0.0; S],
            },
            plant,
            force_envelopes: [ForceEnvelope::default(); S],
        }
    }

    /// The peaks so far.
    pub fn peaks(&self) -> Peaks<S> {
        self.peaks
    }

    /// Raises the peaks to the values at `point` (a segment's end).
    fn point(&mut self, point: &Point<D, S>) {
        let indices = P::BODY_STATES;
        let component = |i: usize| point.state.get(i).copied().unwrap_or(0.0);
        let peaks = &mut self.peaks;
        raise(&mut peaks.heave_m, component(indices.heave));
        if let Some(pitch) = indices.pitch {
            raise(&mut peaks.pitch_rad, component(pitch));
        }
        let accel = point.derivative.get(indices.heave_velocity).copied();
        raise(&mut peaks.heave_accel_m_s2, accel.unwrap_or(0.0));
        for (peak, force) in peaks.damper_force_n.iter_mut().zip(&point.damper_forces_n) {
            raise(peak, *force);
        }
        for (peak, motion) in peaks.relative_velocity_m_s.iter_mut().zip(&point.motions) {
            raise(peak, motion.relative_velocity_m_s);
        }
    }

    /// Heave, pitch and the C.G. acceleration inside `segment`.
    fn body(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>) {
        let dense = segment.interpolant;
        let theta_end = segment.theta_end;
        let indices = P::BODY_STATES;
        let peaks = &mut self.peaks;
        raise_to_extrema(
            &mut peaks.heave_m,
            &dense.monomials(indices.heave),
            theta_end,
        );
        if let Some(pitch) = indices.pitch {
            raise_to_extrema(&mut peaks.pitch_rad, &dense.monomials(pitch), theta_end);
        }
        let velocity = indices.heave_velocity;
        // The rate's bound over the segment, in theta: below the peak, no extremum can raise it.
        let rate_bound = magnitude_bound(&derivative(&dense.monomials(velocity)), theta_end);
        let may_raise = rate_bound > peaks.heave_accel_m_s2 * dense.h_s;
        for theta in may_raise
            .then(|| rate_extrema(dense, velocity, theta_end))
            .into_iter()
            .flatten()
            .flatten()
        {
            // The interpolant's rate is an order less accurate than its state: where it would
            // raise the peak, the right-hand side is evaluated there exactly.
            if dense.component_rate(velocity, theta).abs() > peaks.heave_accel_m_s2 {
                let point = sample(dense.t0_s + theta * dense.h_s);
                raise(
                    &mut peaks.heave_accel_m_s2,
                    point.derivative.get(velocity).copied().unwrap_or(0.0),
                );
            }
        }
    }

    /// Each strut's |dZ| and |F_D| inside `segment`.
    fn struts(&mut self, segment: &Segment<'_, D, S>) {
        let polynomials = strut_polynomials(self.plant, segment.interpolant);
        for (i, strut) in polynomials.iter().enumerate() {
            if self.settled_within(segment, strut, i) {
                continue;
            }
            let (displacement, velocity) = self.strut_motion(segment, strut, i);
            let (high, low) = corners(&displacement, &velocity);
            // The force law is nondecreasing in Z and dZ: over the segment F_D is at most that
            // of its largest Z and dZ together and at least that of its smallest (known if
            // both are at one end, or if the strut's envelope holds them).
            let at_end = |motion: &StrutMotion| {
                let at = |point: &Point<D, S>| {
                    (point.motions.get(i) == Some(motion))
                        .then(|| point.damper_forces_n.get(i).copied())
                        .flatten()
                };
                at(segment.end).or_else(|| at(segment.start))
            };
            let peak = self.peaks.damper_force_n.get(i).copied().unwrap_or(0.0);
            let law = |motion: &StrutMotion| (segment.strut_force)(i, motion);
            let Some(envelope) = self.force_envelopes.get_mut(i) else {
                continue;
            };
            let high_within = envelope.ceiling.is_some_and(|c| at_most(&high, &c))
                || match at_end(&high) {
                    Some(force) => force <= peak,
                    None => {
                        let probe = reach(&high, 1.0);
                        if law(&probe) <= peak {
                            envelope.ceiling = Some(probe);
                            true
                        } else {
                            law(&high) <= peak
                        }
                    }
                };
            let low_within = high_within
                && (envelope.floor.is_some_and(|f| at_most(&f, &low))
                    || match at_end(&low) {
                        Some(force) => force >= -peak,
                        None => {
                            let probe = reach(&low, -1.0);
                            if law(&probe) >= -peak {
                                envelope.floor = Some(probe);
                                true
                            } else {
                                law(&low) >= -peak
                            }
                        }
                    });
            if !low_within {
                self.strut_force(segment, strut, i);
            }
        }
    }

    /// Whether strut `i` can raise neither peak over `segment` (`strut`: its motion along it),
    /// known without locating its extrema: the bound of |dZ| there is within its peak, and
    /// the bounds of Z and dZ lie inside its force envelope. Where this holds, the search of
    /// [`Self::strut_motion`] and the envelope test after it would find the same: the bounds
    /// contain the ranges it locates, so that test would pass on the envelope alone.
    fn settled_within(
        &self,
        segment: &Segment<'_, D, S>,
        strut: &StrutPolynomials,
        i: usize,
    ) -> bool {
        let (Some(envelope), Some(&peak)) = (
            self.force_envelopes.get(i),
            self.peaks.relative_velocity_m_s.get(i),
        ) else {
            return false;
        };
        let (Some(ceiling), Some(floor)) = (envelope.ceiling, envelope.floor) else {
            return false;
        };
        let theta_end = segment.theta_end;
        if magnitude_bound(&strut.velocity, theta_end) > peak {
            return false;
        }
        let ends = |pick: fn(&StrutMotion) -> f64| {
            let at = |point: &Point<D, S>| point.motions.get(i).map_or(0.0, pick);
            Range::of(at(segment.start), at(segment.end))
        };
        let displacement = Range::bounding(
            &strut.displacement,
            theta_end,
            ends(|m| m.relative_displacement_m),
        );
        let velocity = Range::bounding(
            &strut.velocity,
            theta_end,
            ends(|m| m.relative_velocity_m_s),
        );
        let (high, low) = corners(&displacement, &velocity);
        at_most(&high, &ceiling) && at_most(&floor, &low)
    }

    /// Raises strut `i`'s peak |dZ| to its extrema inside `segment` (`strut`: its motion
    /// along the segment); the ranges of its Z and dZ over the segment.
    fn strut_motion(
        &mut self,
        segment: &Segment<'_, D, S>,
        strut: &StrutPolynomials,
        i: usize,
    ) -> (Range, Range) {
        let ends = |pick: fn(&StrutMotion) -> f64| {
            let at = |point: &Point<D, S>| point.motions.get(i).map_or(0.0, pick);
            Range::of(at(segment.start), at(segment.end))
        };
        let theta_end = segment.theta_end;
        let mut velocity = ends(|m| m.relative_velocity_m_s);
        let dz = &strut.velocity;
        for theta in interior_extrema(dz, theta_end) {
            let value = value(dz, theta);
            velocity.widen(value);
            if let Some(peak) = self.peaks.relative_velocity_m_s.get_mut(i) {
                raise(peak, value);
            }
        }
        let mut displacement = ends(|m| m.relative_displacement_m);
        let z = &strut.displacement;
        for theta in interior_extrema(z, theta_end) {
            displacement.widen(value(z, theta));
        }
        (displacement, velocity)
    }

    /// Raises strut `i`'s peak |F_D| to the force law's extrema inside `segment` (`strut`: its
    /// motion along the segment).
    fn strut_force(&mut self, segment: &Segment<'_, D, S>, strut: &StrutPolynomials, i: usize) {
        let force_at = |theta: f64| (segment.strut_force)(i, &strut.motion(theta));
        let rate = |theta: f64| {
            force_at(theta + FORCE_DIFFERENCE_THETA) - force_at(theta - FORCE_DIFFERENCE_THETA)
        };
        for theta in sign_changes(rate, segment.theta_end) {
            if let Some(peak) = self.peaks.damper_force_n.get_mut(i) {
                raise(peak, force_at(theta));
            }
        }
    }
}

/// One strut's relative displacement Z [m] and velocity dZ [m/s] along a step, as monomial
/// coefficients in theta.
#[derive(Debug, Clone, Copy)]
struct StrutPolynomials {
    displacement: [f64; 5],
    velocity: [f64; 5],
}

impl StrutPolynomials {
    /// Z and dZ at `theta`.
    fn motion(&self, theta: f64) -> StrutMotion {
        StrutMotion {
            relative_displacement_m: value(&self.displacement, theta),
            relative_velocity_m_s: value(&self.velocity, theta),
        }
    }
}

/// Each strut's motion along `dense`: the plant's (linear) strut motions of the interpolant's
/// monomial coefficients.
fn strut_polynomials<P: LinearStrutMotions<D, S>, const D: usize, const S: usize>(
    plant: &P,
    dense: &Interpolant<D>,
) -> [StrutPolynomials; S] {
    let mut polynomials = [StrutPolynomials {
        displacement: [0.0; 5],
        velocity: [0.0; 5],
    }; S];
    for (k, c) in dense.coefficients().iter().enumerate() {
        let motions = plant.strut_motions(dense.t0_s, c);
        for (polynomial, motion) in polynomials.iter_mut().zip(&motions) {
            let StrutPolynomials {
                displacement,
                velocity,
            } = polynomial;
            if let (Some(z), Some(dz)) = (displacement.get_mut(k), velocity.get_mut(k)) {
                *z = motion.relative_displacement_m;
                *dz = motion.relative_velocity_m_s;
            }
        }
    }
    polynomials
}

/// The polynomial with monomial coefficients `p` at `theta`.
#[inline]
fn value(p: &[f64; 5], theta: f64) -> f64 {
    p[0] + (p[1] + (p[2] + (p[3] + p[4] * theta) * theta) * theta) * theta
}

/// Its derivative in theta at `theta`.
#[inline]
fn slope(p: &[f64; 5], theta: f64) -> f64 {
    p[1] + (2.0 * p[2] + (3.0 * p[3] + 4.0 * p[4] * theta) * theta) * theta
}

impl<P: LinearStrutMotions<D, S>, const D: usize, const S: usize> SegmentObserver<D, S>
    for SegmentPeaks<'_, P, D, S>
{
    fn start(&mut self, start: &Point<D, S>) {
        self.point(start);
    }

    fn segment(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>) {
        self.point(segment.end);
        self.body(segment, sample);
        self.struts(segment);
    }
}

/// The derivative in theta of the quartic `p`, as a quartic (its last coefficient 0).
#[inline]
fn derivative(p: &[f64; 5]) -> [f64; 5] {
    [p[1], 2.0 * p[2], 3.0 * p[3], 4.0 * p[4], 0.0]
}

/// Relative margin of the bounds below over the rounding of their own sums.
const BOUND_MARGIN: f64 = 1e-12;

/// An upper bound of |`p`| over [0, `theta_end`]: the sum of its terms' magnitudes there.
#[inline]
fn magnitude_bound(p: &[f64; 5], theta_end: f64) -> f64 {
    let [c0, c1, c2, c3, c4] = p.map(f64::abs);
    let t = theta_end;
    (c0 + (c1 + (c2 + (c3 + c4 * t) * t) * t) * t) * (1.0 + BOUND_MARGIN)
}

/// Whether `p` is monotone on [0, `theta_end`]: its slope's constant term outweighs the
/// bound of the slope's other terms there, so the slope cannot vanish.
#[inline]
fn is_monotone(p: &[f64; 5], theta_end: f64) -> bool {
    let [_, c1, c2, c3, c4] = p.map(f64::abs);
    let t = theta_end;
    c1 > (2.0 * c2 + (3.0 * c3 + 4.0 * c4 * t) * t) * t * (1.0 + BOUND_MARGIN)
}

/// Where the quartic `p` has extrema inside (0, `theta_end`): none if it is monotone there
/// (no sampling), else where its slope changes sign.
fn interior_extrema(p: &[f64; 5], theta_end: f64) -> impl Iterator<Item = f64> + '_ {
    (!is_monotone(p, theta_end))
        .then(|| sign_changes(move |th| slope(p, th), theta_end))
        .into_iter()
        .flatten()
}

/// Raises `peak` to |`p`| at its extrema inside (0, `theta_end`), searched only where its
/// bound there exceeds the peak and it is not monotone (the ends are raised elsewhere).
fn raise_to_extrema(peak: &mut f64, p: &[f64; 5], theta_end: f64) {
    if magnitude_bound(p, theta_end) <= *peak || is_monotone(p, theta_end) {
        return;
    }
    for theta in sign_changes(|th| slope(p, th), theta_end) {
        raise(peak, value(p, theta));
    }
}

/// Raises `peak` to |`value`|.
fn raise(peak: &mut f64, value: f64) {
    *peak = peak.max(value.abs());
}

/// The smallest and largest of a quantity seen.
#[derive(Debug, Clone, Copy)]
struct Range {
    min: f64,
    max: f64,
}

impl Range {
    fn of(a: f64, b: f64) -> Self {
        Self {
            min: a.min(b),
            max: a.max(b),
        }
    }

    fn widen(&mut self, value: f64) {
        self.min = self.min.min(value);
        self.max = self.max.max(value);
    }

    /// A range holding `p` over [0, `theta_end`] (the constant term plus or minus the bound
    /// of the others, with a margin over the rounding of `p`'s evaluation) and `ends` (the
    /// segment's end values, computed from the points rather than from `p`).
    fn bounding(p: &[f64; 5], theta_end: f64, ends: Range) -> Self {
        let [c0, c1, c2, c3, c4] = p.map(f64::abs);
        let t = theta_end;
        let others = (c1 + (c2 + (c3 + c4 * t) * t) * t) * t;
        let reach = others * (1.0 + BOUND_MARGIN) + c0 * BOUND_MARGIN;
        Self {
            min: ends.min.min(p[0] - reach),
            max: ends.max.max(p[0] + reach),
        }
    }
}

/// Where `function` of theta changes sign inside (0, `theta_end`): in each of
/// [`RATE_SAMPLES`] equal parts whose ends differ in sign (or whose far end is zero), the
/// root located to [`EXTREMUM_TOLERANCE`].
pub fn sign_changes(function: impl Fn(f64) -> f64, theta_end: f64) -> impl Iterator<Item = f64> {
    let width = theta_end / RATE_SAMPLES as f64;
    let samples = std::array::from_fn(|k| function(k as f64 * width));
    sign_changes_between(&samples, function, theta_end)
}

/// [`sign_changes`] with `function` already evaluated at the parts' ends (`samples`).
fn sign_changes_between(
    samples: &[f64; RATE_SAMPLES + 1],
    function: impl Fn(f64) -> f64,
    theta_end: f64,
) -> impl Iterator<Item = f64> {
    let width = theta_end / RATE_SAMPLES as f64;
    let mut roots = [None; RATE_SAMPLES];
    for (part, (root, ends)) in roots.iter_mut().zip(samples.windows(2)).enumerate() {
        let [value_lo, value_hi] = [ends[0], ends[1]];
        let changes = (value_lo < 0.0 && value_hi >= 0.0) || (value_lo > 0.0 && value_hi <= 0.0);
        if changes {
            let (lo, hi) = (width * part as f64, width * (part + 1) as f64);
            let sign = if value_lo < 0.0 { 1.0 } else { -1.0 };
            let bracket = Bracket {
                lo,
                hi,
                g_lo: sign * value_lo,
                g_hi: sign * value_hi,
            };
            let at = locate_root(|th| sign * function(th), bracket, EXTREMUM_TOLERANCE);
            *root = (at < theta_end).then_some(at);
        }
    }
    roots.into_iter().flatten()
}

/// Where component `i` of the interpolant has an extremum inside (0, `theta_end`): where its
/// rate changes sign.
pub fn component_extrema<const D: usize>(
    dense: &Interpolant<D>,
    i: usize,
    theta_end: f64,
) -> impl Iterator<Item = f64> + '_ {
    let component = dense.monomials(i);
    sign_changes(move |theta| slope(&component, theta), theta_end)
}

/// Where the rate of component `i` has interior extrema in (0, `theta_end`): the roots of its
/// derivative, a quadratic in theta.
fn rate_extrema<const D: usize>(
    dense: &Interpolant<D>,
    i: usize,
    theta_end: f64,
) -> [Option<f64>; 2] {
    let [_, _, c2, c3, c4] = dense.monomials(i);
    // d/dtheta of (c1 + 2 c2 th + 3 c3 th^2 + 4 c4 th^3) = 2 c2 + 6 c3 th + 12 c4 th^2.
    let (a, b, c) = (12.0 * c4, 6.0 * c3, 2.0 * c2);
    let inside = |theta: f64| (theta > 0.0 && theta < theta_end).then_some(theta);
    if a == 0.0 {
        return [if b == 0.0 { None } else { inside(-c / b) }, None];
    }
    let discriminant = b * b - 4.0 * a * c;
    if discriminant < 0.0 {
        return [None, None];
    }
    let root = discriminant.sqrt();
    // The numerically stable pair of roots.
    let q = -0.5 * (b + b.signum() * root);
    let first = q / a;
    let second = if q == 0.0 { first } else { c / q };
    [inside(first), inside(second)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three sign changes in one segment, two of them in neighbouring parts, are all found
    /// and located; a segment end is not reported as one.
    #[test]
    fn every_sign_change_inside_the_segment_is_located() {
        let cubic = |th: f64| (th - 0.2) * (th - 0.3) * (th - 0.7);
        let roots: Vec<f64> = sign_changes(cubic, 1.0).collect();
        assert_eq!(roots.len(), 3, "{roots:?}");
        for (root, exact) in roots.iter().zip([0.2, 0.3, 0.7]) {
            assert!((root - exact).abs() < 1e-8, "{roots:?}");
        }
        assert_eq!(sign_changes(|th| th - 0.8, 0.5).count(), 0);
        assert_eq!(sign_changes(|th| th - 0.5, 0.5).count(), 0);
        assert_eq!(sign_changes(|_| f64::NAN, 1.0).count(), 0);
    }
}
