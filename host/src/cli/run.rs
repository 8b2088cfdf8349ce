//! `damper-host run`: the half-car closed loop with each strut's force from its damper node
//! over the bus (SocketCAN, or the in-process loopback test double).

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use damper_host::coupling::bus::response_time::DEFAULT_NODE_CLOCK_HZ;
use damper_host::coupling::bus::BusChoice;
use damper_host::model::road::Scenario;
use damper_host::studies::bus_runs::{
    check_geometry, plan_pacing, run_on_nodes, BusRunSpec, Timing,
};
use damper_host::studies::half_car_run::DEFAULT_DURATION_S;
use damper_realtime::RealTimeOptions;

use super::parse::{parse_duration, parse_positive};
use super::{CommandError, DamperArgs, ModelArgs, OutputArgs};

/// Arguments of `run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// SocketCAN interface with damper nodes 0 (front) and 1 (rear) on it, or `loopback`
    /// for the in-process test double (codec in the path, no SocketCAN).
    #[arg(long, default_value = "vcan0", value_parser = BusChoice::parse)]
    bus: BusChoice,
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    #[command(flatten)]
    dampers: DamperArgs,
    /// Lockstep: wait for every Force frame (deterministic). The default.
    #[arg(long, conflicts_with = "rate")]
    lockstep: bool,
    /// Real time at this exchange rate [Hz], paced on absolute deadlines.
    #[arg(long, value_parser = parse_positive)]
    rate: Option<f64>,
    /// Bus bitrate for the schedulability check [bit/s].
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(10_000..=1_000_000))]
    bitrate: u32,
    /// Run even if the schedulability checks fail (the bus-time budget, and the response-time
    /// check that the worst-case Motion-to-Force latency stays within 0.8 T; vcan has no bit
    /// timing, so benchmarks can go past what a real bus carries); both are still printed.
    #[arg(long)]
    ignore_budget: bool,
    /// Node core clock for the response-time check [Hz] (default: the STM32F405's 168 MHz).
    #[arg(long, default_value_t = DEFAULT_NODE_CLOCK_HZ, value_parser = parse_positive)]
    node_clock_hz: f64,
    /// Lockstep: longest wait for a node's Force frame [ms].
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    timeout_ms: u64,
    /// Consecutive steps per strut for which a missing Force frame is replaced by the
    /// strut's previous force (the run is flagged degraded) before the run is aborted.
    /// Default: 0 in lockstep (abort at the first missing frame), 50 in real time.
    #[arg(long)]
    max_held_steps: Option<u32>,
    /// Simulated duration [s].
    #[arg(long, default_value_t = DEFAULT_DURATION_S, value_parser = parse_duration)]
    duration: f64,
    /// Output directory for CSV, PNG, metrics.json and the candump log.
    #[arg(long, value_name = "DIR", default_value = "out/run")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Real-time settings of the exchange loop (applied before the bus is opened, so the
    /// receiver and logger threads inherit them).
    #[command(flatten)]
    realtime: RealTimeOptions,
}

/// Runs the closed loop and writes the same outputs as `simulate`, plus the traffic log.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let mut config = args.model.load_with_relief(args.dampers.relief_flag())?;
    check_geometry(&config)?;
    let spec = BusRunSpec {
        bus: args.bus.clone(),
        scenario: args.scenario,
        dampers: args.dampers.damper.clone(),
        duration_s: args.duration,
        timing: match args.rate {
            Some(rate_hz) => Timing::RealTime { rate_hz },
            None => Timing::Lockstep {
                timeout: Duration::from_millis(args.timeout_ms),
            },
        },
        max_held_steps: args.max_held_steps,
        bitrate_bit_s: args.bitrate,
        node_clock_hz: args.node_clock_hz,
        ignore_budget: args.ignore_budget,
    };
    let pacing = plan_pacing(&spec, &mut config, &mut out)?;
    config.check_run_size(args.duration, "command line (--duration)")?;
    let applied = damper_realtime::apply(&args.realtime)?;
    writeln!(out, "real time: {applied}")?;
    let stopped = args.output.run_study(
        &args.out,
        "run",
        |output, out| run_on_nodes(&spec, &config, pacing, &applied, output, out),
        Clone::clone,
    )?;
    match stopped {
        // The outputs hold what was recorded; the exit status says the run failed.
        Some(reason) => Err(format!("{reason} (outputs written to {})", args.out.display()).into()),
        None => Ok(()),
    }
}
