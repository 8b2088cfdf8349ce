//! `damper-host simulate`: the half-car over a road input with each damper, in-process.

use std::io::Write;
use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::DamperKind;
use damper_host::coupling::integrator::SimError;
use damper_host::model::road::Scenario;
use damper_host::output::output_dir::{OutputDir, WriteError};
use damper_host::output::trace::WriterPriority;
use damper_host::studies::simulate::{simulate_half_car_partial, HalfCarRun, DEFAULT_DURATION_S};

use super::half_car_output::{report, streaming_trace, LabelledRun};
use super::{
    finish_output, parse_duration, parse_tuning_factor, CommandError, DamperChoice, ModelArgs,
    OutputArgs,
};

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    /// Damper(s) to run; `both` prints them side by side with the change in %.
    #[arg(long, value_enum, default_value = "both")]
    damper: DamperChoice,
    /// Pressure-limiting tuning factor tf of the sequential damper (overrides the config file).
    #[arg(long, value_parser = parse_tuning_factor)]
    tf: Option<f64>,
    /// Simulated duration [s].
    #[arg(long, default_value_t = DEFAULT_DURATION_S, value_parser = parse_duration)]
    duration: f64,
    /// Output directory for CSV, PNG and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/simulate")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
}

/// Runs the scenario with each damper, prints the table, writes the files. Once `cancel` is
/// cancelled the run in progress stops; what was recorded is written, marked as stopped early.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load_with_tuning_factor(args.tf)?;
    config.check_run_size(args.duration, "command line (--duration)")?;
    let mut output = args.output.prepare(&args.out, "simulate")?;
    let result = simulate_into(args, &config, cancel, &mut output);
    finish_output(output, result, cancel.interruption().map(|i| i.to_string()))
}

/// The runs of `simulate`, written into `output`.
fn simulate_into(
    args: &Args,
    config: &damper_host::config::Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let mut runs: Vec<(DamperKind, HalfCarRun, PathBuf, Option<String>)> = Vec::new();
    for kind in args.damper.kinds() {
        if cancel.is_cancelled() {
            break;
        }
        let (trace, csv) = streaming_trace(output, args.scenario, kind, WriterPriority::Ordinary)?;
        let partial =
            simulate_half_car_partial(config, args.scenario, kind, args.duration, trace, cancel)?;
        if let Some(e) = partial.trace_error {
            return Err(WriteError::at(&csv, e).into());
        }
        let stopped_early = match partial.error {
            None => None,
            Some(e @ SimError::Interrupted { .. }) => Some(e.to_string()),
            Some(e) => return Err(e.into()),
        };
        runs.push((kind, partial.run, csv, stopped_early));
    }
    let labelled: Vec<LabelledRun<'_, ()>> = runs
        .iter()
        .map(|(kind, run, csv, stopped_early)| LabelledRun {
            kind: *kind,
            run,
            bus: None,
            stopped_early: stopped_early.clone(),
            csv: csv.clone(),
        })
        .collect();
    for (kind, _, _, stopped_early) in &runs {
        if let Some(reason) = stopped_early {
            writeln!(
                out,
                "{} run stopped early: {reason}; its outputs hold what it recorded",
                kind.name()
            )?;
        }
    }
    report(
        &mut out,
        output,
        config,
        args.scenario,
        args.duration,
        "in-process",
        &labelled,
    )
}
