//! `damper-host transmissibility`: steady-state displacement transmissibility sweeps.

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::DamperKind;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::transmissibility::sweep::{sweep, Start, SweepSpec};
use damper_host::studies::transmissibility::{Model, SteadyState};

use super::parse::{parse_dampers, parse_positive, parse_tuning_factor};
use super::{
    coupling_with_default, CommandError, CouplingArgs, ModelArgs, OutputArgs,
    DESIGN_STUDY_COUPLING_DEFAULT,
};

/// Arguments of `transmissibility`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("coupling", |a| coupling_with_default(a, DESIGN_STUDY_COUPLING_DEFAULT)))]
pub struct Args {
    /// Vehicle model.
    #[arg(long, value_enum, default_value = "1dof")]
    model: Model,
    /// Damper(s) to sweep: constant, sequential, or both.
    // `::std::vec::Vec`: one value that is a list, not a repeatable option (clap's rule).
    #[arg(long, default_value = "both", value_parser = parse_dampers)]
    damper: ::std::vec::Vec<DamperKind>,
    /// Tuning factor(s) tf of the sequential damper, comma-separated (e.g. 0.5,1,1.5)
    /// [default: the config file's relief setting, tf 1 without one].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = parse_tuning_factor)]
    tf: Vec<f64>,
    /// Lowest frequency [Hz].
    #[arg(long, default_value_t = 0.1, value_parser = parse_positive)]
    from: f64,
    /// Highest frequency [Hz].
    #[arg(long, default_value_t = 10.0, value_parser = parse_positive)]
    to: f64,
    /// Number of frequencies, log-spaced.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    points: u32,
    /// Initial state of each point: rest, or continuation up/down in frequency.
    #[arg(long, value_enum, default_value = "rest")]
    start: Start,
    /// Output directory for CSV, PNG and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/transmissibility")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    coupling: CouplingArgs,
    #[command(flatten)]
    model_args: ModelArgs,
}

/// Runs the sweep(s), writes CSV, PNG and metrics.json.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    if args.from >= args.to && args.points > 1 {
        return Err(format!("--from ({}) must be below --to ({})", args.from, args.to).into());
    }
    let steady = SteadyState::default();
    let lowest_hz = steady.lowest_frequency_hz();
    for (flag, hz) in [("--from", args.from), ("--to", args.to)] {
        if hz < lowest_hz {
            return Err(format!(
                "{flag} {hz} Hz: below {lowest_hz} Hz, where the {} periods a point needs take \
                 more than its {} s cap",
                steady.min_periods(),
                steady.max_time_s
            )
            .into());
        }
    }
    let config = args.coupling.apply(args.model_args.load()?);
    let spec = SweepSpec {
        model: args.model,
        dampers: args.damper.clone(),
        tuning_factors: args.tf.clone(),
        from_hz: args.from,
        to_hz: args.to,
        points: args.points as usize,
        start: args.start,
    };
    args.output.run_study(
        &args.out,
        ("transmissibility", &config, config.design_study_coupling()),
        |output, out| sweep(&spec, &config, cancel, output, out),
        |_| RunEnd::stopped_early_if(cancel.interruption().map(|i| i.to_string())),
    )
}
