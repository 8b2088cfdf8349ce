//! The fixed-step integrator a node runs once per exchange period (docs/design.md §4).
//!
//! Each step takes the relative motion measured for that instant (or nothing, if the sample
//! was lost), advances the relief-valve state over the step, and returns the strut force and
//! its slope at that instant. The relative displacement Z is integrated from dZ by the
//! trapezoid rule and re-synchronised whenever a sample carries a measured Z.

use crate::config::{ConfigError, StrutConfig};
use crate::strut::{Strut, StrutOutput};
use crate::valve::ReliefValve;

/// Relative motion of the strut at one exchange instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// Relative velocity dZ [m/s], extension positive.
    pub relative_velocity_m_s: f32,
    /// Measured relative displacement Z [m], if this sample carries one.
    pub relative_displacement_m: Option<f32>,
}

/// What happened to the input of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepInput {
    /// A finite sample was used.
    Measured,
    /// No sample, or a non-finite one: dZ was held and Z extrapolated.
    Held,
}

/// The node's damper state and its fixed-step integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamperCore {
    strut: Strut,
    valve: ReliefValve,
    step_s: f32,
    lag_blend: f32,
    relative_displacement_m: f32,
    relative_velocity_m_s: f32,
    steps: u32,
}

impl DamperCore {
    /// A core at rest (Z = 0, dZ = 0, valve closed) stepping every `step_s` seconds.
    pub fn new(config: &StrutConfig, step_s: f32) -> Result<Self, ConfigError> {
        if !(step_s.is_finite() && step_s > 0.0) {
            return Err(ConfigError::StepNotPositive);
        }
        let strut = Strut::new(config)?;
        Ok(Self {
            lag_blend: lag_blend(config, step_s),
            strut,
            valve: ReliefValve::CLOSED,
            step_s,
            relative_displacement_m: 0.0,
            relative_velocity_m_s: 0.0,
            steps: 0,
        })
    }

    /// Replaces the strut configuration between two steps, keeping the motion and valve state.
    /// On error the previous configuration stays in force.
    pub fn reconfigure(&mut self, config: &StrutConfig) -> Result<(), ConfigError> {
        self.strut = Strut::new(config)?;
        self.lag_blend = lag_blend(config, self.step_s);
        Ok(())
    }

    /// Advances one step with the sample for this instant (`None` if it was lost).
    pub fn step(&mut self, sample: Option<MotionSample>) -> (StrutOutput, StepInput) {
        let usable = sample.filter(|s| {
            s.relative_velocity_m_s.is_finite()
                && s.relative_displacement_m.is_none_or(f32::is_finite)
        });
        let input = match usable {
            Some(s) => {
                let dz = s.relative_velocity_m_s;
                self.relative_displacement_m = match s.relative_displacement_m {
                    Some(z) => z,
                    None => self.trapezoid_displacement(dz),
                };
                self.relative_velocity_m_s = dz;
                StepInput::Measured
            }
            None => {
                self.relative_displacement_m =
                    self.trapezoid_displacement(self.relative_velocity_m_s);
                StepInput::Held
            }
        };
        let dz = self.relative_velocity_m_s;
        self.valve.advance(
            &self.strut,
            self.strut.orifice_pressure_pa(dz),
            self.lag_blend,
        );
        self.steps = self.steps.wrapping_add(1);
        let mut output = self.strut.evaluate(
            self.relative_displacement_m,
            dz,
            self.valve.opening(),
            self.valve.is_open(),
        );
        if self.lag_blend < 1.0 {
            // A lagged valve does not cap the force within the step.
            output.orifice_force_limit_n = f32::INFINITY;
        }
        (output, input)
    }

    fn trapezoid_displacement(&self, new_velocity_m_s: f32) -> f32 {
        self.relative_displacement_m
            + 0.5 * (self.relative_velocity_m_s + new_velocity_m_s) * self.step_s
    }

    /// The strut and its configuration.
    pub fn strut(&self) -> &Strut {
        &self.strut
    }

    /// Relief-valve state.
    pub fn valve(&self) -> &ReliefValve {
        &self.valve
    }

    /// Current relative displacement estimate Z [m].
    pub fn relative_displacement_m(&self) -> f32 {
        self.relative_displacement_m
    }

    /// Current relative velocity dZ [m/s] (the last usable sample).
    pub fn relative_velocity_m_s(&self) -> f32 {
        self.relative_velocity_m_s
    }

    /// Number of steps taken (wraps at 2^32).
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Integrator step [s].
    pub fn step_s(&self) -> f32 {
        self.step_s
    }
}

/// `1 - exp(-T / tau)`, or 1 for an instantaneous valve.
fn lag_blend(config: &StrutConfig, step_s: f32) -> f32 {
    let tau = config.valve.time_constant_s;
    if tau > 0.0 {
        1.0 - libm::expf(-step_s / tau)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ValveDynamics;

    const STEP_S: f32 = 1.0e-3;

    fn sample(dz: f32, z: Option<f32>) -> Option<MotionSample> {
        Some(MotionSample {
            relative_velocity_m_s: dz,
            relative_displacement_m: z,
        })
    }

    #[test]
    fn ideal_core_matches_stateless_strut() {
        let config = StrutConfig::sequential(1.21147e5);
        let mut core = DamperCore::new(&config, STEP_S).unwrap();
        let strut = Strut::new(&config).unwrap();
        for i in 0..200 {
            let dz = libm::sinf(i as f32 * 0.05) * 0.5;
            let z = libm::cosf(i as f32 * 0.05) * 0.02;
            let (out, input) = core.step(sample(dz, Some(z)));
            assert_eq!(input, StepInput::Measured);
            assert_eq!(out, strut.evaluate_ideal(z, dz));
        }
        assert_eq!(core.steps(), 200);
    }

    #[test]
    fn displacement_integrates_by_trapezoid_without_measurement() {
        let mut core = DamperCore::new(&StrutConfig::constant_orifice(), STEP_S).unwrap();
        core.step(sample(0.0, Some(0.01)));
        core.step(sample(0.2, None));
        let expected = 0.01 + 0.5 * 0.2 * STEP_S;
        assert!((core.relative_displacement_m() - expected).abs() < 1e-7);
    }

    #[test]
    fn lost_sample_holds_velocity_and_extrapolates_displacement() {
        let mut core = DamperCore::new(&StrutConfig::constant_orifice(), STEP_S).unwrap();
        let (measured, _) = core.step(sample(0.1, Some(0.0)));
        let (held, input) = core.step(None);
        assert_eq!(input, StepInput::Held);
        assert!((core.relative_displacement_m() - 0.1 * STEP_S).abs() < 1e-8);
        assert!((held.force_n - measured.force_n).abs() < 0.05);
    }

    #[test]
    fn non_finite_sample_is_held_not_propagated() {
        let mut core = DamperCore::new(&StrutConfig::sequential(1.2e5), STEP_S).unwrap();
        core.step(sample(0.1, Some(0.0)));
        let (out, input) = core.step(sample(f32::NAN, Some(0.0)));
        assert_eq!(input, StepInput::Held);
        assert!(out.force_n.is_finite());
        let (out, input) = core.step(sample(0.1, Some(f32::INFINITY)));
        assert_eq!(input, StepInput::Held);
        assert!(out.force_n.is_finite());
    }

    #[test]
    fn lagged_valve_caps_force_only_after_it_opens() {
        let config = StrutConfig {
            valve: ValveDynamics {
                time_constant_s: 0.005,
                reseat_ratio: 1.0,
            },
            ..StrutConfig::sequential(1.21147e5)
        };
        let mut core = DamperCore::new(&config, STEP_S).unwrap();
        let cap = core.strut().force_cap_n();
        let (first, _) = core.step(sample(1.0, Some(0.0)));
        assert!(
            first.force_n > 2.0 * cap,
            "a slow valve lets the force overshoot"
        );
        let mut last = first;
        for _ in 0..50 {
            last = core.step(sample(1.0, Some(0.0))).0;
        }
        assert!(
            (last.force_n - cap).abs() < 1.0,
            "opened: {} vs {cap}",
            last.force_n
        );
    }

    #[test]
    fn reconfigure_rejects_bad_config_and_keeps_the_old_one() {
        let config = StrutConfig::sequential(1.2e5);
        let mut core = DamperCore::new(&config, STEP_S).unwrap();
        let bad = StrutConfig::sequential(-5.0);
        assert_eq!(
            core.reconfigure(&bad),
            Err(ConfigError::ReliefPressureNotPositive)
        );
        assert_eq!(core.strut().config(), &config);
    }

    #[test]
    fn zero_step_is_rejected() {
        assert_eq!(
            DamperCore::new(&StrutConfig::constant_orifice(), 0.0).unwrap_err(),
            ConfigError::StepNotPositive
        );
    }
}
