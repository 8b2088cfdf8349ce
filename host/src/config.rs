//! Vehicle, damper, road and step-size parameters, read from a TOML file whose defaults are
//! the paper's tables. Validation names the file, the key and the reason.

use std::io::Read;
use std::path::{Path, PathBuf};

use damper_firmware::{DamperGeometry, DamperMode, ReliefTuning, StrutConfig, ValveDynamics};
use damper_protocol::NodeId;
use serde::{Deserialize, Serialize};

use crate::coupling::bus::exchange_period::{ExchangePeriod, PeriodError};
use crate::coupling::continuous::{ContinuousSettings, Tolerances};
use crate::coupling::integrator::StepSizes;
use crate::model::iso8608::{RandomRoad, RoadClass};
use crate::model::road::{Obstacle, RoadInput, Scenario};
use crate::model::{HalfCarParams, OneDofParams};

/// How the relief valve is set and behaves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReliefParams {
    /// Pressure-limiting tuning factor tf [-]: (P12)_0 = tf K_s X_s / alpha per axle.
    pub tuning_factor: f64,
    /// Damping ratio xi of the linear design point [-].
    pub design_damping_ratio: f64,
    /// Base amplitude X_r of the linear design point [m].
    pub design_amplitude_m: f64,
    /// If set, this relief pressure [Pa] on every strut instead of the one from tf.
    pub relief_pressure_pa: Option<f64>,
    /// Relief-valve time constant [s]; 0 is the paper's ideal valve.
    pub valve_time_constant_s: f64,
    /// Reseat pressure as a fraction of the cracking pressure, in (0, 1]; 1 is ideal.
    pub valve_reseat_ratio: f64,
}

impl Default for ReliefParams {
    fn default() -> Self {
        Self {
            tuning_factor: 1.0,
            design_damping_ratio: 0.7,
            design_amplitude_m: 0.05,
            relief_pressure_pa: None,
            valve_time_constant_s: 0.0,
            valve_reseat_ratio: 1.0,
        }
    }
}

/// Road dimensions and speed (docs/design.md §3.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoadParams {
    /// Half-round obstacle radius R [m].
    pub half_round_radius_m: f64,
    /// Sinusoidal bump height A [m].
    pub sine_bump_height_m: f64,
    /// Sinusoidal bump length L_b [m].
    pub sine_bump_length_m: f64,
    /// Ramp height h [m].
    pub ramp_height_m: f64,
    /// Ramp rise length L_r [m].
    pub ramp_length_m: f64,
    /// Distance of the front wheel before the obstacle at t = 0, l_i [m].
    pub initial_distance_m: f64,
    /// Forward speed V [m/s].
    pub speed_m_s: f64,
    /// Amplitude of harmonic excitation X_r [m] (transmissibility sweeps).
    pub harmonic_amplitude_m: f64,
    /// ISO 8608 class of the random road.
    pub random_class: RoadClass,
    /// Seed of the random road (same seed, same road).
    pub random_seed: u64,
    /// Length of the random road [m] (it repeats after this).
    pub random_length_m: f64,
}

impl Default for RoadParams {
    fn default() -> Self {
        Self {
            half_round_radius_m: 0.1524,
            sine_bump_height_m: 0.1524,
            sine_bump_length_m: 0.9144,
            ramp_height_m: 0.1524,
            ramp_length_m: 0.1524,
            initial_distance_m: 0.2524,
            speed_m_s: 11.11,
            harmonic_amplitude_m: 0.05,
            random_class: RoadClass::C,
            random_seed: 1,
            random_length_m: 250.0,
        }
    }
}

/// How the plant meets its in-process dampers (docs/design.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Coupling {
    /// One exchange per period with the node's f32 core, the force linearised in between:
    /// what a node on a bus does.
    #[default]
    Sampled,
    /// The paper's continuous equations, the force law inside an adaptive Dormand-Prince
    /// solver (instantaneous relief valves only).
    Continuous,
}

impl Coupling {
    /// The name on the command line and in the config file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sampled => "sampled",
            Self::Continuous => "continuous",
        }
    }
}

/// Step sizes and tolerances of the integration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NumericsParams {
    /// Exchange period T [s] between damper evaluations (1 ms = the bus default of 1 kHz);
    /// with the continuous coupling, the interval of the time series and of the W_k filter.
    pub exchange_period_s: f64,
    /// RK4 sub-steps per exchange period (sampled coupling).
    pub substeps_per_exchange: u32,
    /// How the in-process studies couple the plant to the dampers; unset: each study's own
    /// default ([`Config::coupling_or`]).
    pub coupling: Option<Coupling>,
    /// Relative tolerance of the continuous coupling's adaptive steps (absolute: 1e-3 of it).
    pub relative_tolerance: f64,
}

impl Default for NumericsParams {
    fn default() -> Self {
        Self {
            exchange_period_s: StepSizes::DEFAULT.exchange_period_s,
            substeps_per_exchange: StepSizes::DEFAULT.substeps_per_exchange,
            coupling: None,
            relative_tolerance: ContinuousSettings::DEFAULT_RELATIVE_TOLERANCE,
        }
    }
}

/// The range of `numerics.relative_tolerance`.
pub const RELATIVE_TOLERANCE_RANGE: std::ops::RangeInclusive<f64> = 1e-12..=1e-2;

/// Everything a run needs; every section and key is optional in the file.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Half-car vehicle (paper Table 2).
    pub half_car: HalfCarParams,
    /// 1-DOF system (paper Table 1).
    pub one_dof: OneDofParams,
    /// Damper geometry (paper Table 1), the same on every strut.
    pub damper: DamperGeometry,
    /// Relief-valve setting and dynamics.
    pub relief: ReliefParams,
    /// Road inputs.
    pub road: RoadParams,
    /// Step sizes.
    pub numerics: NumericsParams,
}

/// A parameter file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file could not be read.
    #[error("config {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not valid TOML or has unknown keys or wrong types.
    #[error("config {path}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// What the parser said, with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("config {source_name}: {key} {reason}")]
    Invalid {
        /// File name, or "defaults"/"command line".
        source_name: String,
        /// Dotted key, e.g. `half_car.sprung_mass_kg`.
        key: String,
        /// Why, with the value.
        reason: String,
    },
}

/// Largest parameter file read [bytes].
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Longest message of a parse error (the parser quotes the offending line) [chars].
const MAX_MESSAGE_CHARS: usize = 300;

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

/// `text` cut to [`MAX_MESSAGE_CHARS`] characters, with how much was left out.
fn shortened(text: String) -> String {
    let total = text.chars().count();
    if total <= MAX_MESSAGE_CHARS {
        return text;
    }
    let kept: String = text.chars().take(MAX_MESSAGE_CHARS).collect();
    format!("{kept}... ({} more characters)", total - MAX_MESSAGE_CHARS)
}

/// Sample spacing of generated random roads [m].
pub const RANDOM_ROAD_STEP_M: f64 = 0.02;

/// A relief setting laid over a configuration (see [`Config::with_relief`] for the rule).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReliefSetting {
    /// Tuning factor tf [-] (per-axle (P12)_0 from each axle's spring).
    TuningFactor(f64),
    /// (P12)_0 [Pa] on every strut.
    ReliefPressure(f64),
}

impl ReliefSetting {
    /// The setting in a few words for a label: `tf = 1` or `P12_0 = 3.0000e5 Pa`.
    pub fn describe(&self) -> String {
        match *self {
            Self::TuningFactor(tf) => format!("tf = {tf}"),
            Self::ReliefPressure(pa) => format!("P12_0 = {pa:.4e} Pa"),
        }
    }

    /// The set value (tf, or (P12)_0 in Pa), for plots.
    pub fn value(&self) -> f64 {
        match *self {
            Self::TuningFactor(v) | Self::ReliefPressure(v) => v,
        }
    }
}

/// Which damper a strut carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DamperKind {
    /// Constant-orifice quadratic damper.
    Constant,
    /// Sequential damper (relief valves).
    Sequential,
}

impl DamperKind {
    /// The firmware's mode for this damper.
    pub fn mode(self) -> DamperMode {
        match self {
            Self::Constant => DamperMode::ConstantOrifice,
            Self::Sequential => DamperMode::Sequential,
        }
    }

    /// Name on the command line and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Sequential => "sequential",
        }
    }
}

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
    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        let read_error = |source| ConfigFileError::Read {
            path: path.to_path_buf(),
            source,
        };
        let mut text = String::new();
        std::fs::File::open(path)
            .and_then(|file| file.take(MAX_CONFIG_BYTES + 1).read_to_string(&mut text))
            .map_err(read_error)?;
        if text.len() as u64 > MAX_CONFIG_BYTES {
            return Err(ConfigFileError::Parse {
                path: path.to_path_buf(),
                message: format!(
                    "larger than {MAX_CONFIG_BYTES} bytes (a parameter file is a few KiB): not read"
                ),
            });
        }
        let config: Self = toml::from_str(&text).map_err(|e| ConfigFileError::Parse {
            path: path.to_path_buf(),
            message: shortened(e.to_string().trim().replace('\n', " ")),
        })?;
        config.validate(&path.display().to_string())?;
        Ok(config)
    }

    /// The defaults as a TOML document.
    pub fn defaults_toml() -> String {
        toml::to_string_pretty(&Self::default()).unwrap_or_default()
    }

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
        check.positive("road", "random_length_m", road.random_length_m)?;
        if road.random_length_m > 100_000.0 {
            return Err(check.invalid(
                "road.random_length_m".into(),
                format!("must be at most 100000 m, got {}", road.random_length_m),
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

    /// How the plant is integrated under `coupling`, in a few words for a table's heading.
    pub fn numerics_summary(&self, coupling: Coupling) -> String {
        let period_ms = self.numerics.exchange_period_s * 1e3;
        match coupling {
            Coupling::Sampled => format!(
                "exchange {period_ms} ms x {} RK4 sub-steps",
                self.numerics.substeps_per_exchange
            ),
            Coupling::Continuous => format!(
                "continuous, Dormand-Prince 5(4) at rtol {:e}, rows every {period_ms} ms",
                self.numerics.relative_tolerance
            ),
        }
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

    /// The road input of a scenario.
    pub fn road_input(&self, scenario: Scenario) -> RoadInput {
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
    fn defaults_round_trip_through_toml() {
        let text = Config::defaults_toml();
        let parsed: Config = toml::from_str(&text).unwrap();
        assert_eq!(parsed, Config::default());
    }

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

    #[test]
    fn unknown_key_is_a_parse_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("car.toml");
        std::fs::write(&path, "[half_car]\nsprung_mass = 200\n").unwrap();
        let err = Config::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("car.toml") && err.contains("sprung_mass"),
            "{err}"
        );
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("car.toml");
        std::fs::write(&path, "[relief]\ntuning_factor = 1.5\n").unwrap();
        let config = Config::load(&path).unwrap();
        assert_eq!(config.relief.tuning_factor, 1.5);
        assert_eq!(config.half_car, HalfCarParams::PAPER);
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

    #[test]
    fn a_huge_or_endless_file_is_not_read_whole() {
        let err = Config::load(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("larger than 1048576 bytes"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("car.toml");
        let value = "x".repeat(50_000);
        std::fs::write(&path, format!("[relief]\ntuning_factor = \"{value}\"\n")).unwrap();
        let err = Config::load(&path).unwrap_err().to_string();
        assert!(err.len() < 1000, "{} bytes of error", err.len());
    }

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
