//! `damper-host tune`: sweep the relief setting, judge each on a set of inputs, recommend one.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use damper_host::cancel::{CancelToken, Interruption};
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::{Pacing, Transport};
use damper_host::model::{HalfCar, Plant};
use damper_host::output::output_dir::{number_cell, write_json, OutputDir, WriteError};
use damper_host::output::plot::{draw_panels, Panel, Series};
use damper_host::output::trace::Trace;
use damper_host::studies::closed_loop::{run_on_bus, Experiment, NODES};
use damper_host::studies::transmissibility::log_frequencies;
use damper_host::studies::tune::{
    evaluate_in_process, failed, recommend, road_result, setting_result, Criterion, InputResult,
    Setting, SettingResult, TuneInput,
};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use super::{
    finish_output, parse_positive, parse_tuning_factor, CommandError, ModelArgs, OutputArgs,
};

/// Arguments of `tune`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Tuning factors to try, comma-separated (default: --tf-from..--tf-to in --tf-points).
    #[arg(long, value_delimiter = ',', value_parser = parse_tuning_factor, conflicts_with = "p12_0")]
    tf: Vec<f64>,
    /// Lowest tuning factor of the default sweep.
    #[arg(long, default_value_t = 0.5, value_parser = parse_tuning_factor)]
    tf_from: f64,
    /// Highest tuning factor of the default sweep.
    #[arg(long, default_value_t = 2.0, value_parser = parse_tuning_factor)]
    tf_to: f64,
    /// Number of tuning factors of the default sweep (evenly spaced).
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u32).range(1..=200))]
    tf_points: u32,
    /// Relief pressures (P12)_0 [Pa] to try on both axles instead of tuning factors.
    #[arg(long = "p12-0", value_delimiter = ',', value_parser = parse_positive)]
    p12_0: Vec<f64>,
    /// Inputs each setting is judged on: half-round, sine-bump, ramp, random (ISO 8608, see
    /// [road] in the config), harmonic (half-car transmissibility).
    #[arg(long, value_delimiter = ',', value_parser = TuneInput::parse,
          default_value = "half-round,sine-bump,ramp,harmonic")]
    inputs: Vec<TuneInput>,
    /// What the recommendation minimises (mean over the inputs that define it). Default:
    /// ISO 2631-1 W_k-weighted RMS acceleration of the C.G. (ride comfort).
    #[arg(long, value_enum, default_value = "wk-rms")]
    criterion: Criterion,
    /// Simulated duration of each road input [s].
    #[arg(long, default_value_t = 5.0, value_parser = parse_positive)]
    duration: f64,
    /// Frequencies of the harmonic input (log-spaced, 0.5-10 Hz).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=200))]
    harmonic_points: u32,
    /// Run the road inputs against live nodes on this bus (`loopback` for the in-process test
    /// double, or a SocketCAN interface); harmonic inputs always run in-process.
    #[arg(long)]
    bus: Option<String>,
    /// Output directory for tune.csv, tune.png and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/tune")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(Serialize)]
struct TuneFile<'a> {
    criterion: Criterion,
    recommended: Option<Setting>,
    /// Why the sweep stopped before every setting was evaluated (`null` if it did not); its
    /// `settings` are the ones finished, and nothing is recommended.
    stopped_early: Option<String>,
    settings_planned: usize,
    baseline_constant_orifice: Option<&'a SettingResult>,
    settings: &'a [SettingResult],
}

/// Runs the sweep. Once `cancel` is cancelled the settings in progress stop; the finished ones
/// are written, marked as stopped early, and none is recommended.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load()?;
    if args.tf_from > args.tf_to {
        return Err(format!(
            "--tf-from ({}) must not exceed --tf-to ({})",
            args.tf_from, args.tf_to
        )
        .into());
    }
    check_inputs_reached(args, &config)?;
    let mut output = args.output.prepare(&args.out, "tune")?;
    let result = tune_into(args, &config, cancel, &mut output);
    let stopped_early = cancel.interruption().map(|i| i.to_string());
    let concluded = matches!(result, Ok(true));
    finish_output(output, result.map(|_| ()), stopped_early)?;
    if !concluded {
        return Err(format!(
            "no setting recommended (outputs written to {})",
            args.out.display()
        )
        .into());
    }
    Ok(())
}

/// Refuses a `--duration` that ends before a road input reaches the front wheel: every metric
/// would be zero and the recommendation arbitrary.
fn check_inputs_reached(args: &Args, config: &Config) -> Result<(), CommandError> {
    let reached_at_s = config.road.initial_distance_m / config.road.speed_m_s;
    let road = args.inputs.iter().find(|i| matches!(i, TuneInput::Road(_)));
    match road {
        Some(input) if args.duration <= reached_at_s => Err(format!(
            "--duration {}: the {} input reaches the front wheel only at t = {reached_at_s:.4} s \
             (l_i / V); a shorter run measures nothing",
            args.duration,
            input.name()
        )
        .into()),
        _ => Ok(()),
    }
}

/// The sweep, written into `output`; false if it ran to its end and still could recommend
/// no setting.
fn tune_into(
    args: &Args,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
) -> Result<bool, CommandError> {
    let mut out = std::io::stdout().lock();
    let config = *config;
    let settings = planned_settings(args);
    let frequencies = log_frequencies(0.5, 10.0, args.harmonic_points as usize);
    let progress = ProgressBar::new(settings.len() as u64 + 1);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} settings {elapsed_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let baseline = evaluate_in_process(
        &config,
        Setting::TuningFactor(config.relief.tuning_factor),
        DamperKind::Constant,
        &args.inputs,
        args.duration,
        &frequencies,
        cancel,
    )
    .ok();
    progress.inc(1);
    let evaluated: Vec<Result<SettingResult, Interruption>> = match &args.bus {
        None => settings
            .par_iter()
            .map(|&setting| {
                let r = evaluate_in_process(
                    &config,
                    setting,
                    DamperKind::Sequential,
                    &args.inputs,
                    args.duration,
                    &frequencies,
                    cancel,
                );
                progress.inc(1);
                r
            })
            .collect(),
        Some(bus) if bus == super::run::LOOPBACK => {
            let period = Duration::from_secs_f64(config.numerics.exchange_period_s);
            let mut transport = LoopbackBus::paper_nodes(&NODES, period)?;
            let mut on_bus =
                |s| evaluate_on_bus(&config, s, args, &frequencies, &mut transport, bus, cancel);
            evaluate_in_turn(&settings, &progress, &mut on_bus)
        }
        Some(bus) => {
            let mut transport = SocketTransport::open(bus, None)?;
            let mut on_bus =
                |s| evaluate_on_bus(&config, s, args, &frequencies, &mut transport, bus, cancel);
            evaluate_in_turn(&settings, &progress, &mut on_bus)
        }
    };
    progress.finish_and_clear();
    let results: Vec<SettingResult> = evaluated.into_iter().filter_map(Result::ok).collect();
    let stopped_early = cancel.interruption();

    let best = match stopped_early {
        Some(_) => None,
        None => recommend(&results, args.criterion),
    };
    writeln!(
        out,
        "{}",
        table(
            baseline.as_ref(),
            &args.inputs,
            &results,
            args.criterion,
            best
        )
    )?;
    match (stopped_early, best) {
        (Some(reason), _) => writeln!(
            out,
            "stopped early: {reason} after {} of {} settings; no setting is recommended",
            results.len(),
            settings.len()
        )?,
        (None, Some(i)) => writeln!(
            out,
            "recommended by {:?}: {} (P12_0 front {:.4e} Pa, rear {:.4e} Pa)",
            args.criterion,
            describe(results[i].setting),
            results[i].relief_pressure_pa[0],
            results[i].relief_pressure_pa[1]
        )?,
        (None, None) => writeln!(out, "no setting can be recommended by {:?}: every setting failed an input or none defines the metric", args.criterion)?,
    }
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

    let csv_path = output.file("tune.csv")?;
    write_csv(&csv_path, baseline.as_ref(), &results)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let json = output.file("metrics.json")?;
    write_json(
        &json,
        &TuneFile {
            criterion: args.criterion,
            recommended: best.map(|i| results[i].setting),
            stopped_early: stopped_early.map(|reason| reason.to_string()),
            settings_planned: settings.len(),
            baseline_constant_orifice: baseline.as_ref(),
            settings: &results,
        },
    )?;
    writeln!(out, "wrote {}", json.display())?;
    let png = output.file("tune.png")?;
    match draw_panels(
        &png,
        &panels(&results, &args.inputs),
        sweep_label(&settings),
        false,
    ) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => eprintln!("warning: no plot: {err}"),
    }
    Ok(stopped_early.is_some() || best.is_some())
}

/// The settings to try: --p12-0, --tf, or --tf-points evenly from --tf-from to --tf-to.
fn planned_settings(args: &Args) -> Vec<Setting> {
    if !args.p12_0.is_empty() {
        args.p12_0
            .iter()
            .map(|&p| Setting::ReliefPressure(p))
            .collect()
    } else if !args.tf.is_empty() {
        args.tf
            .iter()
            .map(|&tf| Setting::TuningFactor(tf))
            .collect()
    } else {
        let n = args.tf_points.max(1);
        (0..n)
            .map(|i| {
                let step = if n > 1 {
                    (args.tf_to - args.tf_from) / f64::from(n - 1)
                } else {
                    0.0
                };
                Setting::TuningFactor(args.tf_from + step * f64::from(i))
            })
            .collect()
    }
}

/// Evaluates the settings one after the other (on one bus), none after an interruption.
fn evaluate_in_turn(
    settings: &[Setting],
    progress: &ProgressBar,
    evaluate: &mut dyn FnMut(Setting) -> Result<SettingResult, Interruption>,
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

fn evaluate_on_bus<T: Transport>(
    config: &Config,
    setting: Setting,
    args: &Args,
    frequencies: &[f64],
    transport: &mut T,
    interface: &str,
    cancel: &CancelToken,
) -> Result<SettingResult, Interruption> {
    let config = setting.apply(config);
    let pacing = Pacing::Lockstep {
        timeout: Duration::from_secs(1),
        max_held_steps: 0,
    };
    let mut inputs = Vec::new();
    for &input in &args.inputs {
        let result = match input {
            TuneInput::Road(scenario) => {
                let borrowed = BorrowedTransport(transport);
                match run_on_bus(
                    &config,
                    Experiment {
                        scenario,
                        kind: DamperKind::Sequential,
                        duration_s: args.duration,
                    },
                    pacing,
                    borrowed,
                    interface,
                    Trace::new(HalfCar::STRUT_NAMES),
                ) {
                    Ok(done) => match done.error {
                        None => road_result(input, done.run.metrics),
                        Some(e) => failed(input, e.to_string()),
                    },
                    Err(e) => failed(input, e.to_string()),
                }
            }
            TuneInput::Harmonic => {
                let harmonic = evaluate_in_process(
                    &config,
                    setting,
                    DamperKind::Sequential,
                    &[input],
                    0.0,
                    frequencies,
                    cancel,
                )?;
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

/// Lends a transport to one run without giving it up.
struct BorrowedTransport<'a, T>(&'a mut T);

impl<T: Transport> Transport for BorrowedTransport<'_, T> {
    fn send(
        &mut self,
        frame: &damper_host::coupling::bus::BusFrame,
    ) -> Result<(), damper_host::coupling::LinkError> {
        self.0.send(frame)
    }
    fn receive_until(
        &mut self,
        deadline: std::time::Instant,
    ) -> Result<Option<damper_host::coupling::bus::Received>, damper_host::coupling::LinkError>
    {
        self.0.receive_until(deadline)
    }
}

fn describe(setting: Setting) -> String {
    match setting {
        Setting::TuningFactor(tf) => format!("tf = {tf:.3}"),
        Setting::ReliefPressure(p) => format!("P12_0 = {p:.4e} Pa"),
    }
}

fn sweep_label(settings: &[Setting]) -> &'static str {
    match settings.first() {
        Some(Setting::ReliefPressure(_)) => "relief pressure P12_0 [Pa]",
        _ => "tuning factor tf [-]",
    }
}

fn cell(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), number_cell)
}

fn table(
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
        format!("{criterion:?}")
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

fn panels(results: &[SettingResult], inputs: &[TuneInput]) -> Vec<Panel> {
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
                y_label: format!("[{unit}]"),
                series,
            })
        })
        .collect()
}

fn write_csv(
    path: &std::path::Path,
    baseline: Option<&SettingResult>,
    results: &[SettingResult],
) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_path(path).map_err(|e| WriteError::at(path, e))?;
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
            Setting::TuningFactor(tf) => format!("{tf}"),
            Setting::ReliefPressure(_) => String::new(),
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
