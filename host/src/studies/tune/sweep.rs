//! The `tune` study: every relief setting judged on every input (in parallel in-process, or one
//! after the other on a bus), the constant-orifice damper as the baseline, a recommendation.

use std::io::Write;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use super::files::{describe, panels, ranking, sweep_label, table, write_csv, TuneFile};
use super::{
    evaluate_in_process, failed, recommend, road_result, setting_result, Criterion, SettingResult,
    TuneInput,
};
use crate::cancel::{CancelToken, Interruption};
use crate::config::{Config, Coupling, DamperKind, ReliefSetting};
use crate::coupling::bus::exchange_period::ExchangePeriod;
use crate::coupling::bus::{BusChoice, OpenBus, Pacing};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Plant};
use crate::output::output_dir::{write_json, OutputDir};
use crate::output::plot::draw_panels;
use crate::output::trace::Trace;
use crate::studies::closed_loop::{run_on_bus, Experiment, NODES};
use crate::studies::half_car_run::check_on_the_road;
use crate::studies::transmissibility::log_frequencies;
use crate::studies::StudyError;
use crate::warning::warn;

/// What `tune` sweeps and how it judges.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneSpec {
    /// The relief settings to try.
    pub settings: Vec<ReliefSetting>,
    /// The inputs each setting is judged on.
    pub inputs: Vec<TuneInput>,
    /// What the recommendation minimises.
    pub criterion: Criterion,
    /// Simulated duration of each road input [s].
    pub duration_s: f64,
    /// Frequencies of the harmonic input (log-spaced, 0.5-10 Hz).
    pub harmonic_points: usize,
    /// Run the road inputs against live nodes on this bus (harmonic inputs always run
    /// in-process); `None`: everything in-process.
    pub bus: Option<BusChoice>,
}

/// `points` tuning factors evenly from `from` to `to` (one point: `from`).
pub fn tuning_factor_range(from: f64, to: f64, points: u32) -> Vec<ReliefSetting> {
    let n = points.max(1);
    let step = if n > 1 {
        (to - from) / f64::from(n - 1)
    } else {
        0.0
    };
    (0..n)
        .map(|i| ReliefSetting::TuningFactor(from + step * f64::from(i)))
        .collect()
}

/// Refuses a duration that ends before a road input reaches the front wheel (every metric
/// would be zero and the recommendation arbitrary) or, with the random road, after the car
/// has driven off its end.
pub fn check_inputs_reached(spec: &TuneSpec, config: &Config) -> Result<(), StudyError> {
    if spec.inputs.contains(&TuneInput::Road(Scenario::Random)) {
        check_on_the_road(config, Scenario::Random, spec.duration_s)?;
    }
    let reached_at_s = config.road.initial_distance_m / config.road.speed_m_s;
    let road = spec.inputs.iter().find(|i| matches!(i, TuneInput::Road(_)));
    match road {
        Some(input) if spec.duration_s <= reached_at_s => Err(StudyError::InputNotReached {
            duration_s: spec.duration_s,
            input: input.name(),
            reached_at_s,
        }),
        _ => Ok(()),
    }
}

/// The sweep, its table printed to `out` and its files written into `output`; false if it ran
/// to its end and still could recommend no setting. Once `cancel` is cancelled the settings in
/// progress stop; the finished ones are written, marked as stopped early, and none is
/// recommended.
pub fn tune(
    spec: &TuneSpec,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<bool, StudyError> {
    let (baseline, results) = evaluate_all(spec, config, cancel)?;
    let stopped_early = cancel.interruption();
    let best = match stopped_early {
        Some(_) => None,
        None => recommend(&results, spec.criterion),
    };
    let table = table(
        baseline.as_ref(),
        &spec.inputs,
        &results,
        spec.criterion,
        best,
    );
    writeln!(out, "{table}")?;
    let coupling = road_coupling(spec, config).name();
    writeln!(
        out,
        "road inputs, the baseline's and every setting's: {coupling} coupling"
    )?;
    print_verdict(spec, out, stopped_early, best, &results)?;
    for r in results.iter().chain(baseline.as_ref()) {
        for input in r.inputs.iter().filter(|i| i.error.is_some()) {
            writeln!(
                out,
                "{} on {}: {}",
                describe(r.setting),
                input.input,
                input.error.as_deref().unwrap_or("")
            )?;
        }
    }
    let file = TuneFile {
        criterion: spec.criterion,
        recommended: best.map(|i| results[i].setting),
        stopped_early: stopped_early.map(|reason| reason.to_string()),
        settings_planned: spec.settings.len(),
        road_coupling: road_coupling(spec, config),
        baseline_constant_orifice: baseline.as_ref(),
        settings: &results,
        ranking: ranking(
            baseline.as_ref(),
            &spec.inputs,
            &results,
            spec.criterion,
            best,
        ),
    };
    write_files(spec, output, out, &file)?;
    Ok(stopped_early.is_some() || best.is_some())
}

/// How the road inputs couple the plant to the dampers, the baseline's and every setting's:
/// sampled on a bus (one exchange per period is what a bus does), else the configuration's
/// design-study coupling.
pub fn road_coupling(spec: &TuneSpec, config: &Config) -> Coupling {
    match spec.bus {
        Some(_) => Coupling::Sampled,
        None => config.design_study_coupling(),
    }
}

/// The constant-orifice baseline and the finished settings.
fn evaluate_all(
    spec: &TuneSpec,
    config: &Config,
    cancel: &CancelToken,
) -> Result<(Option<SettingResult>, Vec<SettingResult>), StudyError> {
    let frequencies = log_frequencies(0.5, 10.0, spec.harmonic_points);
    let progress = ProgressBar::new(spec.settings.len() as u64 + 1);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} settings {elapsed_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // The baseline's road inputs run in-process, under the coupling the settings' run under.
    let mut baseline_config = *config;
    baseline_config.numerics.coupling = Some(road_coupling(spec, config));
    let in_process = |config: &Config, setting, kind| {
        let (inputs, duration_s) = (&spec.inputs, spec.duration_s);
        evaluate_in_process(
            config,
            setting,
            kind,
            inputs,
            duration_s,
            &frequencies,
            cancel,
        )
    };
    let file_setting = ReliefSetting::TuningFactor(config.relief.tuning_factor);
    let baseline = in_process(&baseline_config, file_setting, DamperKind::Constant).ok();
    progress.inc(1);
    let evaluated: Vec<Result<SettingResult, Interruption>> = match &spec.bus {
        None => spec
            .settings
            .par_iter()
            .map(|&setting| {
                let r = in_process(config, setting, DamperKind::Sequential);
                progress.inc(1);
                r
            })
            .collect(),
        Some(choice) => {
            let period = config.bus_exchange_period()?;
            let mut bus = choice.open(&NODES, period, None)?;
            let interface = choice.interface();
            let mut on_bus = |s| {
                let bus = &mut bus;
                let on = OnBus {
                    bus,
                    interface,
                    exchange_period: period,
                };
                evaluate_on_bus(config, s, spec, &frequencies, on, cancel)
            };
            evaluate_in_turn(&spec.settings, &progress, &mut on_bus)
        }
    };
    progress.finish_and_clear();
    let results = evaluated.into_iter().filter_map(Result::ok).collect();
    Ok((baseline, results))
}

/// The line that says what the sweep concluded.
fn print_verdict(
    spec: &TuneSpec,
    out: &mut impl Write,
    stopped_early: Option<Interruption>,
    best: Option<usize>,
    results: &[SettingResult],
) -> Result<(), StudyError> {
    match (stopped_early, best) {
        (Some(reason), _) => writeln!(
            out,
            "stopped early: {reason} after {} of {} settings; no setting is recommended",
            results.len(),
            spec.settings.len()
        )?,
        (None, Some(i)) => writeln!(
            out,
            "recommended by {}: {} (P12_0 front {:.4e} Pa, rear {:.4e} Pa)",
            spec.criterion.name(),
            describe(results[i].setting),
            results[i].relief_pressure_pa[0],
            results[i].relief_pressure_pa[1]
        )?,
        (None, None) => writeln!(out, "no setting can be recommended by {}: every setting failed an input or none defines the metric", spec.criterion.name())?,
    }
    Ok(())
}

/// tune.csv, metrics.json and tune.png.
fn write_files(
    spec: &TuneSpec,
    output: &mut OutputDir,
    out: &mut impl Write,
    file: &TuneFile<'_>,
) -> Result<(), StudyError> {
    let csv_path = output.file("tune.csv")?;
    write_csv(&csv_path, file.baseline_constant_orifice, file.settings)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let json = output.file("metrics.json")?;
    write_json(&json, file)?;
    writeln!(out, "wrote {}", json.display())?;
    let png = output.file("tune.png")?;
    let panels = panels(file.settings, &spec.inputs);
    match draw_panels(&png, &panels, sweep_label(&spec.settings), false) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no plot: {err}")),
    }
    Ok(())
}

/// Evaluates the settings one after the other (on one bus), none after an interruption.
fn evaluate_in_turn(
    settings: &[ReliefSetting],
    progress: &ProgressBar,
    evaluate: &mut dyn FnMut(ReliefSetting) -> Result<SettingResult, Interruption>,
) -> Vec<Result<SettingResult, Interruption>> {
    let mut results = Vec::with_capacity(settings.len());
    for &setting in settings {
        let result = evaluate(setting);
        progress.inc(1);
        let interrupted = result.is_err();
        results.push(result);
        if interrupted {
            break;
        }
    }
    results
}

/// The open bus of a tune against nodes, its name and its exchange period.
struct OnBus<'a> {
    bus: &'a mut OpenBus,
    interface: &'a str,
    exchange_period: ExchangePeriod,
}

/// One setting with its road inputs run against the nodes on `on.bus`.
fn evaluate_on_bus(
    config: &Config,
    setting: ReliefSetting,
    spec: &TuneSpec,
    frequencies: &[f64],
    on: OnBus<'_>,
    cancel: &CancelToken,
) -> Result<SettingResult, Interruption> {
    let OnBus {
        bus,
        interface,
        exchange_period,
    } = on;
    let config = config.with_relief(setting);
    let pacing = Pacing::Lockstep {
        timeout: Duration::from_secs(1),
        max_held_steps: 0,
    };
    let mut inputs = Vec::new();
    for &input in &spec.inputs {
        let result = match input {
            TuneInput::Road(scenario) => {
                let experiment = Experiment {
                    scenario,
                    kind: DamperKind::Sequential,
                    duration_s: spec.duration_s,
                    exchange_period,
                };
                let trace = Trace::new(HalfCar::STRUT_NAMES);
                match run_on_bus(&config, experiment, pacing, &mut *bus, interface, trace) {
                    Ok(done) => match done.error {
                        None => road_result(input, done.run.metrics),
                        Some(e) => failed(input, e.to_string()),
                    },
                    Err(e) => failed(input, e.to_string()),
                }
            }
            TuneInput::Harmonic => {
                let (kind, one) = (DamperKind::Sequential, [input]);
                let harmonic =
                    evaluate_in_process(&config, setting, kind, &one, 0.0, frequencies, cancel)?;
                inputs.extend(harmonic.inputs);
                continue;
            }
        };
        // A road run stops at the signal through the process's token (see run_on_bus).
        if let Some(reason) = cancel.interruption() {
            return Err(reason);
        }
        inputs.push(result);
    }
    Ok(setting_result(&config, setting, inputs))
}
