//! Road inputs (docs/design.md §3.4): the paper's three obstacles and harmonic excitation.

use serde::{Deserialize, Serialize};

use crate::model::iso8608::SharedRoad;
use crate::model::RoadCorner;

/// Shape of a discrete obstacle as a function of the distance `s` a wheel has travelled past
/// the obstacle's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// No obstacle: the road is flat at height 0.
    Flat,
    /// Half-round obstacle of radius R: y = sqrt(R^2 - (s - R)^2) for 0 <= s <= 2R.
    HalfRound {
        /// Radius R [m].
        radius_m: f64,
    },
    /// Sinusoidal bump: y = A sin(pi s / L) for 0 <= s <= L.
    SineBump {
        /// Height A [m].
        amplitude_m: f64,
        /// Length L [m].
        length_m: f64,
    },
    /// Steep ramp (step up): y = h min(1, s / L) for s >= 0; the road stays at h.
    Ramp {
        /// Height h [m].
        height_m: f64,
        /// Length of the rise L [m].
        length_m: f64,
    },
}

impl Obstacle {
    /// Road height [m] at distance `s_m` past the obstacle's start.
    #[inline]
    pub fn height_m(&self, s_m: f64) -> f64 {
        match *self {
            Self::Flat => 0.0,
            Self::HalfRound { radius_m } => {
                if (0.0..=2.0 * radius_m).contains(&s_m) {
                    let offset = s_m - radius_m;
                    (radius_m * radius_m - offset * offset).max(0.0).sqrt()
                } else {
                    0.0
                }
            }
            Self::SineBump {
                amplitude_m,
                length_m,
            } => {
                if (0.0..=length_m).contains(&s_m) {
                    amplitude_m * (std::f64::consts::PI * s_m / length_m).sin()
                } else {
                    0.0
                }
            }
            Self::Ramp { height_m, length_m } => {
                if s_m < 0.0 {
                    0.0
                } else {
                    height_m * (s_m / length_m).min(1.0)
                }
            }
        }
    }

    /// Slope dy/ds [-] and curvature d²y/ds² [1/m] at distance `s_m` past the obstacle's
    /// start, inside its pieces (0 where it is flat, and at its corners, where they jump). The
    /// half-round's are unbounded towards its two edges: y' = (R - s) / y, y'' = -R² / y³,
    /// finite at every s strictly inside it.
    #[inline]
    pub fn slope_and_curvature(&self, s_m: f64) -> (f64, f64) {
        match *self {
            Self::HalfRound { radius_m } if s_m > 0.0 && s_m < 2.0 * radius_m => {
                let height = self.height_m(s_m);
                if height > 0.0 {
                    (
                        (radius_m - s_m) / height,
                        -radius_m * radius_m / (height * height * height),
                    )
                } else {
                    (0.0, 0.0)
                }
            }
            Self::SineBump {
                amplitude_m,
                length_m,
            } if s_m > 0.0 && s_m < length_m => {
                let k = std::f64::consts::PI / length_m;
                let (sin, cos) = (k * s_m).sin_cos();
                (amplitude_m * k * cos, -amplitude_m * k * k * sin)
            }
            Self::Ramp { height_m, length_m } if s_m > 0.0 && s_m < length_m => {
                (height_m / length_m, 0.0)
            }
            _ => (0.0, 0.0),
        }
    }

    /// Distances past the start at which the profile's slope jumps [m].
    pub fn corners_m(&self) -> Vec<f64> {
        match *self {
            Self::Flat => Vec::new(),
            Self::HalfRound { radius_m } => vec![0.0, 2.0 * radius_m],
            Self::SineBump { length_m, .. } | Self::Ramp { length_m, .. } => vec![0.0, length_m],
        }
    }

    /// Height of the road long after the obstacle [m] (h for the ramp, else 0).
    pub fn final_height_m(&self) -> f64 {
        match *self {
            Self::Ramp { height_m, .. } => height_m,
            _ => 0.0,
        }
    }
}

/// The road under a wheel at one instant: height and its first two time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RoadMotion {
    /// Height y [m].
    pub height_m: f64,
    /// Rate y' [m/s].
    pub velocity_m_s: f64,
    /// Second rate y'' [m/s²].
    pub acceleration_m_s2: f64,
}

/// Vertical road input under the front and rear wheels as functions of time.
#[derive(Debug, Clone, PartialEq)]
pub enum RoadInput {
    /// A discrete obstacle driven over at constant speed.
    Obstacle {
        /// The obstacle.
        obstacle: Obstacle,
        /// Forward speed V [m/s].
        speed_m_s: f64,
        /// Distance of the front wheel before the obstacle at t = 0, l_i [m].
        initial_distance_m: f64,
        /// Distance between the axles, l_f + l_r [m]; the rear wheel follows this far behind.
        wheelbase_m: f64,
    },
    /// An ISO 8608 random road driven over at constant speed.
    Random {
        /// The profile.
        road: SharedRoad,
        /// Forward speed V [m/s].
        speed_m_s: f64,
        /// Distance of the front wheel before the profile's start at t = 0 [m].
        initial_distance_m: f64,
        /// Distance between the axles [m].
        wheelbase_m: f64,
    },
    /// Harmonic excitation y_f = X sin(w t); the rear wheel sees it `rear_delay_s` later.
    Harmonic {
        /// Amplitude X [m].
        amplitude_m: f64,
        /// Angular frequency w [rad/s].
        angular_frequency_rad_s: f64,
        /// Delay of the rear input, (l_f + l_r) / V [s].
        rear_delay_s: f64,
    },
}

impl RoadInput {
    /// Road height under the front wheel [m] at time `t_s`.
    #[inline]
    pub fn front_m(&self, t_s: f64) -> f64 {
        self.at_delay(t_s, 0.0)
    }

    /// Road height under the rear wheel [m] at time `t_s`.
    #[inline]
    pub fn rear_m(&self, t_s: f64) -> f64 {
        match self {
            Self::Obstacle {
                speed_m_s,
                wheelbase_m,
                ..
            }
            | Self::Random {
                speed_m_s,
                wheelbase_m,
                ..
            } => self.at_delay(t_s, wheelbase_m / speed_m_s),
            Self::Harmonic { rear_delay_s, .. } => self.at_delay(t_s, *rear_delay_s),
        }
    }

    /// The road under the front wheel at `t_s` with its rates (the base of the 1-DOF model,
    /// which has no tyre): a discrete obstacle's from its slope and curvature at speed V, a
    /// random road's from its piecewise-linear profile (no curvature), a harmonic input's
    /// analytically.
    #[inline]
    pub fn front_motion(&self, t_s: f64) -> RoadMotion {
        let height_m = self.front_m(t_s);
        let (velocity_m_s, acceleration_m_s2) = match self {
            Self::Obstacle {
                obstacle,
                speed_m_s,
                initial_distance_m,
                ..
            } => {
                let (slope, curvature) =
                    obstacle.slope_and_curvature(speed_m_s * t_s - initial_distance_m);
                (speed_m_s * slope, speed_m_s * speed_m_s * curvature)
            }
            Self::Random {
                road,
                speed_m_s,
                initial_distance_m,
                ..
            } => (
                speed_m_s * road.slope(speed_m_s * t_s - initial_distance_m),
                0.0,
            ),
            Self::Harmonic {
                amplitude_m,
                angular_frequency_rad_s: w,
                ..
            } => {
                let (sin, cos) = (w * t_s).sin_cos();
                (amplitude_m * w * cos, -amplitude_m * w * w * sin)
            }
        };
        RoadMotion {
            height_m,
            velocity_m_s,
            acceleration_m_s2,
        }
    }

    fn at_delay(&self, t_s: f64, delay_s: f64) -> f64 {
        let t = t_s - delay_s;
        match self {
            Self::Obstacle {
                obstacle,
                speed_m_s,
                initial_distance_m,
                ..
            } => obstacle.height_m(speed_m_s * t - initial_distance_m),
            Self::Random {
                road,
                speed_m_s,
                initial_distance_m,
                ..
            } => road.height_m(speed_m_s * t - initial_distance_m),
            Self::Harmonic {
                amplitude_m,
                angular_frequency_rad_s,
                ..
            } => amplitude_m * (angular_frequency_rad_s * t).sin(),
        }
    }

    /// The obstacle's corners in [0, `until_s`]: the times at which either wheel meets or
    /// leaves it, where the road's slope jumps (at a half-round's, from or to an unbounded
    /// slope), sorted. None for a harmonic input, and none for a random road: its profile is
    /// linear between samples 2 cm apart, so its slope jumps every 1.8 ms at 11 m/s, by small
    /// random steps the error control handles (stopping at each made the continuous coupling
    /// twice as slow for a 5x smaller difference, 3e-5 against 1.5e-4, from a tight run with the
    /// stops: docs/design.md §4.6).
    pub fn corner_times_s(&self, until_s: f64) -> Vec<RoadCorner> {
        match self {
            Self::Obstacle {
                speed_m_s,
                wheelbase_m,
                ..
            } => self.corners_under(&[0.0, wheelbase_m / speed_m_s], until_s),
            _ => Vec::new(),
        }
    }

    /// Whether the input is smooth between its corners: false for a random road, whose
    /// profile is linear between samples 2 cm apart (its slope jumps at every sample, and no
    /// step stops there).
    pub fn is_smooth_between_corners(&self) -> bool {
        !matches!(self, Self::Random { .. })
    }

    /// As [`Self::corner_times_s`], for the front wheel alone (the 1-DOF model's base).
    pub fn front_corner_times_s(&self, until_s: f64) -> Vec<RoadCorner> {
        self.corners_under(&[0.0], until_s)
    }

    /// The times in [0, `until_s`] at which wheels `delays_s` behind the front one meet or
    /// leave the obstacle, sorted (none for an input that is not an obstacle).
    fn corners_under(&self, delays_s: &[f64], until_s: f64) -> Vec<RoadCorner> {
        let Self::Obstacle {
            obstacle,
            speed_m_s,
            initial_distance_m,
            ..
        } = self
        else {
            return Vec::new();
        };
        let corners_m = obstacle.corners_m();
        let mut times: Vec<f64> = delays_s
            .iter()
            .flat_map(|delay_s| {
                corners_m
                    .iter()
                    .map(move |s_m| (s_m + initial_distance_m) / speed_m_s + delay_s)
            })
            .filter(|t| (0.0..=until_s).contains(t))
            .collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        times
            .into_iter()
            .map(|time_s| RoadCorner {
                time_s,
                obstacle_edge: true,
            })
            .collect()
    }

    /// Road height long after the input (for settling towards it) [m].
    pub fn final_height_m(&self) -> f64 {
        match self {
            Self::Obstacle { obstacle, .. } => obstacle.final_height_m(),
            Self::Random { .. } | Self::Harmonic { .. } => 0.0,
        }
    }
}

/// The paper's three discrete road inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Half-round obstacle, R = 0.1524 m by default.
    HalfRound,
    /// Sinusoidal bump, 0.1524 m high and 0.9144 m long by default.
    SineBump,
    /// Steep ramp (step up), 0.1524 m over 0.1524 m by default.
    Ramp,
    /// ISO 8608 random road (class, seed and length from the `[road]` parameters).
    Random,
}

impl Scenario {
    /// The paper's three discrete inputs, in its order.
    pub const ALL: [Self; 3] = [Self::HalfRound, Self::SineBump, Self::Ramp];

    /// The name used on the command line and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Self::HalfRound => "half-round",
            Self::SineBump => "sine-bump",
            Self::Ramp => "ramp",
            Self::Random => "random",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_round_peaks_at_its_radius() {
        let road = Obstacle::HalfRound { radius_m: 0.1524 };
        assert_eq!(road.height_m(0.1524), 0.1524);
        assert_eq!(road.height_m(-0.01), 0.0);
        assert_eq!(road.height_m(0.31), 0.0);
    }

    #[test]
    fn sine_bump_is_zero_outside_its_length() {
        let road = Obstacle::SineBump {
            amplitude_m: 0.1524,
            length_m: 0.9144,
        };
        assert!((road.height_m(0.4572) - 0.1524).abs() < 1e-12);
        assert_eq!(road.height_m(1.0), 0.0);
    }

    #[test]
    fn ramp_stays_at_its_height() {
        let road = Obstacle::Ramp {
            height_m: 0.1524,
            length_m: 0.1524,
        };
        assert!((road.height_m(0.0762) - 0.0762).abs() < 1e-12);
        assert_eq!(road.height_m(50.0), 0.1524);
        assert_eq!(road.final_height_m(), 0.1524);
    }

    #[test]
    fn corners_are_where_each_wheel_meets_and_leaves_the_obstacle() {
        let input = RoadInput::Obstacle {
            obstacle: Obstacle::HalfRound { radius_m: 0.5 },
            speed_m_s: 10.0,
            initial_distance_m: 1.0,
            wheelbase_m: 2.0,
        };
        let close = |corners: Vec<RoadCorner>, expected: &[f64]| {
            corners.len() == expected.len()
                && corners
                    .iter()
                    .zip(expected)
                    .all(|(c, e)| (c.time_s - e).abs() < 1e-12 && c.obstacle_edge)
        };
        assert!(close(input.corner_times_s(1.0), &[0.1, 0.2, 0.3, 0.4]));
        assert!(close(input.corner_times_s(0.25), &[0.1, 0.2]));
        let harmonic = RoadInput::Harmonic {
            amplitude_m: 0.01,
            angular_frequency_rad_s: 3.0,
            rear_delay_s: 0.1,
        };
        assert!(harmonic.corner_times_s(10.0).is_empty());
    }

    #[test]
    fn the_front_motions_rates_are_the_derivatives_of_its_height() {
        let obstacle = |obstacle| RoadInput::Obstacle {
            obstacle,
            speed_m_s: 11.11,
            initial_distance_m: 0.2524,
            wheelbase_m: 2.814,
        };
        let inputs = [
            obstacle(Obstacle::HalfRound { radius_m: 0.1524 }),
            obstacle(Obstacle::SineBump {
                amplitude_m: 0.1524,
                length_m: 0.9144,
            }),
            obstacle(Obstacle::Ramp {
                height_m: 0.1524,
                length_m: 0.1524,
            }),
            RoadInput::Harmonic {
                amplitude_m: 0.05,
                angular_frequency_rad_s: 7.0,
                rear_delay_s: 0.25,
            },
        ];
        let dt = 1e-7;
        for input in &inputs {
            // Inside each obstacle's pieces, away from its corners (0.0227 s and after).
            for t in [0.025, 0.03, 0.04, 0.06, 0.09, 0.1, 0.3] {
                let at = input.front_motion(t);
                let before = input.front_motion(t - dt);
                let after = input.front_motion(t + dt);
                let velocity = (after.height_m - before.height_m) / (2.0 * dt);
                let acceleration = (after.velocity_m_s - before.velocity_m_s) / (2.0 * dt);
                assert_eq!(at.height_m, input.front_m(t));
                assert!(
                    (at.velocity_m_s - velocity).abs() <= 1e-5 * (1.0 + velocity.abs()),
                    "{input:?} at {t}: velocity {} against {velocity}",
                    at.velocity_m_s
                );
                assert!(
                    (at.acceleration_m_s2 - acceleration).abs()
                        <= 1e-4 * (1.0 + acceleration.abs()),
                    "{input:?} at {t}: acceleration {} against {acceleration}",
                    at.acceleration_m_s2
                );
            }
        }
    }

    #[test]
    fn rear_wheel_sees_the_obstacle_one_wheelbase_later() {
        let input = RoadInput::Obstacle {
            obstacle: Obstacle::HalfRound { radius_m: 0.1524 },
            speed_m_s: 10.0,
            initial_distance_m: 0.0,
            wheelbase_m: 2.0,
        };
        let t_front = 0.1524 / 10.0;
        assert!((input.front_m(t_front) - 0.1524).abs() < 1e-9);
        assert!((input.rear_m(t_front + 0.2) - 0.1524).abs() < 1e-9);
        assert_eq!(input.rear_m(t_front), 0.0);
    }
}
