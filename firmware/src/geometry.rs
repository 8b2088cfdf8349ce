//! Hydraulic and gas-column parameters of one damper (paper Table 1) and the constants the
//! force law is built from (docs/design.md §3.1).

/// Physical parameters of one hydropneumatic damper. SI units throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DamperGeometry {
    /// Mass density of the hydraulic fluid, rho [kg/m^3].
    pub fluid_density_kg_m3: f32,
    /// Piston area A_p [m^2].
    pub piston_area_m2: f32,
    /// Piston-rod area A_r [m^2].
    pub rod_area_m2: f32,
    /// Area of one piston orifice A_n1 [m^2].
    pub piston_orifice_area_m2: f32,
    /// Area of the base orifice A_n2 [m^2].
    pub base_orifice_area_m2: f32,
    /// Discharge coefficient of the piston orifices C_d1 [-].
    pub piston_discharge_coefficient: f32,
    /// Discharge coefficient of the base orifice C_d2 [-].
    pub base_discharge_coefficient: f32,
    /// Number of piston orifices n [-].
    pub piston_orifice_count: f32,
    /// Gas pressure at static equilibrium P_0 [Pa].
    pub gas_pressure_pa: f32,
    /// Gas volume at static equilibrium V_0 [m^3].
    pub gas_volume_m3: f32,
    /// Polytropic index of the gas nu [-].
    pub polytropic_index: f32,
}

impl DamperGeometry {
    /// The damper of the paper's Table 1.
    pub const PAPER: Self = Self {
        fluid_density_kg_m3: 797.0,
        piston_area_m2: 2.0268e-3,
        rod_area_m2: 1.2667e-4,
        piston_orifice_area_m2: 1.35e-5,
        base_orifice_area_m2: 1.35e-5,
        piston_discharge_coefficient: 0.7,
        base_discharge_coefficient: 0.7,
        piston_orifice_count: 2.0,
        gas_pressure_pa: 13.7e5,
        gas_volume_m3: 1.9e-4,
        polytropic_index: 1.4,
    };

    /// Orifice coefficient K_o = rho / (2 n^2 Cd1^2) (Ap/An1)^2, so that P12 = K_o |dZ| dZ
    /// [Pa s^2/m^2].
    pub fn orifice_coefficient(&self) -> f32 {
        let n = self.piston_orifice_count;
        let cd1 = self.piston_discharge_coefficient;
        let area_ratio = self.piston_area_m2 / self.piston_orifice_area_m2;
        self.fluid_density_kg_m3 / (2.0 * n * n * cd1 * cd1) * area_ratio * area_ratio
    }

    /// Pressure ratio lambda = P32 / P12 (paper eq. 6) [-].
    pub fn pressure_ratio(&self) -> f32 {
        let n = self.piston_orifice_count;
        let cd1 = self.piston_discharge_coefficient;
        let cd2 = self.base_discharge_coefficient;
        let rod_ratio = self.rod_area_m2 / self.base_orifice_area_m2;
        let piston_ratio = self.piston_area_m2 / self.piston_orifice_area_m2;
        (rod_ratio * rod_ratio / (cd2 * cd2)) / (piston_ratio * piston_ratio / (n * n * cd1 * cd1))
    }

    /// Effective area alpha = A_p + lambda A_r, so that F_d = alpha P12 [m^2].
    pub fn effective_area_m2(&self) -> f32 {
        self.piston_area_m2 + self.pressure_ratio() * self.rod_area_m2
    }

    /// Linear stiffness of the gas column at Z = 0, nu P0 Ar^2 / V0 [N/m].
    pub fn gas_stiffness_at_rest_n_per_m(&self) -> f32 {
        self.polytropic_index * self.gas_pressure_pa * self.rod_area_m2 * self.rod_area_m2
            / self.gas_volume_m3
    }

    /// The parameter that is not strictly positive and finite, if any.
    pub fn first_invalid_field(&self) -> Option<(&'static str, f32)> {
        let fields = [
            ("fluid_density_kg_m3", self.fluid_density_kg_m3),
            ("piston_area_m2", self.piston_area_m2),
            ("rod_area_m2", self.rod_area_m2),
            ("piston_orifice_area_m2", self.piston_orifice_area_m2),
            ("base_orifice_area_m2", self.base_orifice_area_m2),
            (
                "piston_discharge_coefficient",
                self.piston_discharge_coefficient,
            ),
            (
                "base_discharge_coefficient",
                self.base_discharge_coefficient,
            ),
            ("piston_orifice_count", self.piston_orifice_count),
            ("gas_pressure_pa", self.gas_pressure_pa),
            ("gas_volume_m3", self.gas_volume_m3),
            ("polytropic_index", self.polytropic_index),
        ];
        fields
            .into_iter()
            .find(|(_, value)| !(value.is_finite() && *value > 0.0))
    }
}

impl Default for DamperGeometry {
    fn default() -> Self {
        Self::PAPER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(actual: f32, expected: f32, relative: f32) {
        assert!(
            ((actual - expected) / expected).abs() < relative,
            "{actual} is not within {relative} of {expected}"
        );
    }

    #[test]
    fn paper_orifice_coefficient_matches_design() {
        assert_close(DamperGeometry::PAPER.orifice_coefficient(), 4.5828e6, 5e-5);
    }

    #[test]
    fn paper_pressure_ratio_matches_design() {
        assert_close(DamperGeometry::PAPER.pressure_ratio(), 0.015624, 5e-5);
    }

    #[test]
    fn paper_effective_area_matches_design() {
        assert_close(DamperGeometry::PAPER.effective_area_m2(), 2.02878e-3, 5e-5);
        let g = DamperGeometry::PAPER;
        assert_close(
            g.effective_area_m2() * g.orifice_coefficient(),
            9297.4,
            5e-5,
        );
    }

    #[test]
    fn paper_gas_stiffness_matches_design() {
        assert_close(
            DamperGeometry::PAPER.gas_stiffness_at_rest_n_per_m(),
            161.97,
            5e-5,
        );
    }

    #[test]
    fn non_positive_field_is_named() {
        let geometry = DamperGeometry {
            gas_volume_m3: -1.0,
            ..DamperGeometry::PAPER
        };
        assert_eq!(
            geometry.first_invalid_field(),
            Some(("gas_volume_m3", -1.0))
        );
        assert_eq!(DamperGeometry::PAPER.first_invalid_field(), None);
    }
}
