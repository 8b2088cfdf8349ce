//! `damper-host dyno`: a damper dynamometer, in-process or against a node on a bus.

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::Coupling;
use damper_host::coupling::bus::BusChoice;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::dyno::rig::{check_drive, dyno, DynoSpec};
use damper_protocol::NodeId;

use super::parse::parse_positive;
use super::{CommandError, DamperArgs, ModelArgs, OutputArgs};

/// Arguments of `dyno`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `in-process` (the firmware core called directly), `loopback` (the node runtime through
    /// the codec, test double) or a SocketCAN interface with the node on it.
    // `::std::option::Option`: `in-process` is a value of its own (clap's rule).
    #[arg(long, default_value = "in-process", value_parser = parse_dyno_bus)]
    bus: ::std::option::Option<BusChoice>,
    /// Node id on the bus (0 = front, 1 = rear); also picks the axle spring for --tf.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=1))]
    node: u8,
    /// Displacement amplitude [m].
    #[arg(long, default_value_t = 0.025, value_parser = parse_positive)]
    amplitude: f64,
    /// Frequencies [Hz], comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = parse_positive, default_value = "0.5,1,2,4,8")]
    freq: Vec<f64>,
    /// Recorded cycles per frequency (after one warm-up cycle).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    cycles: u32,
    #[command(flatten)]
    dampers: DamperArgs,
    /// Output directory for dyno.csv, dyno.png and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/dyno")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
}

/// Parses `--bus`: `in-process` (no bus), or a bus (see [`BusChoice::parse`]).
fn parse_dyno_bus(text: &str) -> Result<Option<BusChoice>, std::convert::Infallible> {
    match text {
        "in-process" => Ok(None),
        bus => BusChoice::parse(bus).map(Some),
    }
}

/// Runs the dyno and writes its files.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load_with_relief(args.dampers.relief_flag())?;
    let spec = DynoSpec {
        bus: args.bus.clone(),
        node: NodeId::new(args.node).ok_or("node id out of range")?,
        amplitude_m: args.amplitude,
        frequencies_hz: args.freq.clone(),
        cycles: args.cycles,
        dampers: args.dampers.damper.clone(),
    };
    check_drive(&spec, &config)?;
    args.output.run_study(
        &args.out,
        // The dyno's dampers answer once per period, in-process or on a bus: sampled.
        ("dyno", &config, Coupling::Sampled),
        |output, out| dyno(&spec, &config, cancel, output, out),
        |_| RunEnd::stopped_early_if(cancel.interruption().map(|i| i.to_string())),
    )
}
