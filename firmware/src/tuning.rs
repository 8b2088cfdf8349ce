//! The limiting pressure (P12)_0 from a tuning factor (paper eqs. 12-14, docs/design.md §3.1).

use crate::geometry::DamperGeometry;

/// The linear design point the limiting pressure is derived from: a 1-DOF system with damping
/// ratio `design_damping_ratio`, base-excited at resonance with amplitude `design_amplitude_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReliefTuning {
    /// Damping ratio xi of the linear design system [-] (paper: 0.7).
    pub design_damping_ratio: f32,
    /// Base amplitude X_r at the design point [m] (paper: 0.05).
    pub design_amplitude_m: f32,
}

impl ReliefTuning {
    /// The paper's design point: xi = 0.7, X_r = 0.05 m.
    pub const PAPER: Self = Self {
        design_damping_ratio: 0.7,
        design_amplitude_m: 0.05,
    };

    /// Sprung amplitude of the linear 1-DOF system at resonance,
    /// X_s = X_r sqrt(1 + (2 xi)^2) / (2 xi) [m].
    pub fn sprung_amplitude_at_resonance_m(&self) -> f32 {
        let two_xi = 2.0 * self.design_damping_ratio;
        self.design_amplitude_m * libm::sqrtf(1.0 + two_xi * two_xi) / two_xi
    }

    /// Limiting pressure P12_0 = tf K_s X_s / alpha [Pa] for a strut carrying a spring of
    /// stiffness `spring_stiffness_n_per_m`.
    pub fn relief_pressure_pa(
        &self,
        tuning_factor: f32,
        spring_stiffness_n_per_m: f32,
        geometry: &DamperGeometry,
    ) -> f32 {
        tuning_factor * spring_stiffness_n_per_m * self.sprung_amplitude_at_resonance_m()
            / geometry.effective_area_m2()
    }
}

impl Default for ReliefTuning {
    fn default() -> Self {
        Self::PAPER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relief_pressure(stiffness: f32) -> f32 {
        ReliefTuning::PAPER.relief_pressure_pa(1.0, stiffness, &DamperGeometry::PAPER)
    }

    fn assert_close(actual: f32, expected: f32) {
        assert!(
            ((actual - expected) / expected).abs() < 5e-5,
            "{actual} is not within 4 significant digits of {expected}"
        );
    }

    #[test]
    fn one_dof_relief_pressure_matches_design() {
        assert_close(relief_pressure(4000.0), 1.21147e5);
        let cap = relief_pressure(4000.0) * DamperGeometry::PAPER.effective_area_m2();
        assert!((cap - 245.8).abs() < 0.05, "force cap {cap}");
    }

    #[test]
    fn front_axle_relief_pressure_matches_design() {
        assert_close(relief_pressure(19960.0), 6.04524e5);
    }

    #[test]
    fn rear_axle_relief_pressure_matches_design() {
        assert_close(relief_pressure(17550.0), 5.31533e5);
    }

    #[test]
    fn relief_pressure_scales_with_tuning_factor() {
        let one = relief_pressure(4000.0);
        let half = ReliefTuning::PAPER.relief_pressure_pa(0.5, 4000.0, &DamperGeometry::PAPER);
        assert_close(half * 2.0, one);
    }
}
