//! `damper-host run`: the half-car closed loop with each strut's force from its damper node
//! over the bus (SocketCAN, or the in-process loopback test double).

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use damper_firmware::DamperGeometry;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::budget::Budget;
use damper_host::coupling::bus::candump;
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::response_time::{
    format_us, highest_safe_rate_hz, ExchangeSpec, ExchangeVerdict, DEFAULT_NODE_CLOCK_HZ,
};
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::{Pacing, Transport};
use damper_host::model::road::Scenario;
use damper_host::output::output_dir::OutputDir;
use damper_host::output::trace::WriterPriority;
use damper_host::studies::closed_loop::{run_on_bus, BusReport, ClosedLoopRun, Experiment, NODES};
use damper_host::studies::simulate::{HalfCarRun, DEFAULT_DURATION_S};
use damper_protocol::NodeId;
use damper_realtime::{AppliedRealTime, RealTimeOptions};

use super::half_car_output::{report, streaming_trace, LabelledRun};
use super::latency_plot::write_latency_histograms;
use super::{
    finish_output, parse_duration, parse_positive, parse_tuning_factor, CommandError, DamperChoice,
    ModelArgs, OutputArgs,
};

/// The `--bus` value that selects the in-process loopback test double.
pub const LOOPBACK: &str = "loopback";

/// Arguments of `run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// SocketCAN interface with damper nodes 0 (front) and 1 (rear) on it, or `loopback`
    /// for the in-process test double (codec in the path, no SocketCAN).
    #[arg(long, default_value = "vcan0")]
    bus: String,
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    /// Damper(s); `both` reconfigures the nodes between the two runs.
    #[arg(long, value_enum, default_value = "both")]
    damper: DamperChoice,
    /// Tuning factor tf of the sequential damper.
    #[arg(long, value_parser = parse_tuning_factor)]
    tf: Option<f64>,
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
    let mut config = args.model.load_with_tuning_factor(args.tf)?;
    if config.damper != DamperGeometry::PAPER {
        return Err("config: damper geometry must be the paper's when running against nodes \
                    (the node firmware carries it; only relief and valve settings travel on the bus)"
            .into());
    }
    let pacing = match args.rate {
        Some(rate) => {
            // The plant's step follows the rate: check it before anything else.
            config.numerics.exchange_period_s = 1.0 / rate;
            config.validate(&format!("command line (--rate {rate})"))?;
            let budget = Budget::new(args.bitrate, rate, NODES.len() as u32);
            writeln!(out, "schedulability: {}", budget.report())?;
            if !budget.fits() && !args.ignore_budget {
                return Err(format!(
                    "--rate {rate}: the frame set needs {:.1} % of a {} bit/s bus; lower the rate \
                     (highest: {:.0} Hz) or raise --bitrate",
                    budget.utilisation * 100.0,
                    args.bitrate,
                    budget.max_rate_hz()
                )
                .into());
            }
            let spec = ExchangeSpec {
                node_clock_hz: args.node_clock_hz,
                ..ExchangeSpec::new(args.bitrate, rate, NODES.len() as u32)
            };
            let exchange = spec.exchange_bound()?;
            writeln!(out, "response time: {}", exchange.summary())?;
            if exchange.verdict != ExchangeVerdict::OnTime && !args.ignore_budget {
                return Err(format!(
                    "--rate {rate}: worst-case Motion-to-Force latency {} exceeds 0.8 T = {}; \
                     lower the rate (highest safe: {}) or raise --bitrate",
                    format_us(exchange.worst_ns),
                    format_us(exchange.late_after_ns),
                    highest_safe_rate_hz(&spec).map_or("none".into(), |r| format!("{r} Hz"))
                )
                .into());
            }
            Pacing::RealTime {
                period: Duration::from_secs_f64(1.0 / rate),
                max_held_steps: args.max_held_steps.unwrap_or(50),
            }
        }
        None => {
            let rate = 1.0 / config.numerics.exchange_period_s;
            let budget = Budget::new(args.bitrate, rate, NODES.len() as u32);
            writeln!(
                out,
                "schedulability (lockstep, for reference): {}",
                budget.report()
            )?;
            Pacing::Lockstep {
                timeout: Duration::from_millis(args.timeout_ms),
                max_held_steps: args.max_held_steps.unwrap_or(0),
            }
        }
    };
    config.check_run_size(args.duration, "command line (--duration)")?;
    let mode = if args.rate.is_some() {
        "real-time"
    } else {
        "lockstep"
    };
    let applied = damper_realtime::apply(&args.realtime)?;
    writeln!(out, "real time: {applied}")?;
    let mut output = args.output.prepare(&args.out, "run")?;
    let result = run_and_write(args, &config, pacing, applied, mode, &mut output);
    let stopped = result.as_ref().ok().cloned().flatten();
    finish_output(output, result.map(|_| ()), stopped.clone())?;
    match stopped {
        // The outputs hold what was recorded; the exit status says the run failed.
        Some(reason) => Err(format!("{reason} (outputs written to {})", args.out.display()).into()),
        None => Ok(()),
    }
}

/// Runs each damper on the bus and writes the outputs into `output`; why a run stopped early,
/// if one did.
fn run_and_write(
    args: &Args,
    config: &Config,
    pacing: Pacing,
    applied: AppliedRealTime,
    mode: &str,
    output: &mut OutputDir,
) -> Result<Option<String>, CommandError> {
    let mut out = std::io::stdout().lock();
    let kinds = args.damper.kinds();
    let mut runs: Vec<(DamperKind, HalfCarRun, BusReport, PathBuf)> = Vec::new();
    let mut stopped: Option<String> = None;
    if args.bus == LOOPBACK {
        let period = Duration::from_secs_f64(config.numerics.exchange_period_s);
        let mut bus = LoopbackBus::paper_nodes(&NODES, period)?;
        bus.record_traffic();
        let bus = run_kinds(
            config,
            args,
            output,
            pacing,
            applied,
            &kinds,
            bus,
            "loopback",
            &mut runs,
            &mut stopped,
        )?;
        let log = output.file("traffic.log")?;
        write_loopback_log(&log, &bus, config.numerics.exchange_period_s)?;
    } else {
        let log = output.file("traffic.log")?;
        let transport = SocketTransport::open(&args.bus, Some(&log))?;
        let transport = run_kinds(
            config,
            args,
            output,
            pacing,
            applied,
            &kinds,
            transport,
            &args.bus,
            &mut runs,
            &mut stopped,
        )?;
        // Closing joins the logger thread: the candump log is complete on disk.
        transport.close()?;
        writeln!(out, "wrote {}", log.display())?;
    }
    for (kind, _, bus, _) in &runs {
        writeln!(
            out,
            "{} over {} ({}): {} exchanges in {:.2} s ({:.0}/s), {} late (held){}, {} stale discarded, \
             {} corrupt, {} deadline misses; latency p50 {} us, p99 {} us, p99.9 {} us, max {} us{}; \
             node steps {:?}",
            kind.name(),
            bus.interface,
            bus.mode,
            bus.exchanges,
            bus.wall_time_s,
            bus.exchanges_per_s,
            bus.late_held,
            if bus.degraded { ", DEGRADED" } else { "" },
            bus.stale_discarded,
            bus.corrupt,
            bus.deadline_misses,
            show(bus.latency_p50_us),
            show(bus.latency_p99_us),
            show(bus.latency_p99_9_us),
            show(bus.latency_max_us),
            wakeup(bus),
            bus.node_steps
        )?;
    }
    let labelled: Vec<LabelledRun<'_, BusReport>> = runs
        .iter()
        .map(|(kind, run, bus, csv)| LabelledRun {
            kind: *kind,
            run,
            bus: Some(bus),
            stopped_early: None,
            csv: csv.clone(),
        })
        .collect();
    let coupling = if args.bus == LOOPBACK {
        "loopback test double (codec in the path, not SocketCAN)".to_string()
    } else {
        format!("SocketCAN {}, {mode}", args.bus)
    };
    report(
        &mut out,
        output,
        config,
        args.scenario,
        args.duration,
        &coupling,
        &labelled,
    )?;
    for (kind, _, bus, _) in &runs {
        write_latency_histograms(&mut out, output.path(), args.scenario, *kind, bus)?;
    }
    Ok(stopped)
}

/// Runs each damper kind in turn on one transport, stopping after a run that stopped early;
/// hands the transport back.
#[allow(clippy::too_many_arguments)]
fn run_kinds<T: Transport>(
    config: &Config,
    args: &Args,
    output: &mut OutputDir,
    pacing: Pacing,
    applied: AppliedRealTime,
    kinds: &[DamperKind],
    mut transport: T,
    interface: &str,
    runs: &mut Vec<(DamperKind, HalfCarRun, BusReport, PathBuf)>,
    stopped: &mut Option<String>,
) -> Result<T, CommandError> {
    for &kind in kinds {
        let priority = match pacing {
            Pacing::RealTime { .. } => WriterPriority::Idle,
            Pacing::Lockstep { .. } => WriterPriority::Ordinary,
        };
        let (trace, csv) = streaming_trace(output, args.scenario, kind, priority)?;
        let experiment = Experiment {
            scenario: args.scenario,
            kind,
            duration_s: args.duration,
        };
        let mut result = run_on_bus(config, experiment, pacing, transport, interface, trace)?;
        result.report.realtime = Some(applied.clone());
        let failed = result.error.is_some();
        transport = keep(kind, result, csv, runs, stopped);
        if failed {
            break;
        }
    }
    Ok(transport)
}

/// Keeps a run's outputs and notes why it stopped early; hands back the transport.
fn keep<T>(
    kind: DamperKind,
    result: ClosedLoopRun<T>,
    csv: PathBuf,
    runs: &mut Vec<(DamperKind, HalfCarRun, BusReport, PathBuf)>,
    stopped: &mut Option<String>,
) -> T {
    if let Some(e) = &result.report.stopped_early {
        *stopped = Some(format!(
            "{} run stopped early: {e}; its time series up to then is in {}",
            kind.name(),
            csv.display()
        ));
    }
    runs.push((kind, result.run, result.report, csv));
    result.transport
}

fn show(value: Option<u32>) -> String {
    value.map_or_else(|| "-".to_string(), |v| v.to_string())
}

/// The host's wake-up lateness in real time, nothing in lockstep.
fn wakeup(bus: &BusReport) -> String {
    let h = &bus.wakeup_lateness_histogram;
    if h.count() == 0 {
        return String::new();
    }
    format!(
        "; wake-up lateness p50 {} us, p99 {} us, max {} us",
        show(h.percentile_us(50.0)),
        show(h.percentile_us(99.0)),
        show(h.percentile_us(100.0))
    )
}

fn write_loopback_log(
    path: &std::path::Path,
    bus: &LoopbackBus,
    period_s: f64,
) -> Result<(), CommandError> {
    // No wall clock on the loopback: stamp each frame with the exchange it belongs to.
    let mut text = String::new();
    let mut exchange = 0u64;
    for frame in bus.traffic() {
        if matches!(
            damper_protocol::FrameId::from_raw(frame.raw_id()),
            Some(damper_protocol::FrameId::Motion(NodeId::FRONT))
        ) {
            exchange += 1;
        }
        let at = std::time::UNIX_EPOCH + Duration::from_secs_f64(exchange as f64 * period_s);
        text.push_str(&candump::log_line(at, "loopback", frame));
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
