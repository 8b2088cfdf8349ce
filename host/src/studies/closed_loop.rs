//! One closed-loop run against damper nodes on a bus: configure the nodes for a damper kind,
//! resync their Motion sequence, run the half-car through the [`BusLink`], read back the
//! nodes' step counts. Shared by `run` and `tune --bus`.

use std::time::{Duration, Instant};

use damper_firmware::StrutConfig;
use damper_protocol::frame::param::{ParamId, ParamValue};
use damper_protocol::NodeId;
use serde::Serialize;

use crate::cancel::CancelToken;
use crate::config::{Config, DamperKind};
use crate::coupling::bus::bus_link::LATE_AFTER_PERIOD_FRACTION;
use crate::coupling::bus::exchange_period::ExchangePeriod;
use crate::coupling::bus::param_client::{ParamClient, ParamError};
use crate::coupling::bus::{BusLink, ExchangeStats, FrameFormat, Pacing, Transport};
use crate::model::road::Scenario;
use crate::output::trace::Trace;
use crate::studies::half_car_run::{run_half_car_traced, HalfCarRun};

/// The two nodes of the half-car: front strut 0, rear strut 1.
pub const NODES: [NodeId; 2] = [NodeId::FRONT, NodeId::REAR];

/// Why a closed-loop run failed.
#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    /// Setting up a node failed.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The strut configuration is invalid.
    #[error("damper configuration rejected: {0}")]
    Damper(#[from] damper_firmware::ConfigError),
}

/// Bus statistics of one run.
#[derive(Debug, Clone, Serialize)]
pub struct BusFigures {
    /// Interface name (or "loopback").
    pub interface: String,
    /// "lockstep" or "real-time".
    pub mode: &'static str,
    /// The frame set on the bus: "classic" (CAN 2.0A, `protocol/damper.dbc`) or "fd" (CAN FD
    /// with bit-rate switching, `protocol/damper_fd.dbc`).
    pub frame_set: &'static str,
    /// The link's counts and histograms, at the top level of these figures.
    #[serde(flatten)]
    pub stats: ExchangeStats,
    /// Latency p50 [us].
    pub latency_p50_us: Option<u32>,
    /// Latency p99 [us].
    pub latency_p99_us: Option<u32>,
    /// Latency max [us].
    pub latency_max_us: Option<u32>,
    /// Latency p99.9 [us].
    pub latency_p99_9_us: Option<u32>,
    /// Late threshold of a Force frame after the exchange's start [us] (real time only).
    pub late_threshold_us: Option<u32>,
    /// Wall time of the run [s].
    pub wall_time_s: f64,
    /// Exchanges per second of wall time.
    pub exchanges_per_s: f64,
    /// Steps each node took during the run (read back over the bus).
    pub node_steps: Vec<u32>,
    /// Why the run stopped before its end (`null` if it ran to the end). Such a run is
    /// *degraded* or aborted; its outputs hold what it recorded up to then.
    pub stopped_early: Option<String>,
    /// Whether any strut's previous force had to be held for a step.
    pub degraded: bool,
    /// The real-time settings in force for the exchange loop (`null` where the caller
    /// applied none, e.g. `tune --bus`).
    pub realtime: Option<damper_realtime::AppliedRealTime>,
}

/// The name of a frame set in reports: "classic" or "fd".
pub fn frame_set_name(format: FrameFormat) -> &'static str {
    match format {
        FrameFormat::Classic => "classic",
        FrameFormat::Fd => "fd",
    }
}

/// The name of a pacing in reports: "lockstep" or "real-time".
pub fn mode_name(pacing: Pacing) -> &'static str {
    match pacing {
        Pacing::Lockstep { .. } => "lockstep",
        Pacing::RealTime { .. } => "real-time",
    }
}

/// What one closed-loop run drives: the road input, the damper kind and the duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Experiment {
    /// Road input.
    pub scenario: Scenario,
    /// Damper on both struts.
    pub kind: DamperKind,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// The exchange period, made once for the run (the configuration's
    /// `numerics.exchange_period_s` is this period); the nodes must step at it.
    pub exchange_period: ExchangePeriod,
}

/// A closed-loop run: what it recorded, its bus figures, the transport handed back, and why it
/// stopped early if it did (its outputs are still worth writing).
#[derive(Debug)]
pub struct ClosedLoopRun<T> {
    /// Trace and metrics.
    pub run: HalfCarRun,
    /// Bus figures.
    pub bus: BusFigures,
    /// The transport, for the next run.
    pub transport: T,
    /// Why the run stopped before its end.
    pub error: Option<crate::coupling::integrator::SimError>,
}

/// Configures the nodes for `kind`, runs the closed loop, reads back the nodes' step counts.
/// Fails only if the nodes cannot be set up; a run that stops early is returned with its error.
pub fn run_on_bus<T: Transport>(
    config: &Config,
    experiment: Experiment,
    pacing: Pacing,
    mut transport: T,
    interface: &str,
    trace: Trace<2>,
) -> Result<ClosedLoopRun<T>, ClosedLoopError> {
    let Experiment {
        scenario,
        kind,
        duration_s,
        exchange_period,
    } = experiment;
    let struts: [StrutConfig; 2] = config.half_car_struts(kind);
    let springs = [
        config.half_car.front_spring_n_per_m as f32,
        config.half_car.rear_spring_n_per_m as f32,
    ];
    let (mut client, steps_before) =
        configure_nodes(exchange_period, pacing, &mut transport, &struts, springs)?;
    let frame_set = frame_set_name(transport.format());
    let link = BusLink::new(transport, NODES, struts, pacing)?;
    let started = Instant::now();
    let cancel = CancelToken::process();
    let partial = run_half_car_traced(config, scenario, link, duration_s, trace, &cancel);
    let (run, link, error) = (partial.run, partial.link, partial.error);
    let trace_error = partial.trace_error.map(|e| format!("time series CSV: {e}"));
    let wall_time_s = started.elapsed().as_secs_f64();
    let stats = link.stats().clone();
    let mut transport = link.into_transport();
    let mut node_steps = Vec::new();
    for (i, node) in NODES.iter().enumerate() {
        // After a failed run a node may be gone: its step count is then left out.
        if let Ok(ParamValue::Count(n)) = client.get(&mut transport, *node, ParamId::StepCount) {
            node_steps.push(n.wrapping_sub(steps_before[i]));
        }
    }
    let bus = BusFigures {
        interface: interface.to_string(),
        mode: mode_name(pacing),
        frame_set,
        latency_p50_us: stats.latency_percentile_us(50.0),
        latency_p99_us: stats.latency_percentile_us(99.0),
        latency_max_us: stats.latency_percentile_us(100.0),
        latency_p99_9_us: stats.latency_percentile_us(99.9),
        late_threshold_us: late_threshold_us(pacing),
        wall_time_s,
        exchanges_per_s: stats.exchanges as f64 / wall_time_s.max(1e-9),
        node_steps,
        stopped_early: error.as_ref().map(ToString::to_string).or(trace_error),
        degraded: stats.late > 0,
        realtime: None,
        stats,
    };
    Ok(ClosedLoopRun {
        run,
        bus,
        transport,
        error,
    })
}

/// Sets each node up for the run (strut, spring, watchdog), resyncs its Motion sequence and
/// reads its step count; the parameter client for the run and the step counts.
fn configure_nodes<T: Transport>(
    exchange_period: ExchangePeriod,
    pacing: Pacing,
    transport: &mut T,
    struts: &[StrutConfig; 2],
    springs: [f32; 2],
) -> Result<(ParamClient, [u32; 2]), ClosedLoopError> {
    let (watchdog, ack_timeout) = match pacing {
        // In lockstep the host may pause (e.g. a slow VM); the watchdog covers the timeout.
        Pacing::Lockstep { timeout, .. } => (
            (timeout.as_secs_f64() / exchange_period.secs_f64())
                .ceil()
                .clamp(10.0, 60_000.0) as u32,
            timeout.max(Duration::from_millis(200)),
        ),
        Pacing::RealTime { .. } => (10, Duration::from_secs(1)),
    };
    let mut client = ParamClient::new(ack_timeout);
    let mut steps_before = [0u32; 2];
    for (i, node) in NODES.iter().enumerate() {
        client.check_exchange_period(transport, *node, exchange_period)?;
        client.configure_strut(transport, *node, &struts[i])?;
        let spring = ParamValue::Float(springs[i]);
        client.set(transport, *node, ParamId::SpringStiffnessNPerM, spring)?;
        let watchdog = ParamValue::Count(watchdog);
        client.set(transport, *node, ParamId::WatchdogPeriods, watchdog)?;
        if let ParamValue::Count(n) = client.get(transport, *node, ParamId::StepCount)? {
            steps_before[i] = n;
        }
        client.resync(transport, *node)?;
    }
    Ok((client, steps_before))
}

/// When a Force frame counts as late after its exchange's start [us] (real time only).
fn late_threshold_us(pacing: Pacing) -> Option<u32> {
    match pacing {
        Pacing::RealTime { period, .. } => {
            Some(period.mul_f64(LATE_AFTER_PERIOD_FRACTION).as_micros() as u32)
        }
        Pacing::Lockstep { .. } => None,
    }
}
