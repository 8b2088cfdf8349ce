//! The base-excited 1-DOF system of docs/design.md §3.2 (paper Table 1).

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use super::road::RoadInput;
use super::StrutMotion;
use super::{BodyMotion, BodyStateIndices, Plant, RoadCorner};

/// 1-DOF parameters. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OneDofParams {
    /// Mass m [kg].
    pub mass_kg: f64,
    /// Spring stiffness K_s [N/m].
    pub spring_n_per_m: f64,
}

impl OneDofParams {
    /// The paper's Table 1.
    pub const PAPER: Self = Self {
        mass_kg: 65.0,
        spring_n_per_m: 4000.0,
    };

    /// Undamped natural frequency sqrt(K_s / m) [rad/s].
    pub fn natural_frequency_rad_s(&self) -> f64 {
        (self.spring_n_per_m / self.mass_kg).sqrt()
    }
}

impl Default for OneDofParams {
    fn default() -> Self {
        Self::PAPER
    }
}

/// A mass on a spring and a strut over a base that follows the road under the front wheel,
/// y(t) (harmonic for the transmissibility sweeps, an obstacle or a random road for
/// `simulate`): m x'' + K_s (x - y) + F_D(x - y, x' - y') = 0. State `[x, x']`.
#[derive(Debug, Clone, PartialEq)]
pub struct OneDof {
    /// Mass and spring.
    pub params: OneDofParams,
    /// The base's motion: the road under the front wheel.
    pub base: RoadInput,
}

impl OneDof {
    /// Over a harmonic base y = X sin(w t) (X = 0 for free motion).
    pub fn harmonic(params: OneDofParams, amplitude_m: f64, angular_frequency_rad_s: f64) -> Self {
        Self {
            params,
            base: RoadInput::Harmonic {
                amplitude_m,
                angular_frequency_rad_s,
                rear_delay_s: 0.0,
            },
        }
    }
}

impl Plant<2, 1> for OneDof {
    const STRUT_NAMES: [&'static str; 1] = ["strut"];
    const BODY_STATES: BodyStateIndices = BodyStateIndices {
        heave: 0,
        pitch: None,
        heave_velocity: 1,
    };

    #[inline]
    fn strut_motions(&self, t_s: f64, x: &SVector<f64, 2>) -> [StrutMotion; 1] {
        let base = self.base.front_motion(t_s);
        [StrutMotion {
            relative_displacement_m: x[0] - base.height_m,
            relative_velocity_m_s: x[1] - base.velocity_m_s,
        }]
    }

    #[inline]
    fn derivative(
        &self,
        _t_s: f64,
        x: &SVector<f64, 2>,
        motions: &[StrutMotion; 1],
        damper_forces_n: &[f64; 1],
    ) -> SVector<f64, 2> {
        let [motion] = motions;
        let [damper] = damper_forces_n;
        let spring = self.params.spring_n_per_m * motion.relative_displacement_m;
        SVector::<f64, 2>::new(x[1], -(spring + damper) / self.params.mass_kg)
    }

    #[inline]
    fn strut_velocity_rates(&self, t_s: f64, dx: &SVector<f64, 2>) -> [f64; 1] {
        [dx[1] - self.base.front_motion(t_s).acceleration_m_s2]
    }

    #[inline]
    fn body_motion(&self, x: &SVector<f64, 2>, dx: &SVector<f64, 2>) -> BodyMotion {
        BodyMotion {
            heave_m: x[0],
            pitch_rad: 0.0,
            heave_accel_m_s2: dx[1],
        }
    }

    fn road_corners_s(&self, until_s: f64) -> Vec<RoadCorner> {
        self.base.front_corner_times_s(until_s)
    }

    fn smooth_between_corners(&self) -> bool {
        self.base.is_smooth_between_corners()
    }

    fn final_heave_m(&self) -> f64 {
        self.base.final_height_m()
    }

    fn mechanical_energy_j(&self, t_s: f64, x: &SVector<f64, 2>) -> f64 {
        let [motion] = self.strut_motions(t_s, x);
        0.5 * self.params.mass_kg * x[1] * x[1]
            + 0.5 * self.params.spring_n_per_m * motion.relative_displacement_m.powi(2)
    }
}
