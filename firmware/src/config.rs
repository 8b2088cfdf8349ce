//! A validated configuration of one strut: damper mode, relief pressure and valve dynamics.

use core::fmt;

use crate::geometry::DamperGeometry;

/// Which force law the strut follows: the protocol's type, whose code travels as the `Mode`
/// parameter.
pub use damper_protocol::frame::param::DamperMode;

/// Finite-bandwidth relief valve: a first-order lag of the valve opening with cracking and
/// reseat pressures (hysteresis). The ideal valve of the paper is the limit
/// `time_constant_s = 0`, `reseat_ratio = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveDynamics {
    /// Time constant of the valve opening [s]; 0 means the valve follows its target at once.
    pub time_constant_s: f32,
    /// Reseat pressure as a fraction of the cracking (relief) pressure, in (0, 1].
    /// While open, the valve holds |P12| at the reseat pressure; it closes below it.
    pub reseat_ratio: f32,
}

impl ValveDynamics {
    /// The ideal valve: instantaneous, no hysteresis.
    pub const IDEAL: Self = Self {
        time_constant_s: 0.0,
        reseat_ratio: 1.0,
    };
}

impl Default for ValveDynamics {
    fn default() -> Self {
        Self::IDEAL
    }
}

/// Everything that defines one strut's force law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrutConfig {
    /// Hydraulic and gas-column parameters.
    pub geometry: DamperGeometry,
    /// Constant-orifice or sequential.
    pub mode: DamperMode,
    /// Relief (cracking) pressure (P12)_0 [Pa]; used in sequential mode.
    pub relief_pressure_pa: f32,
    /// Relief-valve dynamics; [`ValveDynamics::IDEAL`] reproduces the paper.
    pub valve: ValveDynamics,
}

impl StrutConfig {
    /// A sequential strut of the paper's geometry with the given relief pressure and an ideal valve.
    pub fn sequential(relief_pressure_pa: f32) -> Self {
        Self {
            geometry: DamperGeometry::PAPER,
            mode: DamperMode::Sequential,
            relief_pressure_pa,
            valve: ValveDynamics::IDEAL,
        }
    }

    /// A constant-orifice strut of the paper's geometry.
    pub fn constant_orifice() -> Self {
        Self {
            mode: DamperMode::ConstantOrifice,
            ..Self::sequential(f32::MAX)
        }
    }

    /// Checks every field; the error names the first one that is out of range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some((field, _)) = self.geometry.first_invalid_field() {
            return Err(ConfigError::GeometryNotPositive { field });
        }
        if self.mode == DamperMode::Sequential
            && !(self.relief_pressure_pa.is_finite() && self.relief_pressure_pa > 0.0)
        {
            return Err(ConfigError::ReliefPressureNotPositive);
        }
        if !(self.valve.time_constant_s.is_finite() && self.valve.time_constant_s >= 0.0) {
            return Err(ConfigError::ValveTimeConstantNegative);
        }
        if !(self.valve.reseat_ratio > 0.0 && self.valve.reseat_ratio <= 1.0) {
            return Err(ConfigError::ReseatRatioOutOfRange);
        }
        Ok(())
    }
}

/// Why a configuration or a step size was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigError {
    /// A geometry parameter is zero, negative or not finite.
    GeometryNotPositive {
        /// Name of the offending field of [`DamperGeometry`].
        field: &'static str,
    },
    /// The relief pressure of a sequential strut is zero, negative or not finite.
    ReliefPressureNotPositive,
    /// The valve time constant is negative or not finite.
    ValveTimeConstantNegative,
    /// The reseat ratio is outside (0, 1].
    ReseatRatioOutOfRange,
    /// The integrator step is zero, negative or not finite.
    StepNotPositive,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::GeometryNotPositive { field } => {
                write!(f, "damper geometry: {field} must be finite and > 0")
            }
            Self::ReliefPressureNotPositive => {
                f.write_str("relief pressure must be finite and > 0 Pa")
            }
            Self::ValveTimeConstantNegative => {
                f.write_str("valve time constant must be finite and >= 0 s")
            }
            Self::ReseatRatioOutOfRange => f.write_str("valve reseat ratio must be in (0, 1]"),
            Self::StepNotPositive => f.write_str("integrator step must be finite and > 0 s"),
        }
    }
}

impl core::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sequential_config_is_valid() {
        assert_eq!(StrutConfig::sequential(1.2e5).validate(), Ok(()));
        assert_eq!(StrutConfig::constant_orifice().validate(), Ok(()));
    }

    #[test]
    fn nan_relief_pressure_is_rejected() {
        let config = StrutConfig::sequential(f32::NAN);
        assert_eq!(
            config.validate(),
            Err(ConfigError::ReliefPressureNotPositive)
        );
    }

    #[test]
    fn reseat_ratio_above_one_is_rejected() {
        let config = StrutConfig {
            valve: ValveDynamics {
                time_constant_s: 0.002,
                reseat_ratio: 1.5,
            },
            ..StrutConfig::sequential(1.2e5)
        };
        assert_eq!(config.validate(), Err(ConfigError::ReseatRatioOutOfRange));
    }

    #[test]
    fn negative_time_constant_is_rejected() {
        let config = StrutConfig {
            valve: ValveDynamics {
                time_constant_s: -1.0,
                reseat_ratio: 1.0,
            },
            ..StrutConfig::sequential(1.2e5)
        };
        assert_eq!(
            config.validate(),
            Err(ConfigError::ValveTimeConstantNegative)
        );
    }

    #[test]
    fn bad_geometry_names_the_field() {
        let mut config = StrutConfig::sequential(1.2e5);
        config.geometry.rod_area_m2 = 0.0;
        assert_eq!(
            config.validate(),
            Err(ConfigError::GeometryNotPositive {
                field: "rod_area_m2"
            })
        );
    }
}
