//! `damper-host simulate`: the half-car over a road input with each damper, in-process.

use std::path::PathBuf;

use damper_host::road::Scenario;
use damper_host::simulate::{simulate_half_car_traced, HalfCarRun, DEFAULT_DURATION_S};

use super::half_car_output::{report, streaming_trace, LabelledRun};
use super::{parse_duration, parse_tuning_factor, CommandError, DamperChoice, ModelArgs};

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
    model: ModelArgs,
}

/// Runs the scenario with each damper, prints the table, writes the files.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let config = args.model.load_with_tuning_factor(args.tf)?;
    let kinds = args.damper.kinds();
    let mut runs: Vec<(HalfCarRun, PathBuf)> = Vec::new();
    for &kind in &kinds {
        let (trace, csv) = streaming_trace(&args.out, args.scenario, kind)?;
        runs.push((
            simulate_half_car_traced(&config, args.scenario, kind, args.duration, trace)?,
            csv,
        ));
    }
    let labelled: Vec<LabelledRun<'_, ()>> = kinds
        .iter()
        .zip(&runs)
        .map(|(&kind, (run, csv))| LabelledRun {
            kind,
            run,
            bus: None,
            csv: csv.clone(),
        })
        .collect();
    report(
        &mut out,
        &args.out,
        &config,
        args.scenario,
        args.duration,
        "in-process",
        &labelled,
    )
}
