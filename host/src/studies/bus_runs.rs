//! The `run` study: the half-car closed loop against damper nodes on a bus, each damper in
//! turn, after checking that the bus can carry the exchange rate; the same outputs as
//! `simulate`, plus the bus figures, the latency histograms and the traffic log.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use damper_firmware::DamperGeometry;
use damper_realtime::AppliedRealTime;

use super::closed_loop::{mode_name, run_on_bus, BusFigures, Experiment, NODES};
use super::half_car_outputs::{
    streaming_trace, write_mdf4, write_outputs, LabelledRun, RunContext,
};
use super::half_car_run::HalfCarRun;
use super::latency_plot::write_latency_histograms;
use super::StudyError;
use crate::config::{Config, Coupling, DamperKind};
use crate::coupling::bus::budget::{Budget, BusFormat};
use crate::coupling::bus::exchange_period::ExchangePeriod;
use crate::coupling::bus::response_time::{
    format_us, highest_safe_rate_hz, ExchangeSpec, ExchangeVerdict,
};
use crate::coupling::bus::{BusChoice, FrameFormat, OpenBus, Pacing};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Model, Plant};
use crate::output::coupling_record::CouplingRecord;
use crate::output::output_dir::OutputDir;
use crate::output::run_mdf4::TrafficLog;
use crate::output::trace::WriterPriority;

/// How the exchanges are paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// Wait for every Force frame (deterministic).
    Lockstep {
        /// Longest wait for a node's Force frame.
        timeout: Duration,
    },
    /// Real time at this exchange rate, paced on absolute deadlines.
    RealTime {
        /// Exchanges per second [Hz]; the plant's exchange period follows it.
        rate_hz: f64,
    },
}

/// What `run` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct BusRunSpec {
    /// The bus with damper nodes 0 (front) and 1 (rear) on it.
    pub bus: BusChoice,
    /// Road input.
    pub scenario: Scenario,
    /// Dampers, one run each (the nodes are reconfigured between them).
    pub dampers: Vec<DamperKind>,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Pacing of the exchanges.
    pub timing: Timing,
    /// Steps a missing Force frame may be replaced by the previous force before the run is
    /// aborted (default: 0 in lockstep, 50 in real time).
    pub max_held_steps: Option<u32>,
    /// Bus bitrate for the schedulability checks [bit/s] (on CAN FD the arbitration
    /// phase's).
    pub bitrate_bit_s: u32,
    /// The frame set exchanged, and the timing the checks use: classic CAN, or CAN FD with
    /// its data bitrate.
    pub format: BusFormat,
    /// Node core clock for the response-time check [Hz].
    pub node_clock_hz: f64,
    /// Run even if the schedulability checks fail (they are still printed).
    pub ignore_budget: bool,
    /// Whether to write `run.mf4` too (the time series and the traffic log).
    pub mdf4: bool,
}

impl BusRunSpec {
    /// The frame set on the bus.
    pub fn frame_format(&self) -> FrameFormat {
        match self.format {
            BusFormat::Classic => FrameFormat::Classic,
            BusFormat::Fd { .. } => FrameFormat::Fd,
        }
    }
}

/// Why `run` refuses to start.
#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    /// The configuration's damper geometry differs from the one the nodes carry.
    #[error(
        "config: damper geometry must be the paper's when running against nodes (the node \
         firmware carries it; only relief and valve settings travel on the bus)"
    )]
    GeometryNotPaper,
    /// The frame set needs more of the bus than there is.
    #[error(
        "--rate {rate_hz}: the frame set needs {:.1} % of a {bitrate_bit_s} bit/s bus; lower the \
         rate (highest: {max_rate_hz:.0} Hz) or raise --bitrate",
        utilisation * 100.0
    )]
    OverBudget {
        /// The rate asked for [Hz].
        rate_hz: f64,
        /// Share of the bus the frame set needs [-].
        utilisation: f64,
        /// Bitrate [bit/s].
        bitrate_bit_s: u32,
        /// Highest rate that fits [Hz].
        max_rate_hz: f64,
    },
    /// The worst-case Motion-to-Force latency passes the late threshold.
    #[error(
        "--rate {rate_hz}: worst-case Motion-to-Force latency {worst} exceeds 0.8 T = {late_after}; \
         lower the rate (highest safe: {highest_safe}) or raise --bitrate"
    )]
    TooLate {
        /// The rate asked for [Hz].
        rate_hz: f64,
        /// Worst-case latency, formatted.
        worst: String,
        /// Late threshold, formatted.
        late_after: String,
        /// Highest safe rate, or "none".
        highest_safe: String,
    },
}

/// Refuses a configuration whose damper geometry is not the paper's: the node firmware
/// carries the geometry; only relief and valve settings travel on the bus.
pub fn check_geometry(config: &Config) -> Result<(), StudyError> {
    if config.damper == DamperGeometry::PAPER {
        Ok(())
    } else {
        Err(ScheduleError::GeometryNotPaper.into())
    }
}

/// How a run against nodes is paced, at which exchange period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    /// Lockstep or real time.
    pub pacing: Pacing,
    /// The exchange period, made once here: the plant's step, the nodes' step, the pacing's
    /// period and the checks' rate.
    pub exchange_period: ExchangePeriod,
}

/// The pacing and exchange period of `spec`, after its schedulability checks (printed to
/// `out`). The period is made here, once, from the rate in real time (the configuration's
/// `numerics.exchange_period_s` is set to it) or from the configuration in lockstep; either
/// is refused unless it is a whole number of microseconds, as the nodes step.
pub fn plan_pacing(
    spec: &BusRunSpec,
    config: &mut Config,
    out: &mut impl Write,
) -> Result<RunPlan, StudyError> {
    let nodes = NODES.len() as u32;
    match spec.timing {
        Timing::RealTime { rate_hz } => {
            // The plant's step follows the rate: check it before anything else.
            let exchange_period = ExchangePeriod::from_rate_hz(rate_hz)?;
            config.numerics.exchange_period_s = exchange_period.secs_f64();
            config.validate(&format!("command line (--rate {rate_hz})"))?;
            check_schedule(spec, rate_hz, exchange_period, out)?;
            Ok(RunPlan {
                pacing: Pacing::RealTime {
                    period: exchange_period.duration(),
                    max_held_steps: spec.max_held_steps.unwrap_or(50),
                },
                exchange_period,
            })
        }
        Timing::Lockstep { timeout } => {
            let exchange_period = config.bus_exchange_period()?;
            let rate_hz = exchange_period.rate_hz();
            let budget = Budget::with_format(spec.format, spec.bitrate_bit_s, rate_hz, nodes);
            writeln!(
                out,
                "schedulability (lockstep, for reference): {}",
                budget.report()
            )?;
            Ok(RunPlan {
                pacing: Pacing::Lockstep {
                    timeout,
                    max_held_steps: spec.max_held_steps.unwrap_or(0),
                },
                exchange_period,
            })
        }
    }
}

/// The bus-time budget and the response-time bound at `period` (`--rate rate_hz`, named in
/// the errors), printed; an error if either fails and `spec` does not say to run anyway.
fn check_schedule(
    spec: &BusRunSpec,
    rate_hz: f64,
    period: ExchangePeriod,
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let (bitrate_bit_s, nodes) = (spec.bitrate_bit_s, NODES.len() as u32);
    let budget = Budget::with_format(spec.format, bitrate_bit_s, period.rate_hz(), nodes);
    writeln!(out, "schedulability: {}", budget.report())?;
    if !budget.fits() && !spec.ignore_budget {
        return Err(ScheduleError::OverBudget {
            rate_hz,
            utilisation: budget.utilisation,
            bitrate_bit_s,
            max_rate_hz: budget.max_rate_hz(),
        }
        .into());
    }
    let exchange_spec = ExchangeSpec {
        node_clock_hz: spec.node_clock_hz,
        format: spec.format,
        ..ExchangeSpec::new(bitrate_bit_s, period.rate_hz(), nodes)
    };
    let exchange = exchange_spec.exchange_bound()?;
    writeln!(out, "response time: {}", exchange.summary())?;
    if exchange.verdict != ExchangeVerdict::OnTime && !spec.ignore_budget {
        return Err(ScheduleError::TooLate {
            rate_hz,
            worst: format_us(exchange.worst_ns),
            late_after: format_us(exchange.late_after_ns),
            highest_safe: highest_safe_rate_hz(&exchange_spec)
                .map_or("none".into(), |r| format!("{r} Hz")),
        }
        .into());
    }
    Ok(())
}

/// One damper's run on the bus, kept for the outputs.
struct BusRun {
    kind: DamperKind,
    run: HalfCarRun,
    bus: BusFigures,
    csv: PathBuf,
    /// Whether the run ended with an error (the next damper is then not run).
    failed: bool,
}

/// How the runs against the nodes ended, when they wrote their outputs.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NodesOutcome {
    /// Why a run stopped early, if one did (the runs after it were not made).
    pub stopped_early: Option<String>,
    /// Why the runs were degraded, if one was: late Force frames whose previous forces were
    /// held, counted per damper ("sequential run: 34 late Force frames of 10000 ...").
    pub degraded: Option<String>,
}

/// Runs each damper of `spec` on the bus with `pacing` and writes the outputs into `output`;
/// whether a run stopped early or was degraded.
pub fn run_on_nodes(
    spec: &BusRunSpec,
    config: &Config,
    plan: RunPlan,
    applied: &AppliedRealTime,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<NodesOutcome, StudyError> {
    let log = output.file("traffic.log")?;
    let RunPlan {
        pacing,
        exchange_period,
    } = plan;
    let mut bus = spec
        .bus
        .open_as(spec.frame_format(), &NODES, exchange_period, Some(&log))?;
    let mut runs = Vec::new();
    let mut stopped = None;
    for &kind in &spec.dampers {
        let run = run_one(spec, config, plan, applied, output, kind, &mut bus)?;
        if let Some(e) = &run.bus.stopped_early {
            stopped = Some(format!(
                "{} run stopped early: {e}; its time series up to then is in {}",
                kind.name(),
                run.csv.display()
            ));
        }
        let failed = run.failed;
        runs.push(run);
        if failed {
            break;
        }
    }
    bus.close(exchange_period)?;
    if matches!(spec.bus, BusChoice::SocketCan(_)) {
        writeln!(out, "wrote {}", log.display())?;
    }
    for run in &runs {
        print_bus_figures(out, run.kind, &run.bus)?;
    }
    write_run_outputs(spec, config, pacing, output, out, &runs, &log)?;
    Ok(NodesOutcome {
        stopped_early: stopped,
        degraded: degradation(&runs),
    })
}

/// Why the runs were degraded, one clause per degraded damper run; `None` if none was.
fn degradation(runs: &[BusRun]) -> Option<String> {
    let clauses: Vec<String> = runs
        .iter()
        .filter(|r| r.bus.degraded)
        .map(|r| {
            format!(
                "{} run: {} late Force frames of {} (previous force held), {} deadline misses",
                r.kind.name(),
                r.bus.stats.late,
                r.bus.stats.motions_sent,
                r.bus.stats.deadline_misses
            )
        })
        .collect();
    (!clauses.is_empty()).then(|| clauses.join("; "))
}

/// One run of `kind` on `bus`, its time series streamed into `output`.
fn run_one(
    spec: &BusRunSpec,
    config: &Config,
    RunPlan {
        pacing,
        exchange_period,
    }: RunPlan,
    applied: &AppliedRealTime,
    output: &mut OutputDir,
    kind: DamperKind,
    bus: &mut OpenBus,
) -> Result<BusRun, StudyError> {
    let priority = match pacing {
        Pacing::RealTime { .. } => WriterPriority::Idle,
        Pacing::Lockstep { .. } => WriterPriority::Ordinary,
    };
    let (trace, csv) =
        streaming_trace(output, spec.scenario, kind, HalfCar::STRUT_NAMES, priority)?;
    let experiment = Experiment {
        scenario: spec.scenario,
        kind,
        duration_s: spec.duration_s,
        exchange_period,
    };
    let interface = spec.bus.interface();
    let mut result = run_on_bus(config, experiment, pacing, bus, interface, trace)?;
    result.bus.realtime = Some(applied.clone());
    Ok(BusRun {
        kind,
        failed: result.error.is_some(),
        run: result.run,
        bus: result.bus,
        csv,
    })
}

/// The table, metrics.json, the plot and the latency histograms of the runs.
fn write_run_outputs(
    spec: &BusRunSpec,
    config: &Config,
    pacing: Pacing,
    output: &mut OutputDir,
    out: &mut impl Write,
    runs: &[BusRun],
    log: &Path,
) -> Result<(), StudyError> {
    let labelled: Vec<LabelledRun<'_, BusFigures>> = runs
        .iter()
        .map(|r| LabelledRun {
            kind: r.kind,
            run: &r.run,
            bus: Some(&r.bus),
            stopped_early: None,
            csv: r.csv.clone(),
        })
        .collect();
    let damper_link = match &spec.bus {
        BusChoice::Loopback => "loopback test double (codec in the path, not SocketCAN)".into(),
        BusChoice::SocketCan(interface) => format!("SocketCAN {interface}, {}", mode_name(pacing)),
    };
    let context = RunContext {
        model: Model::HalfCar,
        config,
        scenario: spec.scenario,
        duration_s: spec.duration_s,
        // Nodes on a bus answer once per exchange: a bus run is always sampled.
        coupling: CouplingRecord::of(config, Coupling::Sampled),
        damper_link: &damper_link,
    };
    write_outputs(out, output, &context, &labelled)?;
    if spec.mdf4 {
        let traffic = TrafficLog {
            path: log,
            interface: spec.bus.interface(),
            simulated: matches!(spec.bus, BusChoice::Loopback),
        };
        write_mdf4(out, output, &context, &labelled, Some(traffic))?;
    }
    for r in runs {
        write_latency_histograms(out, output.path(), spec.scenario, r.kind, &r.bus)?;
    }
    Ok(())
}

/// One line of bus figures of a run.
fn print_bus_figures(
    out: &mut impl Write,
    kind: DamperKind,
    bus: &BusFigures,
) -> Result<(), StudyError> {
    let stats = &bus.stats;
    writeln!(
        out,
        "{} over {} ({}, {}): {} exchanges in {:.2} s ({:.0}/s), {} late (held){}, {} stale discarded, \
         {} corrupt, {} deadline misses; latency p50 {} us, p99 {} us, p99.9 {} us, max {} us{}; \
         node steps {}",
        kind.name(),
        bus.interface,
        bus.mode,
        bus.frame_set,
        stats.exchanges,
        bus.wall_time_s,
        bus.exchanges_per_s,
        stats.late,
        if bus.degraded { ", DEGRADED" } else { "" },
        stats.stale_discarded,
        stats.corrupt,
        stats.deadline_misses,
        show(bus.latency_p50_us),
        show(bus.latency_p99_us),
        show(bus.latency_p99_9_us),
        show(bus.latency_max_us),
        wakeup(bus),
        bus.node_steps
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    Ok(())
}

fn show(value: Option<u32>) -> String {
    value.map_or_else(|| "-".to_string(), |v| v.to_string())
}

/// The host's wake-up lateness in real time, nothing in lockstep.
fn wakeup(bus: &BusFigures) -> String {
    let h = &bus.stats.wakeup_lateness;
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
