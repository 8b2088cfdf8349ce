//! Vehicle, damper, road and step-size parameters, read from a TOML file whose defaults are
//! the paper's tables. Validation names the file, the key and the reason.
//!
//! This module holds the schema and its defaults, and reads the file; [`validation`] checks
//! every value (named bounds such as [`MAX_SUBSTEPS_PER_EXCHANGE`] live there), and
//! [`derived`] turns a configuration into what the runs use (struts, relief pressures, road
//! inputs, couplings and step sizes).

use std::path::{Path, PathBuf};

use damper_firmware::{DamperGeometry, DamperMode};
use serde::{Deserialize, Serialize};

use crate::coupling::continuous::ContinuousSettings;
use crate::coupling::integrator::StepSizes;
use crate::files::input::{read_input_text, InputKind, Links};
use crate::model::iso8608::RoadClass;
use crate::model::{HalfCarParams, OneDofParams};

pub mod derived;
pub mod validation;

pub use validation::{
    MAX_EXCHANGES_PER_RUN, MAX_EXCHANGE_PERIOD_OMEGA, MAX_SUBSTEPS_PER_EXCHANGE, MAX_SUBSTEP_OMEGA,
    RELATIVE_TOLERANCE_RANGE, SWEPT_RELATIVE_TOLERANCE_RANGE,
};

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
    /// The paper's continuous equations, the force law inside an adaptive Tsitouras 5(4)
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

/// A parameter file, as [`read_input_text`] opens it (a link to one is followed).
const PARAMETER_FILE: InputKind = InputKind {
    what: "a parameter file",
    max_bytes: MAX_CONFIG_BYTES,
    links: Links::Follow,
};

/// Longest message of a parse error (the parser quotes the offending line) [chars].
const MAX_MESSAGE_CHARS: usize = 300;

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

impl Config {
    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        let read_error = |source| ConfigFileError::Read {
            path: path.to_path_buf(),
            source,
        };
        let text = read_input_text(path, PARAMETER_FILE).map_err(read_error)?;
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
    #[test]
    fn a_huge_or_endless_file_is_not_read_whole() {
        let err = Config::load(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "config /dev/zero: a device, not a parameter file: not read"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("car.toml");
        std::fs::write(&path, "#".repeat(2 << 20)).unwrap();
        let err = Config::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("larger than 1048576 bytes, the cap for a parameter file"),
            "{err}"
        );
        let value = "x".repeat(50_000);
        std::fs::write(&path, format!("[relief]\ntuning_factor = \"{value}\"\n")).unwrap();
        let err = Config::load(&path).unwrap_err().to_string();
        assert!(err.len() < 1000, "{} bytes of error", err.len());
    }
}
