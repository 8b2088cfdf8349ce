//! Validation of a configuration: every value finite and in range, named by file, key and
//! reason, and the bounds that keep a run's numbers meaningful.

use super::{Config, ConfigFileError};
use crate::model::iso8608::{LOWEST_FREQUENCY, MIN_ROAD_LENGTH_M};

/// The range of `numerics.relative_tolerance`. Looser than 1e-4 is refused: measured against
/// rtol 1e-9 (the six paper cases and a 20 s class C road), at 3e-4 a peak damper force is
/// 0.75 % off and at 1e-3 a peak heave 2.6 %, against at most 0.08 % (body peaks) and 0.15 %
/// (damper forces) at 1e-4 (docs/design.md §4.6).
pub const RELATIVE_TOLERANCE_RANGE: std::ops::RangeInclusive<f64> = 1e-12..=1e-4;

/// Most RK4 sub-steps per exchange period.
pub const MAX_SUBSTEPS_PER_EXCHANGE: u32 = 1000;

/// Largest exchange period as a share of the wheel-hop time constant 1 / omega_hop, where
/// omega_hop = sqrt((K_s + K_t) / m_u) is the plant's fastest mode (73.7 rad/s front, at the
/// paper's values): the damper force is held, linearised, over one period, so the period must
/// resolve that mode. Measured on the half-round with the sequential damper, 10 sub-steps:
/// T = 10 ms (T omega = 0.74) stays finite (peak heave 14 % off the 1 ms run), T = 20 ms
/// (1.47) diverges.
pub const MAX_EXCHANGE_PERIOD_OMEGA: f64 = 1.0;

/// Largest RK4 sub-step as a share of 1 / omega_hop. Measured as above: sub-steps of 1 ms
/// (h omega = 0.074, T = 10 ms x 10) stay finite, 2 ms (0.147) and 5 ms diverge; the limit
/// is far below RK4's own (2.8 on the imaginary axis) because the stiff damper law, not the
/// springs, sets it.
pub const MAX_SUBSTEP_OMEGA: f64 = 0.1;

/// Most exchanges in one run: an hour at 1 kHz (one CSV row each).
pub const MAX_EXCHANGES_PER_RUN: f64 = 3.6e6;

/// Largest value the node's f32 arithmetic holds.
const F32_MAX: f64 = f32::MAX as f64;

/// Builds the errors of one validation, naming its source (the file, or the command line).
struct Checker<'a> {
    source_name: &'a str,
}

impl Checker<'_> {
    fn invalid(&self, key: String, reason: String) -> ConfigFileError {
        ConfigFileError::Invalid {
            source_name: self.source_name.to_string(),
            key,
            reason,
        }
    }

    /// `section.key` must be finite and > 0.
    fn positive(&self, section: &str, key: &str, value: f64) -> Result<(), ConfigFileError> {
        if value == f64::INFINITY {
            Err(self.invalid(
                format!("{section}.{key}"),
                "is too large (above 3.4e38, the node's f32 range, or not finite)".into(),
            ))
        } else if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(
                format!("{section}.{key}"),
                format!("must be finite and > 0, got {value}"),
            ))
        }
    }

    /// A value the node computes with in f32: positive and within f32.
    fn fits_f32(&self, section: &str, key: &str, value: f64) -> Result<(), ConfigFileError> {
        if value > F32_MAX {
            Err(self.invalid(
                format!("{section}.{key}"),
                format!(
                    "is too large for the node's f32 arithmetic (at most 3.4e38), got {value:e}"
                ),
            ))
        } else {
            self.positive(section, key, value)
        }
    }
}

impl Config {
    /// Checks every value; `source_name` names the file in the error.
    pub fn validate(&self, source_name: &str) -> Result<(), ConfigFileError> {
        let check = Checker { source_name };
        self.validate_vehicle(&check)?;
        self.validate_relief(&check)?;
        self.validate_road(&check)?;
        self.validate_numerics(&check)
    }

    /// The half-car, the 1-DOF system and the damper geometry.
    fn validate_vehicle(&self, check: &Checker<'_>) -> Result<(), ConfigFileError> {
        for (key, value) in self.half_car.fields() {
            check.positive("half_car", key, value)?;
        }
        check.positive("one_dof", "mass_kg", self.one_dof.mass_kg)?;
        check.positive("one_dof", "spring_n_per_m", self.one_dof.spring_n_per_m)?;
        if let Some((key, value)) = self.damper.first_invalid_field() {
            check.positive("damper", key, f64::from(value))?;
        }
        self.check_damper_consistency(check)?;
        Ok(())
    }

    /// The relief setting and valve, and the relief pressure it gives on every axle.
    fn validate_relief(&self, check: &Checker<'_>) -> Result<(), ConfigFileError> {
        let r = &self.relief;
        check.fits_f32("relief", "tuning_factor", r.tuning_factor)?;
        check.fits_f32("relief", "design_damping_ratio", r.design_damping_ratio)?;
        check.fits_f32("relief", "design_amplitude_m", r.design_amplitude_m)?;
        if let Some(p) = r.relief_pressure_pa {
            check.fits_f32("relief", "relief_pressure_pa", p)?;
        }
        for spring in [
            self.half_car.front_spring_n_per_m,
            self.half_car.rear_spring_n_per_m,
            self.one_dof.spring_n_per_m,
        ] {
            let pressure = self.relief_pressure_pa(spring);
            if !(pressure.is_finite() && pressure > 0.0 && pressure <= F32_MAX) {
                return Err(check.invalid(
                    "relief.tuning_factor".into(),
                    format!(
                        "gives a relief pressure of {pressure:e} Pa for a {spring} N/m spring, \
                         outside the node's f32 range: lower tf or the design values"
                    ),
                ));
            }
        }
        if !(r.valve_time_constant_s.is_finite() && r.valve_time_constant_s >= 0.0) {
            return Err(check.invalid(
                "relief.valve_time_constant_s".into(),
                format!("must be finite and >= 0, got {}", r.valve_time_constant_s),
            ));
        }
        if !(r.valve_reseat_ratio > 0.0 && r.valve_reseat_ratio <= 1.0) {
            return Err(check.invalid(
                "relief.valve_reseat_ratio".into(),
                format!("must be in (0, 1], got {}", r.valve_reseat_ratio),
            ));
        }
        Ok(())
    }

    /// The road inputs.
    fn validate_road(&self, check: &Checker<'_>) -> Result<(), ConfigFileError> {
        let road = &self.road;
        check.positive("road", "half_round_radius_m", road.half_round_radius_m)?;
        check.positive("road", "sine_bump_height_m", road.sine_bump_height_m)?;
        check.positive("road", "sine_bump_length_m", road.sine_bump_length_m)?;
        check.positive("road", "ramp_height_m", road.ramp_height_m)?;
        check.positive("road", "ramp_length_m", road.ramp_length_m)?;
        check.positive("road", "speed_m_s", road.speed_m_s)?;
        check.positive("road", "harmonic_amplitude_m", road.harmonic_amplitude_m)?;
        let length_m = road.random_length_m;
        if !(MIN_ROAD_LENGTH_M..=100_000.0).contains(&length_m) {
            return Err(check.invalid(
                "road.random_length_m".into(),
                format!(
                    "must be {MIN_ROAD_LENGTH_M:.1} m (one wavelength of the standard's lowest \
                     frequency, {LOWEST_FREQUENCY} cycles/m) to 100000 m, got {length_m:?}"
                ),
            ));
        }
        if !(road.initial_distance_m.is_finite() && road.initial_distance_m >= 0.0) {
            return Err(check.invalid(
                "road.initial_distance_m".into(),
                format!("must be finite and >= 0, got {}", road.initial_distance_m),
            ));
        }
        Ok(())
    }

    /// The step sizes, against the plant's fastest mode.
    fn validate_numerics(&self, check: &Checker<'_>) -> Result<(), ConfigFileError> {
        check.positive(
            "numerics",
            "exchange_period_s",
            self.numerics.exchange_period_s,
        )?;
        let substeps = self.numerics.substeps_per_exchange;
        if !(1..=MAX_SUBSTEPS_PER_EXCHANGE).contains(&substeps) {
            return Err(check.invalid(
                "numerics.substeps_per_exchange".into(),
                format!("must be 1 to {MAX_SUBSTEPS_PER_EXCHANGE}, got {substeps}"),
            ));
        }
        let tolerance = self.numerics.relative_tolerance;
        if !RELATIVE_TOLERANCE_RANGE.contains(&tolerance) {
            return Err(check.invalid(
                "numerics.relative_tolerance".into(),
                format!(
                    "must be {:e} to {:e}, got {tolerance}",
                    RELATIVE_TOLERANCE_RANGE.start(),
                    RELATIVE_TOLERANCE_RANGE.end()
                ),
            ));
        }
        let omega = self.wheel_hop_rad_s();
        let period = self.numerics.exchange_period_s;
        if period * omega > MAX_EXCHANGE_PERIOD_OMEGA {
            return Err(check.invalid(
                "numerics.exchange_period_s".into(),
                format!(
                    "must be at most {:.4} s (1 / the wheel-hop frequency {omega:.1} rad/s: \
                     the held damper force cannot follow that mode beyond it), got {period}",
                    MAX_EXCHANGE_PERIOD_OMEGA / omega
                ),
            ));
        }
        let substep = period / f64::from(substeps);
        if substep * omega > MAX_SUBSTEP_OMEGA {
            return Err(check.invalid(
                "numerics.substeps_per_exchange".into(),
                format!(
                    "gives RK4 sub-steps of {substep} s, above the stable {:.6} s \
                     (0.1 / the wheel-hop frequency {omega:.1} rad/s): use at least {} sub-steps",
                    MAX_SUBSTEP_OMEGA / omega,
                    (period * omega / MAX_SUBSTEP_OMEGA).ceil()
                ),
            ));
        }
        Ok(())
    }

    /// The plant's fastest mode [rad/s]: the wheel hop sqrt((K_s + K_t) / m_u) of the stiffer
    /// axle (the 1-DOF system's sqrt(k / m) is far slower).
    pub fn wheel_hop_rad_s(&self) -> f64 {
        let h = &self.half_car;
        let front =
            ((h.front_spring_n_per_m + h.front_tyre_n_per_m) / h.front_unsprung_mass_kg).sqrt();
        let rear = ((h.rear_spring_n_per_m + h.rear_tyre_n_per_m) / h.rear_unsprung_mass_kg).sqrt();
        let one_dof = (self.one_dof.spring_n_per_m / self.one_dof.mass_kg).sqrt();
        front.max(rear).max(one_dof)
    }

    /// Checks that a run of `duration_s` at this exchange period stays within
    /// [`MAX_EXCHANGES_PER_RUN`] exchanges (rows of its CSV).
    pub fn check_run_size(
        &self,
        duration_s: f64,
        source_name: &str,
    ) -> Result<(), ConfigFileError> {
        let exchanges = duration_s / self.numerics.exchange_period_s;
        if exchanges > MAX_EXCHANGES_PER_RUN {
            return Err(ConfigFileError::Invalid {
                source_name: source_name.to_string(),
                key: "numerics.exchange_period_s".into(),
                reason: format!(
                    "of {} s over {duration_s} s makes {exchanges:.3e} exchanges (CSV rows), more than \
                     {MAX_EXCHANGES_PER_RUN:.1e} (an hour at 1 kHz): lengthen the period or shorten the run",
                    self.numerics.exchange_period_s
                ),
            });
        }
        Ok(())
    }

    /// The damper's values that are positive one by one but not together.
    fn check_damper_consistency(&self, check: &Checker<'_>) -> Result<(), ConfigFileError> {
        let d = &self.damper;
        if d.rod_area_m2 >= d.piston_area_m2 {
            return Err(check.invalid(
                "damper.rod_area_m2".into(),
                format!(
                    "must be below damper.piston_area_m2 ({} m^2), got {}",
                    d.piston_area_m2, d.rod_area_m2
                ),
            ));
        }
        for (key, value) in [
            (
                "piston_discharge_coefficient",
                d.piston_discharge_coefficient,
            ),
            ("base_discharge_coefficient", d.base_discharge_coefficient),
        ] {
            if value > 1.0 {
                return Err(check.invalid(
                    format!("damper.{key}"),
                    format!("must be in (0, 1] (a discharge coefficient), got {value}"),
                ));
            }
        }
        let count = d.piston_orifice_count;
        if count.fract() != 0.0 || count < 1.0 {
            return Err(check.invalid(
                "damper.piston_orifice_count".into(),
                format!("must be a whole number >= 1, got {count}"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_mass_is_rejected_with_file_and_key() {
        let mut config = Config::default();
        config.half_car.sprung_mass_kg = -240.0;
        let err = config.validate("car.toml").unwrap_err().to_string();
        assert_eq!(
            err,
            "config car.toml: half_car.sprung_mass_kg must be finite and > 0, got -240"
        );
    }

    fn rejected(edit: impl FnOnce(&mut Config)) -> String {
        let mut config = Config::default();
        edit(&mut config);
        config.validate("car.toml").unwrap_err().to_string()
    }

    #[test]
    fn inconsistent_or_unrepresentable_values_are_named() {
        type Edit = Box<dyn FnOnce(&mut Config)>;
        let cases: [(&str, Edit); 8] = [
            (
                "damper.rod_area_m2 must be below",
                Box::new(|c| c.damper.rod_area_m2 = 3e-3),
            ),
            (
                "piston_discharge_coefficient must be in (0, 1]",
                Box::new(|c| c.damper.piston_discharge_coefficient = 5.0),
            ),
            (
                "piston_orifice_count must be a whole number",
                Box::new(|c| c.damper.piston_orifice_count = 0.5),
            ),
            (
                "tuning_factor is too large for the node's f32",
                Box::new(|c| c.relief.tuning_factor = 1e308),
            ),
            (
                "relief_pressure_pa is too large for the node's f32",
                Box::new(|c| c.relief.relief_pressure_pa = Some(1e40)),
            ),
            (
                "exchange_period_s must be at most 0.0136 s",
                Box::new(|c| c.numerics.exchange_period_s = 100.0),
            ),
            (
                "use at least 8 sub-steps",
                Box::new(|c| {
                    c.numerics.exchange_period_s = 0.01;
                    c.numerics.substeps_per_exchange = 1;
                }),
            ),
            (
                "must be 1 to 1000, got 1000000000",
                Box::new(|c| c.numerics.substeps_per_exchange = 1_000_000_000),
            ),
        ];
        for (expected, edit) in cases {
            let err = rejected(edit);
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
            assert!(err.starts_with("config car.toml: "), "{err}");
        }
    }

    #[test]
    fn a_run_longer_than_an_hour_at_1_khz_is_refused_and_the_default_is_not() {
        let mut config = Config::default();
        config.check_run_size(3600.0, "defaults").unwrap();
        config.numerics.exchange_period_s = 1e-9;
        config.numerics.substeps_per_exchange = 1;
        let err = config
            .check_run_size(10.0, "car.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("1.000e10 exchanges"), "{err}");
    }
}
