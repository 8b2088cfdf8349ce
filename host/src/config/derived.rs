//! What a configuration gives the runs: the couplings and step sizes, the relief setting and
//! the one derivation of the relief pressure from tf, the struts, the exchange period of a run
//! against nodes, and the road inputs.

use damper_firmware::{ReliefTuning, StrutConfig, ValveDynamics};
use damper_protocol::NodeId;

use super::{Config, Coupling, DamperKind, ReliefSetting, RANDOM_ROAD_STEP_M};
use crate::cancel::CancelToken;
use crate::coupling::bus::exchange_period::{ExchangePeriod, PeriodError};
use crate::coupling::continuous::{ContinuousSettings, Tolerances};
use crate::coupling::integrator::StepSizes;
use crate::model::iso8608::RandomRoad;
use crate::model::road::{Obstacle, RoadInput, Scenario};
use crate::model::Model;

impl Config {
    /// The coupling in effect for a study whose own default is `study_default`: the file's
    /// (or `--coupling`'s) if set. `simulate` defaults to the sampled coupling (what a node
    /// does, and what a run over the bus is compared with); see
    /// [`Config::design_study_coupling`] for `transmissibility` and `tune`.
    pub fn coupling_or(&self, study_default: Coupling) -> Coupling {
        self.numerics.coupling.unwrap_or(study_default)
    }

    /// The coupling of the in-process design studies (`transmissibility`, `tune`'s inputs
    /// without a bus, campaigns): the file's (or `--coupling`'s) if set, else the continuous
    /// one, unless the relief valve has a time constant, which only the sampled coupling
    /// models.
    pub fn design_study_coupling(&self) -> Coupling {
        let lagged = self.relief.valve_time_constant_s > 0.0;
        self.coupling_or(if lagged {
            Coupling::Sampled
        } else {
            Coupling::Continuous
        })
    }

    /// Tolerances and step limits of the continuous coupling.
    pub fn continuous_settings(&self) -> ContinuousSettings {
        ContinuousSettings {
            tolerances: Tolerances::relative(self.numerics.relative_tolerance),
            ..ContinuousSettings::DEFAULT
        }
    }

    /// The exchange period of a run against nodes, from `numerics.exchange_period_s`: refused
    /// unless it is a whole number of microseconds, as the nodes step.
    pub fn bus_exchange_period(&self) -> Result<ExchangePeriod, PeriodError> {
        let period_s = self.numerics.exchange_period_s;
        ExchangePeriod::from_secs(
            period_s,
            &format!("numerics.exchange_period_s = {period_s}"),
        )
    }

    /// Step sizes of the sampled coupling.
    pub fn steps(&self) -> StepSizes {
        StepSizes {
            exchange_period_s: self.numerics.exchange_period_s,
            substeps_per_exchange: self.numerics.substeps_per_exchange,
        }
    }

    /// This configuration with `setting` deciding the relief pressure (P12)_0 of every strut.
    ///
    /// The one rule for tf and (P12)_0, wherever they come from: **a command-line flag beats
    /// the file, and setting one clears the other.** The file (or the defaults) may set
    /// `relief.tuning_factor` and `relief.relief_pressure_pa`; the pressure, if set, decides.
    /// A [`ReliefSetting`] laid over it (a `--tf` or `--p12-0` flag, or a setting under study)
    /// then decides instead:
    ///
    /// - [`ReliefSetting::TuningFactor`]: (P12)_0 = tf K_s X_s / alpha per axle, and a fixed
    ///   `relief_pressure_pa` from the file is cleared (otherwise it would silently win);
    /// - [`ReliefSetting::ReliefPressure`]: this pressure on every strut; the file's tf no
    ///   longer decides anything (it is kept, and reported, as the file's value).
    pub fn with_relief(&self, setting: ReliefSetting) -> Self {
        let mut config = *self;
        match setting {
            ReliefSetting::TuningFactor(tf) => {
                config.relief.tuning_factor = tf;
                config.relief.relief_pressure_pa = None;
            }
            ReliefSetting::ReliefPressure(pa) => config.relief.relief_pressure_pa = Some(pa),
        }
        config
    }

    /// What decides the relief pressure of this configuration: its fixed
    /// `relief.relief_pressure_pa` if set, else its tuning factor.
    pub fn relief_setting(&self) -> ReliefSetting {
        match self.relief.relief_pressure_pa {
            Some(pa) => ReliefSetting::ReliefPressure(pa),
            None => ReliefSetting::TuningFactor(self.relief.tuning_factor),
        }
    }

    /// The spring [N/m] of the axle a node serves (node 0 the front, node 1 the rear).
    pub fn axle_spring_n_per_m(&self, node: NodeId) -> f64 {
        if node == NodeId::REAR {
            self.half_car.rear_spring_n_per_m
        } else {
            self.half_car.front_spring_n_per_m
        }
    }

    /// The relief pressures [Pa] of the half-car's front and rear struts.
    pub fn half_car_relief_pressures_pa(&self) -> [f64; 2] {
        [NodeId::FRONT, NodeId::REAR]
            .map(|node| self.relief_pressure_pa(self.axle_spring_n_per_m(node)))
    }

    /// The relief pressures [Pa] of the struts of `model`: the 1-DOF's one, or the half-car's
    /// front and rear.
    pub fn relief_pressures_pa_of(&self, model: Model) -> Vec<f64> {
        match model {
            Model::OneDof => vec![self.relief_pressure_pa(self.one_dof.spring_n_per_m)],
            Model::HalfCar => self.half_car_relief_pressures_pa().to_vec(),
        }
    }

    /// The relief pressure [Pa] of a strut carrying a spring of this stiffness: the one
    /// derivation of (P12)_0 from tf and the `relief.design_*` keys that every command uses
    /// (`node set --tf` sends the node the pressure it gives).
    pub fn relief_pressure_pa(&self, spring_n_per_m: f64) -> f64 {
        self.relief.relief_pressure_pa.unwrap_or_else(|| {
            let tuning = ReliefTuning {
                design_damping_ratio: self.relief.design_damping_ratio as f32,
                design_amplitude_m: self.relief.design_amplitude_m as f32,
            };
            f64::from(tuning.relief_pressure_pa(
                self.relief.tuning_factor as f32,
                spring_n_per_m as f32,
                &self.damper,
            ))
        })
    }

    /// The firmware configuration of a strut of this kind carrying this spring.
    pub fn strut_config(&self, kind: DamperKind, spring_n_per_m: f64) -> StrutConfig {
        StrutConfig {
            geometry: self.damper,
            mode: kind.mode(),
            relief_pressure_pa: self.relief_pressure_pa(spring_n_per_m) as f32,
            valve: ValveDynamics {
                time_constant_s: self.relief.valve_time_constant_s as f32,
                reseat_ratio: self.relief.valve_reseat_ratio as f32,
            },
        }
    }

    /// Front and rear strut configurations of the half-car.
    pub fn half_car_struts(&self, kind: DamperKind) -> [StrutConfig; 2] {
        [NodeId::FRONT, NodeId::REAR]
            .map(|node| self.strut_config(kind, self.axle_spring_n_per_m(node)))
    }

    /// The road input of a scenario. A random road's generation stops if `cancel` is
    /// cancelled, leaving a flat road ([`RandomRoad::shared`]): the run it is for stops at its
    /// first step on the same token.
    pub fn road_input(&self, scenario: Scenario, cancel: &CancelToken) -> RoadInput {
        let r = &self.road;
        let obstacle = match scenario {
            Scenario::HalfRound => Obstacle::HalfRound {
                radius_m: r.half_round_radius_m,
            },
            Scenario::SineBump => Obstacle::SineBump {
                amplitude_m: r.sine_bump_height_m,
                length_m: r.sine_bump_length_m,
            },
            Scenario::Ramp => Obstacle::Ramp {
                height_m: r.ramp_height_m,
                length_m: r.ramp_length_m,
            },
            Scenario::Random => {
                let road = RandomRoad::shared(
                    r.random_class,
                    r.random_seed,
                    r.random_length_m,
                    RANDOM_ROAD_STEP_M,
                    r.random_length_m,
                    cancel,
                );
                return RoadInput::Random {
                    road,
                    speed_m_s: r.speed_m_s,
                    initial_distance_m: r.initial_distance_m,
                    wheelbase_m: self.half_car.wheelbase_m(),
                };
            }
        };
        RoadInput::Obstacle {
            obstacle,
            speed_m_s: r.speed_m_s,
            initial_distance_m: r.initial_distance_m,
            wheelbase_m: self.half_car.wheelbase_m(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tuning_factor_overrides_a_fixed_relief_pressure() {
        let mut fixed = Config::default();
        fixed.relief.relief_pressure_pa = Some(4.0e5);
        let spring = fixed.half_car.front_spring_n_per_m;
        let doubled = fixed
            .with_relief(ReliefSetting::TuningFactor(2.0))
            .relief_pressure_pa(spring);
        let from_tf = Config::default()
            .with_relief(ReliefSetting::TuningFactor(2.0))
            .relief_pressure_pa(spring);
        assert_eq!(doubled, from_tf);
        assert!((doubled / Config::default().relief_pressure_pa(spring) - 2.0).abs() < 1e-6);
    }

    #[test]
    fn relief_pressure_follows_each_axle_spring() {
        let config = Config::default();
        let [front, rear] = config.half_car_struts(DamperKind::Sequential);
        assert!((front.relief_pressure_pa / 6.04524e5 - 1.0).abs() < 5e-5);
        assert!((rear.relief_pressure_pa / 5.31533e5 - 1.0).abs() < 5e-5);
    }

    /// A configuration read from a file holding `toml`.
    fn from_file(toml: &str) -> Config {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("car.toml");
        std::fs::write(&path, toml).unwrap();
        Config::load(&path).unwrap()
    }

    #[test]
    fn file_pressure_then_tf_flag_the_flag_decides_and_clears_the_pressure() {
        let config = from_file("[relief]\nrelief_pressure_pa = 4.0e5\n")
            .with_relief(ReliefSetting::TuningFactor(2.0));
        let spring = config.half_car.front_spring_n_per_m;
        assert_eq!(config.relief.relief_pressure_pa, None);
        assert_eq!(config.relief.tuning_factor, 2.0);
        let flag_only = Config::default().with_relief(ReliefSetting::TuningFactor(2.0));
        assert_eq!(
            config.relief_pressure_pa(spring),
            flag_only.relief_pressure_pa(spring)
        );
    }

    #[test]
    fn file_tf_then_pressure_flag_the_pressure_decides_on_every_strut() {
        let config = from_file("[relief]\ntuning_factor = 1.5\n")
            .with_relief(ReliefSetting::ReliefPressure(5.0e5));
        for spring in [
            config.half_car.front_spring_n_per_m,
            config.half_car.rear_spring_n_per_m,
        ] {
            assert_eq!(config.relief_pressure_pa(spring), 5.0e5);
        }
        assert_eq!(config.relief.tuning_factor, 1.5, "kept as the file's value");
    }

    #[test]
    fn file_only_its_pressure_beats_its_tf() {
        let config = from_file("[relief]\ntuning_factor = 1.5\nrelief_pressure_pa = 4.0e5\n");
        assert_eq!(
            config.relief_pressure_pa(config.half_car.front_spring_n_per_m),
            4.0e5
        );
        let tf_only = from_file("[relief]\ntuning_factor = 1.5\n");
        let spring = tf_only.half_car.front_spring_n_per_m;
        let default = Config::default().relief_pressure_pa(spring);
        assert!((tf_only.relief_pressure_pa(spring) / default - 1.5).abs() < 1e-6);
    }

    #[test]
    fn flag_only_the_tf_flag_scales_the_default_pressure() {
        let config = Config::default().with_relief(ReliefSetting::TuningFactor(0.5));
        let spring = config.half_car.rear_spring_n_per_m;
        let default = Config::default().relief_pressure_pa(spring);
        assert!((config.relief_pressure_pa(spring) / default - 0.5).abs() < 1e-6);
        let pressure = Config::default().with_relief(ReliefSetting::ReliefPressure(3.0e5));
        assert_eq!(pressure.relief_pressure_pa(spring), 3.0e5);
    }
}
