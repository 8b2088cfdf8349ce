//! `damper-host simulate`: the half-car (or the 1-DOF system) over a road input with each
//! damper, in-process.

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::Coupling;
use damper_host::model::road::Scenario;
use damper_host::model::Model;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::half_car_run::{check_on_the_road, DEFAULT_DURATION_S};
use damper_host::studies::simulate::{simulate, SimulateSpec};
use damper_host::studies::StudyError;

use super::parse::parse_duration;
use super::{
    coupling_with_default, CommandError, CouplingArgs, DamperArgs, Mdf4Args, ModelArgs, OutputArgs,
    SIMULATE_COUPLING_DEFAULT,
};

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("coupling", |a| coupling_with_default(a, SIMULATE_COUPLING_DEFAULT)))]
pub struct Args {
    /// Vehicle model: the half-car, or the 1-DOF system of paper Table 1 (its base follows the
    /// road under the front wheel; sampled coupling only).
    #[arg(long, value_enum, default_value = "halfcar")]
    model: Model,
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    #[command(flatten)]
    dampers: DamperArgs,
    /// Simulated duration [s].
    #[arg(long, default_value_t = DEFAULT_DURATION_S, value_parser = parse_duration)]
    duration: f64,
    /// Output directory for CSV, PNG and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/simulate")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    mdf4: Mdf4Args,
    #[command(flatten)]
    coupling: CouplingArgs,
    #[command(flatten)]
    model_args: ModelArgs,
}

/// Runs the scenario with each damper, prints the table, writes the files; once `cancel` is
/// cancelled what was recorded is written, marked as stopped early.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.coupling.apply(
        args.model_args
            .load_with_relief(args.dampers.relief_flag())?,
    );
    config.check_run_size(args.duration, "command line (--duration)")?;
    check_on_the_road(&config, args.scenario, args.duration).map_err(StudyError::from)?;
    let spec = SimulateSpec {
        model: args.model,
        scenario: args.scenario,
        dampers: args.dampers.damper.clone(),
        duration_s: args.duration,
        mdf4: args.mdf4.mdf4,
    };
    args.output.run_study(
        &args.out,
        ("simulate", &config, config.coupling_or(Coupling::Sampled)),
        |output, out| simulate(&spec, &config, cancel, output, out),
        |_| RunEnd::stopped_early_if(cancel.interruption().map(|i| i.to_string())),
    )
}
