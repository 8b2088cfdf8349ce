//! Sweeps of the relief setting (tuning factor tf or (P12)_0) over a set of inputs, the
//! metrics of each setting, and a recommendation by a chosen criterion.

use serde::Serialize;

mod files;
pub mod sweep;

use crate::cancel::{CancelToken, Interruption};
use crate::config::{Config, Coupling, DamperKind, ReliefSetting};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Plant};
use crate::output::metrics::Metrics;
use crate::output::trace::Trace;
use crate::studies::half_car_run::{continuous_half_car, simulate_half_car_partial};
use crate::studies::transmissibility::{half_car_point, PointOutcome, SteadyState, SweepDamper};

/// Frequencies at or above this count as "high frequency" for transmissibility [Hz].
pub const HIGH_FREQUENCY_HZ: f64 = 4.0;

/// One input a setting is judged on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TuneInput {
    /// A road scenario (obstacle or random road) driven over.
    Road(Scenario),
    /// Harmonic excitation of the half-car: steady-state transmissibility.
    Harmonic,
}

impl TuneInput {
    /// Name in tables and files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Road(s) => s.name(),
            Self::Harmonic => "harmonic",
        }
    }

    /// Parses a name (`half-round`, `sine-bump`, `ramp`, `random`, `harmonic`).
    pub fn parse(text: &str) -> Result<Self, String> {
        let road = |s| Ok(Self::Road(s));
        match text.trim() {
            "half-round" => road(Scenario::HalfRound),
            "sine-bump" => road(Scenario::SineBump),
            "ramp" => road(Scenario::Ramp),
            "random" => road(Scenario::Random),
            "harmonic" => Ok(Self::Harmonic),
            other => Err(format!(
                "unknown input '{other}' (half-round, sine-bump, ramp, random, harmonic)"
            )),
        }
    }
}

/// What one input gave for one setting.
#[derive(Debug, Clone, Serialize)]
pub struct InputResult {
    /// Input name.
    pub input: &'static str,
    /// Time-domain metrics (road inputs).
    pub metrics: Option<Metrics>,
    /// Largest steady-state heave transmissibility over the frequency grid (harmonic).
    pub peak_transmissibility: Option<f64>,
    /// Mean transmissibility at and above [`HIGH_FREQUENCY_HZ`] (harmonic).
    pub high_frequency_transmissibility: Option<f64>,
    /// Frequencies of the harmonic input that reached no periodic state within the limits
    /// (left out of the transmissibility figures).
    pub non_periodic_points: u32,
    /// Why the input gave no result (bottomed out, unbounded, bus error).
    pub error: Option<String>,
}

/// All inputs of one setting.
#[derive(Debug, Clone, Serialize)]
pub struct SettingResult {
    /// The setting.
    pub setting: ReliefSetting,
    /// Resulting (P12)_0 front and rear [Pa].
    pub relief_pressure_pa: [f64; 2],
    /// Per input.
    pub inputs: Vec<InputResult>,
}

/// How the recommendation is chosen: the setting with the lowest mean of this metric over
/// the inputs that define it. Settings with any failed input are not recommended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Criterion {
    /// ISO 2631-1 W_k-weighted RMS C.G. acceleration (ride comfort).
    WkRms,
    /// Unweighted RMS C.G. acceleration.
    RmsAccel,
    /// Peak C.G. acceleration.
    PeakAccel,
    /// Peak heave.
    PeakHeave,
    /// Peak steady-state transmissibility (resonance control).
    PeakTransmissibility,
    /// Mean high-frequency transmissibility (isolation).
    HfTransmissibility,
}

impl Criterion {
    /// Its name on the command line and in the outputs: `wk-rms`, `peak-accel`, ...
    pub fn name(self) -> &'static str {
        match self {
            Self::WkRms => "wk-rms",
            Self::RmsAccel => "rms-accel",
            Self::PeakAccel => "peak-accel",
            Self::PeakHeave => "peak-heave",
            Self::PeakTransmissibility => "peak-transmissibility",
            Self::HfTransmissibility => "hf-transmissibility",
        }
    }

    /// The metric of one input, if this input defines it.
    pub fn of(self, result: &InputResult) -> Option<f64> {
        let m = result.metrics.as_ref();
        match self {
            Self::WkRms => m.map(|m| m.wk_rms_heave_accel_m_s2),
            Self::RmsAccel => m.map(|m| m.rms_heave_accel_m_s2),
            Self::PeakAccel => m.map(|m| m.peak_heave_accel_m_s2),
            Self::PeakHeave => m.map(|m| m.peak_heave_m),
            Self::PeakTransmissibility => result.peak_transmissibility,
            Self::HfTransmissibility => result.high_frequency_transmissibility,
        }
    }

    /// Mean of the metric over the inputs that define it; `None` if none does.
    pub fn score(self, result: &SettingResult) -> Option<f64> {
        let values: Vec<f64> = result.inputs.iter().filter_map(|i| self.of(i)).collect();
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    }
}

/// Index of the recommended setting: lowest score among settings without a failed input;
/// ties go to the lower swept value.
pub fn recommend(results: &[SettingResult], criterion: Criterion) -> Option<usize> {
    results
        .iter()
        .enumerate()
        .filter(|(_, r)| r.inputs.iter().all(|i| i.error.is_none()))
        .filter_map(|(i, r)| criterion.score(r).map(|s| (i, s, r.setting.value())))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| i)
}

/// The half-car's harmonic response at `frequencies_hz`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HarmonicResponse {
    /// Largest transmissibility of the periodic points.
    pub peak: f64,
    /// Mean transmissibility of the periodic points at or above [`HIGH_FREQUENCY_HZ`]
    /// (`None` if there are none).
    pub high_frequency: Option<f64>,
    /// Points without a periodic state within the limits (left out).
    pub non_periodic: u32,
}

/// Why the harmonic response has no value: the first point that failed.
#[derive(Debug, thiserror::Error)]
pub enum HarmonicError {
    /// The damper's configuration was refused.
    #[error(transparent)]
    Config(#[from] damper_firmware::ConfigError),
    /// The response at this frequency grew without bound.
    #[error("{frequency_hz:.2} Hz: {reason}")]
    Unbounded {
        /// The frequency [Hz].
        frequency_hz: f64,
        /// What happened.
        reason: String,
    },
    /// The run was stopped at this frequency.
    #[error("{frequency_hz:.2} Hz: {reason}")]
    Interrupted {
        /// The frequency [Hz].
        frequency_hz: f64,
        /// Why.
        reason: Interruption,
    },
}

/// The half-car's harmonic response, or the first unbounded (or interrupted) point.
pub fn harmonic_response(
    config: &Config,
    kind: DamperKind,
    frequencies_hz: &[f64],
    cancel: &CancelToken,
) -> Result<HarmonicResponse, HarmonicError> {
    let settings = SteadyState::default();
    let mut peak: f64 = 0.0;
    let mut high = Vec::new();
    let mut non_periodic = 0;
    for &f in frequencies_hz {
        let point = half_car_point(
            config,
            SweepDamper::Strut(kind),
            f,
            Default::default(),
            &settings,
            cancel,
        )?;
        match point.outcome {
            PointOutcome::Periodic {
                transmissibility, ..
            } => {
                peak = peak.max(transmissibility);
                if f >= HIGH_FREQUENCY_HZ {
                    high.push(transmissibility);
                }
            }
            PointOutcome::NotPeriodic { .. } => non_periodic += 1,
            PointOutcome::Unbounded { reason } => {
                return Err(HarmonicError::Unbounded {
                    frequency_hz: f,
                    reason,
                })
            }
            PointOutcome::Interrupted { reason, .. } => {
                return Err(HarmonicError::Interrupted {
                    frequency_hz: f,
                    reason,
                })
            }
        }
    }
    let high_frequency = (!high.is_empty()).then(|| high.iter().sum::<f64>() / high.len() as f64);
    Ok(HarmonicResponse {
        peak,
        high_frequency,
        non_periodic,
    })
}

/// Evaluates one setting in-process on every input; `Err` if `cancel` was cancelled before
/// every input was done (the setting is then unfinished, not failed).
pub fn evaluate_in_process(
    config: &Config,
    setting: ReliefSetting,
    kind: DamperKind,
    inputs: &[TuneInput],
    duration_s: f64,
    frequencies_hz: &[f64],
    cancel: &CancelToken,
) -> Result<SettingResult, Interruption> {
    let config = config.with_relief(setting);
    let mut results = Vec::with_capacity(inputs.len());
    for &input in inputs {
        let result = match input {
            TuneInput::Road(scenario) => road_input(&config, scenario, kind, duration_s, cancel),
            TuneInput::Harmonic => match harmonic_response(&config, kind, frequencies_hz, cancel) {
                Ok(response) => InputResult {
                    input: input.name(),
                    metrics: None,
                    peak_transmissibility: Some(response.peak),
                    high_frequency_transmissibility: response.high_frequency,
                    non_periodic_points: response.non_periodic,
                    error: None,
                },
                Err(e) => failed(input, e.to_string()),
            },
        };
        if let Some(reason) = cancel.interruption() {
            return Err(reason);
        }
        results.push(result);
    }
    Ok(setting_result(&config, setting, results))
}

/// The half-car with both struts of `kind` over `scenario`, in-process (under the coupling of
/// [`Config::design_study_coupling`]).
pub fn road_input(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    cancel: &CancelToken,
) -> InputResult {
    let input = TuneInput::Road(scenario);
    let coupling = config.design_study_coupling();
    let mut in_process = *config;
    in_process.numerics.coupling = Some(coupling);
    let partial = match coupling {
        // The continuous coupling reads every metric off its segments: no time series is
        // kept (sampling it every exchange period was a fifth of a campaign run's cost).
        Coupling::Continuous => {
            continuous_half_car(&in_process, scenario, kind, duration_s, None, cancel)
                .map(|(partial, _)| partial)
        }
        Coupling::Sampled => {
            let trace = Trace::new(HalfCar::STRUT_NAMES);
            simulate_half_car_partial(&in_process, scenario, kind, duration_s, trace, cancel)
        }
    };
    match partial {
        Ok(partial) => match (partial.error, partial.trace_error) {
            (None, None) => road_result(input, partial.run.metrics),
            (Some(e), _) => failed(input, e.to_string()),
            (None, Some(e)) => failed(input, format!("time series: {e}")),
        },
        Err(e) => failed(input, e.to_string()),
    }
}

/// The result of a road input.
pub fn road_result(input: TuneInput, metrics: Metrics) -> InputResult {
    InputResult {
        input: input.name(),
        metrics: Some(metrics),
        peak_transmissibility: None,
        high_frequency_transmissibility: None,
        non_periodic_points: 0,
        error: None,
    }
}

/// A failed input.
pub fn failed(input: TuneInput, error: String) -> InputResult {
    InputResult {
        input: input.name(),
        metrics: None,
        peak_transmissibility: None,
        high_frequency_transmissibility: None,
        non_periodic_points: 0,
        error: Some(error),
    }
}

/// Bundles the inputs of a setting with the pressures it gives.
pub fn setting_result(
    config: &Config,
    setting: ReliefSetting,
    inputs: Vec<InputResult>,
) -> SettingResult {
    SettingResult {
        setting,
        relief_pressure_pa: config.half_car_relief_pressures_pa(),
        inputs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_criterion_is_named_as_on_the_command_line() {
        use clap::ValueEnum;
        for criterion in Criterion::value_variants() {
            let value = criterion.to_possible_value().unwrap();
            assert_eq!(criterion.name(), value.get_name());
        }
    }

    fn result(tf: f64, wk: f64, failed_input: bool) -> SettingResult {
        let metrics = Metrics {
            peak_heave_m: 0.0,
            peak_pitch_rad: 0.0,
            peak_heave_accel_m_s2: 10.0 / tf,
            rms_heave_accel_m_s2: 0.0,
            wk_rms_heave_accel_m_s2: wk,
            heave_settling_time_s: None,
            pitch_settling_time_s: None,
            struts: Vec::new(),
        };
        let mut input = road_result(TuneInput::Road(Scenario::HalfRound), metrics);
        if failed_input {
            input.error = Some("bottomed out".into());
        }
        SettingResult {
            setting: ReliefSetting::TuningFactor(tf),
            relief_pressure_pa: [0.0, 0.0],
            inputs: vec![input],
        }
    }

    #[test]
    fn recommends_the_lowest_score() {
        let results = [
            result(0.5, 3.0, false),
            result(1.0, 2.0, false),
            result(2.0, 2.5, false),
        ];
        assert_eq!(recommend(&results, Criterion::WkRms), Some(1));
        assert_eq!(recommend(&results, Criterion::PeakAccel), Some(2));
    }

    #[test]
    fn a_setting_with_a_failed_input_is_not_recommended() {
        let results = [result(0.5, 1.0, true), result(1.0, 2.0, false)];
        assert_eq!(recommend(&results, Criterion::WkRms), Some(1));
    }

    #[test]
    fn ties_go_to_the_lower_setting() {
        let results = [result(2.0, 2.0, false), result(1.0, 2.0, false)];
        assert_eq!(recommend(&results, Criterion::WkRms), Some(1));
    }

    #[test]
    fn no_applicable_metric_means_no_recommendation() {
        let results = [result(1.0, 2.0, false)];
        assert_eq!(recommend(&results, Criterion::PeakTransmissibility), None);
    }

    #[test]
    fn inputs_parse_by_name() {
        assert_eq!(TuneInput::parse("harmonic"), Ok(TuneInput::Harmonic));
        assert_eq!(
            TuneInput::parse("ramp"),
            Ok(TuneInput::Road(Scenario::Ramp))
        );
        assert!(TuneInput::parse("cobbles").is_err());
    }
}
