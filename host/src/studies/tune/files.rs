//! What `tune` prints and writes: the table of settings, tune.csv, metrics.json and tune.png.

use std::path::Path;

use serde::Serialize;

use super::{Criterion, InputResult, SettingResult, TuneInput};
use crate::config::{Coupling, ReliefSetting};
use crate::files::output::create_new;
use crate::output::output_dir::WriteError;
use crate::output::plot::{Panel, Series};
use crate::output::tables::number_cell;

/// metrics.json of `tune`.
#[derive(Serialize)]
pub(super) struct TuneFile<'a> {
    pub criterion: Criterion,
    pub recommended: Option<ReliefSetting>,
    /// Why the sweep stopped before every setting was evaluated (`null` if it did not); its
    /// `settings` are the ones finished, and nothing is recommended.
    pub stopped_early: Option<String>,
    pub settings_planned: usize,
    /// How the road inputs of the baseline and of every setting were coupled.
    pub road_coupling: Coupling,
    pub baseline_constant_orifice: Option<&'a SettingResult>,
    pub settings: &'a [SettingResult],
    /// The table `tune` prints, for readers of the file (the report): each setting's score
    /// by the criterion and its value on each input.
    pub ranking: Ranking,
}

/// The table of settings by the criterion, as `tune` prints it.
#[derive(Serialize)]
pub(super) struct Ranking {
    /// What the criterion is, in words (the `--criterion` value's help).
    pub criterion: String,
    /// The inputs, in the order of each row's `by_input`.
    pub inputs: Vec<&'static str>,
    /// The constant-orifice baseline (if it ran), then each setting.
    pub rows: Vec<RankingRow>,
}

/// One row of the [`Ranking`].
#[derive(Serialize)]
pub(super) struct RankingRow {
    /// "constant orifice", "tf = 1.250", "P12_0 = 6.0452e5 Pa".
    pub setting: String,
    /// (P12)_0 front and rear [Pa].
    pub relief_pressure_pa: [f64; 2],
    /// Mean of the criterion over the inputs that define it.
    pub score: Option<f64>,
    /// The criterion on each input; `null` where the input does not define it or failed.
    pub by_input: Vec<Option<f64>>,
    /// Inputs that failed (no value).
    pub failed_inputs: Vec<&'static str>,
    /// Whether this is the recommended setting.
    pub recommended: bool,
}

/// The ranking of `results` (and the `baseline`) by `criterion`, `best` the recommended one.
pub(super) fn ranking(
    baseline: Option<&SettingResult>,
    inputs: &[TuneInput],
    results: &[SettingResult],
    criterion: Criterion,
    best: Option<usize>,
) -> Ranking {
    let row = |setting: String, r: &SettingResult, recommended: bool| RankingRow {
        setting,
        relief_pressure_pa: r.relief_pressure_pa,
        score: criterion.score(r),
        by_input: r
            .inputs
            .iter()
            .map(|i| i.error.is_none().then(|| criterion.of(i)).flatten())
            .collect(),
        failed_inputs: r
            .inputs
            .iter()
            .filter(|i| i.error.is_some())
            .map(|i| i.input)
            .collect(),
        recommended,
    };
    let mut rows: Vec<RankingRow> = baseline
        .map(|b| row("constant orifice".to_string(), b, false))
        .into_iter()
        .collect();
    for (i, r) in results.iter().enumerate() {
        rows.push(row(describe(r.setting), r, Some(i) == best));
    }
    let words = clap::ValueEnum::to_possible_value(&criterion)
        .and_then(|v| v.get_help().map(ToString::to_string))
        .unwrap_or_default();
    Ranking {
        criterion: words,
        inputs: inputs.iter().map(|i| i.name()).collect(),
        rows,
    }
}

pub(super) fn describe(setting: ReliefSetting) -> String {
    match setting {
        ReliefSetting::TuningFactor(tf) => format!("tf = {tf:.3}"),
        ReliefSetting::ReliefPressure(p) => format!("P12_0 = {p:.4e} Pa"),
    }
}

pub(super) fn sweep_label(settings: &[ReliefSetting]) -> &'static str {
    match settings.first() {
        Some(ReliefSetting::ReliefPressure(_)) => "relief pressure P12_0 [Pa]",
        _ => "tuning factor tf [-]",
    }
}

fn cell(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), number_cell)
}

pub(super) fn table(
    baseline: Option<&SettingResult>,
    inputs: &[TuneInput],
    results: &[SettingResult],
    criterion: Criterion,
    best: Option<usize>,
) -> String {
    let mut text = format!(
        "{:<22} {:>12} {:>12}",
        "setting",
        "P12_0 front",
        criterion.name()
    );
    for input in inputs {
        text.push_str(&format!(" {:>12}", input.name()));
    }
    text.push('\n');
    let mut row = |label: String, r: &SettingResult| {
        text.push_str(&format!(
            "{label:<22} {:>12.4e} {:>12}",
            r.relief_pressure_pa[0],
            cell(criterion.score(r))
        ));
        for input in &r.inputs {
            let value = if input.error.is_some() {
                "failed".to_string()
            } else {
                cell(criterion.of(input))
            };
            text.push_str(&format!(" {value:>12}"));
        }
        text.push('\n');
    };
    if let Some(baseline) = baseline {
        row("constant orifice".to_string(), baseline);
    }
    for (i, r) in results.iter().enumerate() {
        let mark = if Some(i) == best { " <- best" } else { "" };
        row(format!("{}{mark}", describe(r.setting)), r);
    }
    text
}

type Pick = fn(&InputResult) -> Option<f64>;

const METRICS: [(&str, &str, Pick); 8] = [
    ("peak heave", "m", |i| {
        i.metrics.as_ref().map(|m| m.peak_heave_m)
    }),
    ("peak pitch", "rad", |i| {
        i.metrics.as_ref().map(|m| m.peak_pitch_rad)
    }),
    ("peak C.G. acceleration", "m/s^2", |i| {
        i.metrics.as_ref().map(|m| m.peak_heave_accel_m_s2)
    }),
    ("RMS C.G. acceleration", "m/s^2", |i| {
        i.metrics.as_ref().map(|m| m.rms_heave_accel_m_s2)
    }),
    ("W_k RMS C.G. acceleration", "m/s^2", |i| {
        i.metrics.as_ref().map(|m| m.wk_rms_heave_accel_m_s2)
    }),
    ("peak front damper force", "N", |i| {
        i.metrics
            .as_ref()
            .and_then(|m| m.struts.first())
            .map(|s| s.peak_damper_force_n)
    }),
    ("peak transmissibility", "-", |i| i.peak_transmissibility),
    ("high-frequency transmissibility", "-", |i| {
        i.high_frequency_transmissibility
    }),
];

pub(super) fn panels(results: &[SettingResult], inputs: &[TuneInput]) -> Vec<Panel> {
    METRICS
        .iter()
        .filter_map(|(title, unit, pick)| {
            let series: Vec<Series> = inputs
                .iter()
                .map(|input| Series {
                    label: input.name().to_string(),
                    points: results
                        .iter()
                        .filter_map(|r| {
                            let i = r.inputs.iter().find(|i| i.input == input.name())?;
                            pick(i).map(|v| (r.setting.value(), v))
                        })
                        .collect(),
                })
                .filter(|s| !s.points.is_empty())
                .collect();
            (!series.is_empty()).then(|| Panel {
                title: title.to_string(),
                x_label: None,
                y_label: format!("[{unit}]"),
                series,
            })
        })
        .collect()
}

pub(super) fn write_csv(
    path: &Path,
    baseline: Option<&SettingResult>,
    results: &[SettingResult],
) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_writer(create_new(path)?);
    csv.write_record([
        "damper",
        "tuning_factor",
        "p12_0_front_pa",
        "p12_0_rear_pa",
        "input",
        "metric",
        "value",
    ])
    .map_err(|e| WriteError::at(path, e))?;
    let rows = baseline
        .map(|b| ("constant", b))
        .into_iter()
        .chain(results.iter().map(|r| ("sequential", r)));
    for (damper, r) in rows {
        let tf = match r.setting {
            ReliefSetting::TuningFactor(tf) => format!("{tf}"),
            ReliefSetting::ReliefPressure(_) => String::new(),
        };
        for input in &r.inputs {
            for (name, _, pick) in METRICS.iter() {
                // NaN or infinite values are left out (the table shows them as not finite).
                if let Some(v) = pick(input).filter(|v| v.is_finite()) {
                    csv.write_record([
                        damper,
                        &tf,
                        &format!("{:.6e}", r.relief_pressure_pa[0]),
                        &format!("{:.6e}", r.relief_pressure_pa[1]),
                        input.input,
                        name,
                        &format!("{v:.6e}"),
                    ])
                    .map_err(|e| WriteError::at(path, e))?;
                }
            }
        }
    }
    csv.flush().map_err(|e| WriteError::at(path, e))
}
