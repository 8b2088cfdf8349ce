//! `damper-host run`: the half-car closed loop with each strut's force from its damper node
//! over the bus (SocketCAN, or the in-process loopback test double).

mod pacing;

use std::io::Write;
use std::path::PathBuf;

use damper_host::config::Coupling;
use damper_host::coupling::bus::BusChoice;
use damper_host::model::road::Scenario;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::bus_runs::{
    check_geometry, plan_pacing, run_on_nodes, BusRunSpec, NodesOutcome,
};
use damper_host::studies::half_car_run::{check_on_the_road, DEFAULT_DURATION_S};
use damper_host::studies::StudyError;
use damper_host::warning::warn;
use damper_realtime::RealTimeOptions;

use super::parse::parse_duration;
use super::{CommandError, DamperArgs, Mdf4Args, ModelArgs, OutputArgs};
use pacing::PacingArgs;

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
    #[command(flatten)]
    pacing: PacingArgs,
    /// Simulated duration [s].
    #[arg(long, default_value_t = DEFAULT_DURATION_S, value_parser = parse_duration)]
    duration: f64,
    /// Output directory for CSV, PNG, metrics.json and the candump log.
    #[arg(long, value_name = "DIR", default_value = "out/run")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    mdf4: Mdf4Args,
    #[command(flatten)]
    model: ModelArgs,
    /// Real-time settings of the exchange loop (applied before the bus is opened, so the
    /// receiver and logger threads inherit them).
    #[command(flatten)]
    realtime: RealTimeOptions,
    /// Exit with status 1 when the run was degraded (late Force frames whose previous force was
    /// held), after writing its outputs; without it a degraded run is a warning on stderr and
    /// in the report, and exits 0.
    #[arg(long)]
    fail_on_degraded: bool,
}

/// Runs the closed loop and writes the same outputs as `simulate`, plus the traffic log.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = crate::cli::console::stdout();
    let mut config = args.model.load_with_relief(args.dampers.relief_flag())?;
    check_geometry(&config)?;
    let spec = BusRunSpec {
        bus: args.bus.clone(),
        scenario: args.scenario,
        dampers: args.dampers.damper.clone(),
        duration_s: args.duration,
        timing: args.pacing.timing(),
        max_held_steps: args.pacing.max_held_steps,
        bitrate_bit_s: args.pacing.bitrate,
        format: args.pacing.format(),
        node_clock_hz: args.pacing.node_clock_hz,
        ignore_budget: args.pacing.ignore_budget,
        mdf4: args.mdf4.mdf4,
    };
    let plan = plan_pacing(&spec, &mut config, &mut out)?;
    config.check_run_size(args.duration, "command line (--duration)")?;
    check_on_the_road(&config, args.scenario, args.duration).map_err(StudyError::from)?;
    let applied = damper_realtime::apply(&args.realtime)?;
    writeln!(out, "real time: {applied}")?;
    // Nodes on a bus answer once per exchange: a bus run is always sampled.
    let origin = ("run", &config, Coupling::Sampled);
    let outcome = args.output.run_study(
        &args.out,
        origin,
        |output, out| run_on_nodes(&spec, &config, plan, &applied, output, out),
        run_end,
    )?;
    let written = args.out.display();
    if let Some(reason) = outcome.stopped_early {
        // The outputs hold what was recorded; the exit status says the run failed.
        return Err(format!("{reason} (outputs written to {written})").into());
    }
    match outcome.degraded {
        Some(reason) if args.fail_on_degraded => {
            let why = "--fail-on-degraded";
            Err(
                format!("degraded real-time run: {reason} ({why}; outputs written to {written})")
                    .into(),
            )
        }
        Some(reason) => {
            warn(&format!(
                "warning: degraded real-time run: {reason} (outputs written to {written})"
            ));
            Ok(())
        }
        None => Ok(()),
    }
}

/// How the manifest records the runs' end: stopped early, degraded, or complete.
fn run_end(outcome: &NodesOutcome) -> RunEnd {
    match outcome {
        NodesOutcome {
            stopped_early: Some(reason),
            ..
        } => RunEnd::StoppedEarly(reason.clone()),
        NodesOutcome {
            degraded: Some(reason),
            ..
        } => RunEnd::Degraded(reason.clone()),
        _ => RunEnd::Complete,
    }
}
