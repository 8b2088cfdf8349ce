//! The relief-valve opening: a latch with cracking/reseat hysteresis and a first-order lag.

use crate::strut::Strut;

/// State of the relief valve of one strut.
///
/// The valve latches open when |P12| reaches the cracking pressure and closes when |P12| falls
/// below the reseat pressure. Its opening `u` follows the latch with a first-order lag,
/// `u_k = u_{k-1} + (target - u_{k-1}) (1 - exp(-T / tau))`, exact for a target held over the
/// step. With tau = 0 and reseat = cracking it is the paper's ideal valve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReliefValve {
    latched_open: bool,
    opening: f32,
}

impl ReliefValve {
    /// A closed valve.
    pub const CLOSED: Self = Self {
        latched_open: false,
        opening: 0.0,
    };

    /// Opening fraction in [0, 1].
    pub fn opening(&self) -> f32 {
        self.opening
    }

    /// Whether the valve is latched open (its target is fully open).
    pub fn is_open(&self) -> bool {
        self.latched_open
    }

    /// Advances the valve over one step in which the orifice pressure is `pressure_pa`.
    /// `lag_blend` is `1 - exp(-T / tau)` (1 for an instantaneous valve).
    pub fn advance(&mut self, strut: &Strut, pressure_pa: f32, lag_blend: f32) {
        let magnitude = pressure_pa.abs();
        if magnitude >= strut.cracking_pressure_pa() {
            self.latched_open = true;
        } else if magnitude < strut.reseat_pressure_pa() {
            self.latched_open = false;
        }
        let target = if self.latched_open { 1.0 } else { 0.0 };
        self.opening = (self.opening + (target - self.opening) * lag_blend).clamp(0.0, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{StrutConfig, ValveDynamics};

    fn strut_with_reseat(reseat_ratio: f32) -> Strut {
        Strut::new(&StrutConfig {
            valve: ValveDynamics {
                time_constant_s: 0.002,
                reseat_ratio,
            },
            ..StrutConfig::sequential(1.0e5)
        })
        .unwrap()
    }

    #[test]
    fn instantaneous_valve_follows_the_cracking_pressure() {
        let strut = strut_with_reseat(1.0);
        let mut valve = ReliefValve::CLOSED;
        valve.advance(&strut, 1.0e5, 1.0);
        assert_eq!(valve.opening(), 1.0);
        valve.advance(&strut, 0.99e5, 1.0);
        assert_eq!(valve.opening(), 0.0);
    }

    #[test]
    fn hysteresis_keeps_valve_open_between_reseat_and_cracking() {
        let strut = strut_with_reseat(0.8);
        let mut valve = ReliefValve::CLOSED;
        valve.advance(&strut, -0.9e5, 1.0);
        assert!(!valve.is_open(), "below cracking: stays closed");
        valve.advance(&strut, -1.1e5, 1.0);
        assert!(valve.is_open());
        valve.advance(&strut, 0.85e5, 1.0);
        assert!(valve.is_open(), "above reseat: stays open");
        valve.advance(&strut, 0.75e5, 1.0);
        assert!(!valve.is_open());
    }

    #[test]
    fn lagged_valve_opens_exponentially() {
        let strut = strut_with_reseat(1.0);
        let mut valve = ReliefValve::CLOSED;
        let blend = 1.0 - libm::expf(-0.5);
        valve.advance(&strut, 2.0e5, blend);
        assert!((valve.opening() - blend).abs() < 1e-6);
        valve.advance(&strut, 2.0e5, blend);
        assert!((valve.opening() - (1.0 - libm::expf(-1.0))).abs() < 1e-6);
    }
}
