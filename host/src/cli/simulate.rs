//! `damper-host simulate`: the half-car over a road input with each damper, in-process.

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::DamperKind;
use damper_host::model::road::Scenario;
use damper_host::studies::simulate::{simulate, SimulateSpec, DEFAULT_DURATION_S};

use super::{
    finish_output, parse_dampers, parse_duration, parse_tuning_factor, tf_flag, CommandError,
    ModelArgs, OutputArgs,
};

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    /// Damper(s) to run: constant, sequential, or both (side by side with the change in %).
    // `::std::vec::Vec`: one value that is a list, not a repeatable option (clap's rule).
    #[arg(long, default_value = "both", value_parser = parse_dampers)]
    damper: ::std::vec::Vec<DamperKind>,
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

/// Runs the scenario with each damper, prints the table, writes the files.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load_with_relief(tf_flag(args.tf))?;
    config.check_run_size(args.duration, "command line (--duration)")?;
    let spec = SimulateSpec {
        scenario: args.scenario,
        dampers: args.damper.clone(),
        duration_s: args.duration,
    };
    let mut output = args.output.prepare(&args.out, "simulate")?;
    let result = simulate(
        &spec,
        &config,
        cancel,
        &mut output,
        &mut std::io::stdout().lock(),
    );
    let stopped_early = cancel.interruption().map(|i| i.to_string());
    finish_output(output, result.map_err(Into::into), stopped_early)
}
