//! The 4-DOF half-car of docs/design.md §3.3 (paper eqs. 15-18, corrected).

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use super::StrutMotion;
use super::{BodyMotion, BodyStateIndices, LinearStrutMotions, Plant, RoadCorner};
use crate::model::road::RoadInput;

/// Half-car parameters (paper Table 2). SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HalfCarParams {
    /// Sprung mass m_s [kg].
    pub sprung_mass_kg: f64,
    /// Pitch inertia I_p [kg m^2].
    pub pitch_inertia_kg_m2: f64,
    /// Front unsprung mass m_uf [kg].
    pub front_unsprung_mass_kg: f64,
    /// Rear unsprung mass m_ur [kg].
    pub rear_unsprung_mass_kg: f64,
    /// Front suspension spring K_sf [N/m].
    pub front_spring_n_per_m: f64,
    /// Rear suspension spring K_sr [N/m].
    pub rear_spring_n_per_m: f64,
    /// Front tyre stiffness K_tf [N/m].
    pub front_tyre_n_per_m: f64,
    /// Rear tyre stiffness K_tr [N/m].
    pub rear_tyre_n_per_m: f64,
    /// Distance from the C.G. to the front axle l_f [m].
    pub cg_to_front_axle_m: f64,
    /// Distance from the C.G. to the rear axle l_r [m].
    pub cg_to_rear_axle_m: f64,
}

impl HalfCarParams {
    /// The paper's Table 2.
    pub const PAPER: Self = Self {
        sprung_mass_kg: 240.0,
        pitch_inertia_kg_m2: 1230.0,
        front_unsprung_mass_kg: 36.0,
        rear_unsprung_mass_kg: 35.5,
        front_spring_n_per_m: 19960.0,
        rear_spring_n_per_m: 17550.0,
        front_tyre_n_per_m: 175500.0,
        rear_tyre_n_per_m: 175500.0,
        cg_to_front_axle_m: 1.011,
        cg_to_rear_axle_m: 1.803,
    };

    /// l_f + l_r [m].
    pub fn wheelbase_m(&self) -> f64 {
        self.cg_to_front_axle_m + self.cg_to_rear_axle_m
    }

    /// Every field with its name, for validation.
    pub fn fields(&self) -> [(&'static str, f64); 10] {
        [
            ("sprung_mass_kg", self.sprung_mass_kg),
            ("pitch_inertia_kg_m2", self.pitch_inertia_kg_m2),
            ("front_unsprung_mass_kg", self.front_unsprung_mass_kg),
            ("rear_unsprung_mass_kg", self.rear_unsprung_mass_kg),
            ("front_spring_n_per_m", self.front_spring_n_per_m),
            ("rear_spring_n_per_m", self.rear_spring_n_per_m),
            ("front_tyre_n_per_m", self.front_tyre_n_per_m),
            ("rear_tyre_n_per_m", self.rear_tyre_n_per_m),
            ("cg_to_front_axle_m", self.cg_to_front_axle_m),
            ("cg_to_rear_axle_m", self.cg_to_rear_axle_m),
        ]
    }
}

impl Default for HalfCarParams {
    fn default() -> Self {
        Self::PAPER
    }
}

/// Index of each state in the half-car state vector
/// `[x, theta, x_uf, x_ur, x', theta', x_uf', x_ur']`.
pub mod state {
    /// Heave of the C.G. [m].
    pub const HEAVE: usize = 0;
    /// Pitch [rad], front up positive.
    pub const PITCH: usize = 1;
    /// Front unsprung mass [m].
    pub const FRONT_WHEEL: usize = 2;
    /// Rear unsprung mass [m].
    pub const REAR_WHEEL: usize = 3;
    /// Offset from a position to its velocity.
    pub const VELOCITY: usize = 4;
}

/// The half-car driven by a road input. Displacements from static equilibrium.
#[derive(Debug, Clone, PartialEq)]
pub struct HalfCar {
    params: HalfCarParams,
    road: RoadInput,
    /// 1/m_s, 1/I_p, 1/m_uf, 1/m_ur: the right-hand side multiplies instead of dividing.
    inverse_inertias: [f64; 4],
}

impl HalfCar {
    /// The half-car with `params` over `road`.
    pub fn new(params: HalfCarParams, road: RoadInput) -> Self {
        Self {
            params,
            road,
            inverse_inertias: [
                params.sprung_mass_kg.recip(),
                params.pitch_inertia_kg_m2.recip(),
                params.front_unsprung_mass_kg.recip(),
                params.rear_unsprung_mass_kg.recip(),
            ],
        }
    }

    /// Vehicle parameters.
    pub fn params(&self) -> &HalfCarParams {
        &self.params
    }

    /// Road under the wheels.
    pub fn road(&self) -> &RoadInput {
        &self.road
    }
}

/// Index of the front strut.
pub const FRONT: usize = 0;
/// Index of the rear strut.
pub const REAR: usize = 1;

impl Plant<8, 2> for HalfCar {
    const STRUT_NAMES: [&'static str; 2] = ["front", "rear"];
    const BODY_STATES: BodyStateIndices = BodyStateIndices {
        heave: state::HEAVE,
        pitch: Some(state::PITCH),
        heave_velocity: state::HEAVE + state::VELOCITY,
    };

    #[inline]
    fn strut_motions(&self, _t_s: f64, x: &SVector<f64, 8>) -> [StrutMotion; 2] {
        let (lf, lr) = (
            self.params.cg_to_front_axle_m,
            self.params.cg_to_rear_axle_m,
        );
        let v = state::VELOCITY;
        [
            StrutMotion {
                relative_displacement_m: x[0] + lf * x[1] - x[2],
                relative_velocity_m_s: x[v] + lf * x[v + 1] - x[v + 2],
            },
            StrutMotion {
                relative_displacement_m: x[0] - lr * x[1] - x[3],
                relative_velocity_m_s: x[v] - lr * x[v + 1] - x[v + 3],
            },
        ]
    }

    #[inline]
    fn derivative(
        &self,
        t_s: f64,
        x: &SVector<f64, 8>,
        motions: &[StrutMotion; 2],
        damper_forces_n: &[f64; 2],
    ) -> SVector<f64, 8> {
        let p = &self.params;
        let front = p.front_spring_n_per_m * motions[FRONT].relative_displacement_m
            + damper_forces_n[FRONT];
        let rear =
            p.rear_spring_n_per_m * motions[REAR].relative_displacement_m + damper_forces_n[REAR];
        let front_tyre = p.front_tyre_n_per_m * (x[2] - self.road.front_m(t_s));
        let rear_tyre = p.rear_tyre_n_per_m * (x[3] - self.road.rear_m(t_s));
        let [inv_sprung, inv_pitch, inv_front, inv_rear] = self.inverse_inertias;
        SVector::<f64, 8>::from([
            x[4],
            x[5],
            x[6],
            x[7],
            (-front - rear) * inv_sprung,
            (-p.cg_to_front_axle_m * front + p.cg_to_rear_axle_m * rear) * inv_pitch,
            (front - front_tyre) * inv_front,
            (rear - rear_tyre) * inv_rear,
        ])
    }

    #[inline]
    fn strut_velocity_rates(&self, _t_s: f64, dx: &SVector<f64, 8>) -> [f64; 2] {
        let (lf, lr) = (
            self.params.cg_to_front_axle_m,
            self.params.cg_to_rear_axle_m,
        );
        let v = state::VELOCITY;
        [
            dx[v] + lf * dx[v + 1] - dx[v + 2],
            dx[v] - lr * dx[v + 1] - dx[v + 3],
        ]
    }

    #[inline]
    fn body_motion(&self, x: &SVector<f64, 8>, dx: &SVector<f64, 8>) -> BodyMotion {
        BodyMotion {
            heave_m: x[state::HEAVE],
            pitch_rad: x[state::PITCH],
            heave_accel_m_s2: dx[state::HEAVE + state::VELOCITY],
        }
    }

    fn road_corners_s(&self, until_s: f64) -> Vec<RoadCorner> {
        self.road.corner_times_s(until_s)
    }

    fn smooth_between_corners(&self) -> bool {
        self.road.is_smooth_between_corners()
    }

    fn final_heave_m(&self) -> f64 {
        self.road.final_height_m()
    }

    fn mechanical_energy_j(&self, t_s: f64, x: &SVector<f64, 8>) -> f64 {
        let p = &self.params;
        let [front, rear] = self.strut_motions(t_s, x);
        let kinetic = 0.5
            * (p.sprung_mass_kg * x[4] * x[4]
                + p.pitch_inertia_kg_m2 * x[5] * x[5]
                + p.front_unsprung_mass_kg * x[6] * x[6]
                + p.rear_unsprung_mass_kg * x[7] * x[7]);
        let tyre_f = x[2] - self.road.front_m(t_s);
        let tyre_r = x[3] - self.road.rear_m(t_s);
        let springs = 0.5
            * (p.front_spring_n_per_m * front.relative_displacement_m.powi(2)
                + p.rear_spring_n_per_m * rear.relative_displacement_m.powi(2)
                + p.front_tyre_n_per_m * tyre_f * tyre_f
                + p.rear_tyre_n_per_m * tyre_r * tyre_r);
        kinetic + springs
    }
}

/// Z and dZ of each strut are the body's and the wheel's positions and velocities combined
/// with the axle distances: linear in the state, no road term.
impl LinearStrutMotions<8, 2> for HalfCar {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::road::{Obstacle, RoadInput};

    /// The promise of [`LinearStrutMotions`]: the struts' motions of a combination of states
    /// are that combination of their motions, at any time (the road does not enter).
    #[test]
    fn strut_motions_are_linear_in_the_state_and_free_of_time() {
        let plant = HalfCar::new(
            HalfCarParams::default(),
            RoadInput::Obstacle {
                obstacle: Obstacle::HalfRound { radius_m: 0.1524 },
                speed_m_s: 11.11,
                initial_distance_m: 0.2524,
                wheelbase_m: 2.814,
            },
        );
        let a = SVector::<f64, 8>::from([0.1, -0.02, 0.03, 0.05, 1.0, 0.3, -2.0, 0.7]);
        let b = SVector::<f64, 8>::from([-0.4, 0.01, 0.2, -0.1, 0.5, -0.6, 1.5, 0.2]);
        let combined = plant.strut_motions(0.123, &(a * 2.5 - b * 0.75));
        let (ma, mb) = (plant.strut_motions(0.5, &a), plant.strut_motions(4.0, &b));
        for ((c, a), b) in combined.iter().zip(&ma).zip(&mb) {
            let z = 2.5 * a.relative_displacement_m - 0.75 * b.relative_displacement_m;
            let dz = 2.5 * a.relative_velocity_m_s - 0.75 * b.relative_velocity_m_s;
            assert!((c.relative_displacement_m - z).abs() < 1e-15, "{c:?}");
            assert!((c.relative_velocity_m_s - dz).abs() < 1e-15, "{c:?}");
        }
    }
}
