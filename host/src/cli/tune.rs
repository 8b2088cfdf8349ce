//! `damper-host tune`: sweep the relief setting, judge each on a set of inputs, recommend one.

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::ReliefSetting;
use damper_host::coupling::bus::BusChoice;
use damper_host::studies::tune::sweep::{
    check_inputs_reached, tune, tuning_factor_range, TuneSpec,
};
use damper_host::studies::tune::{Criterion, TuneInput};

use super::parse::{parse_positive, parse_tuning_factor};
use super::{CommandError, ModelArgs, OutputArgs};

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
    #[arg(long, value_parser = BusChoice::parse)]
    bus: Option<BusChoice>,
    /// Output directory for tune.csv, tune.png and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/tune")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
}

/// Runs the sweep; an error if it could recommend no setting.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load()?;
    if args.tf_from > args.tf_to {
        return Err(format!(
            "--tf-from ({}) must not exceed --tf-to ({})",
            args.tf_from, args.tf_to
        )
        .into());
    }
    let spec = TuneSpec {
        settings: planned_settings(args),
        inputs: args.inputs.clone(),
        criterion: args.criterion,
        duration_s: args.duration,
        harmonic_points: args.harmonic_points as usize,
        bus: args.bus.clone(),
    };
    check_inputs_reached(&spec, &config)?;
    let concluded = args.output.run_study(
        &args.out,
        "tune",
        |output, out| tune(&spec, &config, cancel, output, out),
        |_| cancel.interruption().map(|i| i.to_string()),
    )?;
    if !concluded {
        let out = args.out.display();
        return Err(format!("no setting recommended (outputs written to {out})").into());
    }
    Ok(())
}

/// The settings to try: --p12-0, --tf, or --tf-points evenly from --tf-from to --tf-to.
fn planned_settings(args: &Args) -> Vec<ReliefSetting> {
    if !args.p12_0.is_empty() {
        args.p12_0
            .iter()
            .map(|&p| ReliefSetting::ReliefPressure(p))
            .collect()
    } else if !args.tf.is_empty() {
        args.tf
            .iter()
            .map(|&tf| ReliefSetting::TuningFactor(tf))
            .collect()
    } else {
        tuning_factor_range(args.tf_from, args.tf_to, args.tf_points)
    }
}
