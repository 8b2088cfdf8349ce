//! The events no step may cross: a relief valve cracking open or reseating, and a strut's gas
//! column reaching its limit (bottoming out). Each is the root of an event function, negative
//! while nothing happens, located on the step's interpolant.

use damper_firmware::strut::MIN_GAS_VOLUME_FRACTION;
use damper_firmware::{DamperMode, Strut};

use super::adaptive::Interpolant;
use super::roots::{locate_root, Bracket};
use super::system::Point;
use crate::coupling::StrutMotion;
use crate::model::Plant;

/// What happens at an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// Strut `strut`'s relief valve cracks open (|P12| reached the cracking pressure).
    ReliefOpens {
        /// Strut index.
        strut: usize,
    },
    /// Strut `strut`'s relief valve reseats (|P12| fell below the reseat pressure).
    ReliefCloses {
        /// Strut index.
        strut: usize,
    },
    /// Strut `strut`'s gas column reached its limit.
    BottomsOut {
        /// Strut index.
        strut: usize,
    },
}

/// A located event: its kind and where in the step it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// What happens.
    pub kind: EventKind,
    /// Fraction of the step at which it happens, in (0, 1]; the event function is >= 0
    /// there (the root's far side, so that the new latch state starts strictly inside).
    pub theta: f64,
}

/// The event functions of one strut, in f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrutEvents {
    orifice_coefficient: f64,
    cracking_pa: f64,
    reseat_pa: f64,
    sequential: bool,
    gas_volume_m3: f64,
    rod_area_m2: f64,
}

impl StrutEvents {
    /// The event functions of `strut`.
    pub fn new(strut: &Strut) -> Self {
        let config = strut.config();
        let geometry = &config.geometry;
        Self {
            orifice_coefficient: f64::from(geometry.orifice_coefficient()),
            cracking_pa: f64::from(strut.cracking_pressure_pa()),
            reseat_pa: f64::from(strut.reseat_pressure_pa()),
            sequential: config.mode == DamperMode::Sequential,
            gas_volume_m3: f64::from(geometry.gas_volume_m3),
            rod_area_m2: f64::from(geometry.rod_area_m2),
        }
    }

    /// The relief valve's event function for a valve latched `open`: |P12| - cracking while
    /// closed, reseat - |P12| while open [Pa]; `None` for a constant orifice.
    #[inline]
    pub fn relief(&self, motion: &StrutMotion, open: bool) -> Option<f64> {
        if !self.sequential {
            return None;
        }
        let dz = motion.relative_velocity_m_s;
        let pressure = self.orifice_coefficient * dz.abs() * dz;
        Some(if open {
            self.reseat_pa - pressure.abs()
        } else {
            pressure.abs() - self.cracking_pa
        })
    }

    /// Event function `which` (0 the relief valve's, 1 the gas column's) at `motion`, the
    /// valve latched `open`; the relief valve's of a constant orifice is -infinity (never).
    #[inline]
    fn function(&self, which: usize, motion: &StrutMotion, open: bool) -> f64 {
        if which == 0 {
            self.relief(motion, open).unwrap_or(f64::NEG_INFINITY)
        } else {
            self.bottoming(motion)
        }
    }

    /// The gas column's event function: minimum volume - (V0 + Ar Z) [m^3].
    #[inline]
    pub fn bottoming(&self, motion: &StrutMotion) -> f64 {
        let minimum = self.gas_volume_m3 * f64::from(MIN_GAS_VOLUME_FRACTION);
        minimum - (self.gas_volume_m3 + self.rod_area_m2 * motion.relative_displacement_m)
    }
}

/// How closely an event is located, as a fraction of the step.
const EVENT_TOLERANCE: f64 = 1e-12;

/// The first event within the step `dense` from `start` to `end`, or `None`; `relief_open` is
/// each valve's latch state during the step.
///
/// Every event function depends on one strut's relative motion, so besides the step's end it
/// can only fire inside the step near an extremum of that strut's dZ (the valve cracking and
/// reseating within one step) or where dZ changes sign (reseating; Z at its extremum). Those
/// places are estimated from the cubic through dZ and its rate at both ends, and only there
/// is the interpolant evaluated; a step in which every dZ is monotone costs no evaluation.
pub fn first_event<P: Plant<D, S>, const D: usize, const S: usize>(
    plant: &P,
    events: &[StrutEvents; S],
    relief_open: &[bool; S],
    dense: &Interpolant<D>,
    start: &Point<D, S>,
    end: &Point<D, S>,
) -> Option<Event> {
    let motions = |theta: f64| {
        if theta >= 1.0 {
            end.motions
        } else {
            let t = dense.t0_s + theta * dense.h_s;
            plant.strut_motions(t, &dense.state(t))
        }
    };
    let values_at = |motions: &[StrutMotion; S]| -> [[f64; 2]; S] {
        let mut values = [[f64::NEG_INFINITY; 2]; S];
        for (((value, strut), motion), &open) in
            values.iter_mut().zip(events).zip(motions).zip(relief_open)
        {
            *value = [0, 1].map(|which| strut.function(which, motion, open));
        }
        values
    };
    // One event function at theta, the others not evaluated.
    let function = |strut: usize, which: usize, theta: f64| {
        let motions = motions(theta);
        match (
            events.get(strut),
            motions.get(strut),
            relief_open.get(strut),
        ) {
            (Some(events), Some(motion), Some(&open)) => events.function(which, motion, open),
            _ => f64::NEG_INFINITY,
        }
    };
    let mut candidates = candidate_thetas(plant, dense, start, end);
    let candidates = candidates.as_flattened_mut();
    // The interior places first, in order, then the step's end once (unused places are
    // infinite; every strut's end is 1, so there is a slot for it after the interior ones).
    let mut used = 0;
    for k in 0..candidates.len() {
        if candidates.get(k).is_some_and(|theta| *theta < 1.0) {
            candidates.swap(used, k);
            used += 1;
        }
    }
    if let Some(interior) = candidates.get_mut(..used) {
        interior.sort_unstable_by(f64::total_cmp);
    }
    if let Some(end) = candidates.get_mut(used) {
        *end = 1.0;
    }
    let thetas = candidates.get(..=used).unwrap_or_default();
    // The last place passed and the functions there (the start's are those of its motions).
    let mut previous = (0.0, None);
    for &theta in thetas.iter() {
        let values = values_at(&motions(theta));
        if values.iter().flatten().any(|v| *v >= 0.0) {
            let (lo, values_at_lo) = previous;
            let values_at_lo = values_at_lo.unwrap_or_else(|| values_at(&start.motions));
            return earliest_root([&values_at_lo, &values], function, [lo, theta], relief_open);
        }
        previous = (theta, Some(values));
    }
    None
}

/// Per strut: the step's end, and where its dZ may have an interior extremum or a sign change
/// (unused places are infinite).
fn candidate_thetas<P: Plant<D, S>, const D: usize, const S: usize>(
    plant: &P,
    dense: &Interpolant<D>,
    start: &Point<D, S>,
    end: &Point<D, S>,
) -> [[f64; 4]; S] {
    let mut thetas = [[f64::INFINITY; 4]; S];
    let h = dense.h_s;
    let rates0 = plant.strut_velocity_rates(start.time_s, &start.derivative);
    let rates1 = plant.strut_velocity_rates(end.time_s, &end.derivative);
    let ends = start.motions.iter().zip(&end.motions);
    for ((slots, (m0, m1)), (a0, a1)) in thetas
        .iter_mut()
        .zip(ends)
        .zip(rates0.into_iter().zip(rates1))
    {
        let [at_end, first, second, crossing] = slots;
        *at_end = 1.0;
        let (v0, v1) = (m0.relative_velocity_m_s, m1.relative_velocity_m_s);
        // Cubic Hermite v(th) = v0 H00 + h a0 H10 + v1 H01 + h a1 H11; its derivative is the
        // quadratic p + q th + r th^2 below.
        let (d0, d1) = (h * a0, h * a1);
        let p = d0;
        let q = 6.0 * (v1 - v0) - 4.0 * d0 - 2.0 * d1;
        let r = -6.0 * (v1 - v0) + 3.0 * d0 + 3.0 * d1;
        let [root1, root2] = quadratic_roots(r, q, p);
        let inside = |root: Option<f64>| root.filter(|th| *th > 0.0 && *th < 1.0);
        *first = inside(root1).unwrap_or(f64::INFINITY);
        *second = inside(root2).unwrap_or(f64::INFINITY);
        if (v0 > 0.0) != (v1 > 0.0) && v0 != v1 {
            *crossing = (v0 / (v0 - v1)).clamp(0.0, 1.0);
        }
    }
    thetas
}

/// The real roots of a th^2 + b th + c (none, one or two; a linear equation if a = 0).
fn quadratic_roots(a: f64, b: f64, c: f64) -> [Option<f64>; 2] {
    if a == 0.0 {
        [(b != 0.0).then(|| -c / b), None]
    } else {
        let discriminant = b * b - 4.0 * a * c;
        if discriminant < 0.0 {
            [None, None]
        } else {
            let q = -0.5 * (b + b.signum() * discriminant.sqrt());
            [Some(q / a), (q != 0.0).then(|| c / q)]
        }
    }
}

/// The earliest root in (lo, hi] among the event functions that are >= 0 at hi, given every
/// function's values at lo and at hi; `function(strut, which, theta)` evaluates one of them.
fn earliest_root<const S: usize>(
    [values_at_lo, values_at_hi]: [&[[f64; 2]; S]; 2],
    function: impl Fn(usize, usize, f64) -> f64,
    [lo, hi]: [f64; 2],
    relief_open: &[bool; S],
) -> Option<Event> {
    let mut best: Option<Event> = None;
    let pairs = values_at_lo.iter().zip(values_at_hi);
    for (strut, ((pair_lo, pair_hi), &open)) in pairs.zip(relief_open).enumerate() {
        for (which, (&g_lo, &g_hi)) in pair_lo.iter().zip(pair_hi).enumerate() {
            if g_hi < 0.0 {
                continue;
            }
            let bracket = Bracket { lo, hi, g_lo, g_hi };
            let root = locate_root(|th| function(strut, which, th), bracket, EVENT_TOLERANCE);
            let kind = match (which, open) {
                (0, false) => EventKind::ReliefOpens { strut },
                (0, true) => EventKind::ReliefCloses { strut },
                _ => EventKind::BottomsOut { strut },
            };
            if best.is_none_or(|b| root < b.theta) {
                best = Some(Event { kind, theta: root });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relief_function_changes_sign_at_the_cracking_pressure() {
        let strut = Strut::new(&damper_firmware::StrutConfig::sequential(6.0e5)).unwrap();
        let events = StrutEvents::new(&strut);
        let at = |dz: f64| StrutMotion {
            relative_displacement_m: 0.0,
            relative_velocity_m_s: dz,
        };
        let crack_speed = (6.0e5 / events.orifice_coefficient).sqrt();
        assert!(events.relief(&at(-0.99 * crack_speed), false).unwrap() < 0.0);
        assert!(events.relief(&at(-1.01 * crack_speed), false).unwrap() > 0.0);
        assert!(events.relief(&at(1.01 * crack_speed), true).unwrap() < 0.0);
        assert!(events.relief(&at(0.99 * crack_speed), true).unwrap() > 0.0);
        let constant = Strut::new(&damper_firmware::StrutConfig::constant_orifice()).unwrap();
        assert_eq!(StrutEvents::new(&constant).relief(&at(5.0), false), None);
    }
}
