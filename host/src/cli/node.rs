//! `damper-host node`: set, read and watch the parameters and status of a running node.

use std::io::Write;
use std::time::{Duration, Instant};

use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::Transport;
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::param::{DamperMode, ParamId, ParamValue};
use damper_protocol::{FrameId, NodeId};

use super::{parse_fraction, parse_positive_f32, parse_time_constant, CommandError};

/// Arguments of `node`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

/// Which node, on which bus.
#[derive(Debug, clap::Args)]
struct Target {
    /// SocketCAN interface.
    #[arg(long, default_value = "vcan0")]
    bus: String,
    /// Node id (0 = front, 1 = rear).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..=1))]
    node: u8,
    /// How long to wait for the acknowledge or heartbeat [ms].
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    timeout_ms: u64,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Change parameters (applied at the node's next step boundary) and print the read-back.
    Set {
        #[command(flatten)]
        target: Target,
        /// Tuning factor tf (sets the relief pressure from the node's axle spring).
        #[arg(long, value_parser = parse_positive_f32)]
        tf: Option<f64>,
        /// Relief pressure (P12)_0 [Pa].
        #[arg(long = "p12-0", value_parser = parse_positive_f32)]
        p12_0: Option<f64>,
        /// Damper mode.
        #[arg(long, value_enum)]
        mode: Option<ModeArg>,
        /// Relief-valve time constant [s] (0 = ideal valve).
        #[arg(long, value_parser = parse_time_constant)]
        valve_tau: Option<f64>,
        /// Reseat pressure as a fraction of the cracking pressure, (0, 1].
        #[arg(long, value_parser = parse_fraction)]
        reseat: Option<f64>,
    },
    /// Print every parameter of a node.
    Get {
        #[command(flatten)]
        target: Target,
    },
    /// Wait for the node's next heartbeat and print its state and fault counters.
    Status {
        #[command(flatten)]
        target: Target,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Constant,
    Sequential,
}

/// Runs the action.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    match &args.action {
        Action::Set {
            target,
            tf,
            p12_0,
            mode,
            valve_tau,
            reseat,
        } => {
            // Every value is checked (by the argument parsers) before the bus is opened.
            let mut changes: Vec<(ParamId, ParamValue)> = Vec::new();
            if let Some(mode) = mode {
                let mode = match mode {
                    ModeArg::Constant => DamperMode::ConstantOrifice,
                    ModeArg::Sequential => DamperMode::Sequential,
                };
                changes.push((ParamId::Mode, mode.to_value()));
            }
            if let Some(tf) = tf {
                changes.push((ParamId::TuningFactor, ParamValue::Float(*tf as f32)));
            }
            if let Some(p) = p12_0 {
                changes.push((ParamId::ReliefPressurePa, ParamValue::Float(*p as f32)));
            }
            if let Some(tau) = valve_tau {
                changes.push((ParamId::ValveTimeConstantS, ParamValue::Float(*tau as f32)));
            }
            if let Some(r) = reseat {
                changes.push((ParamId::ValveReseatRatio, ParamValue::Float(*r as f32)));
            }
            if changes.is_empty() {
                return Err(
                    "node set: give at least one of --tf, --p12-0, --mode, --valve-tau, --reseat"
                        .into(),
                );
            }
            let (mut transport, node, mut client) = connect(target)?;
            for (param, value) in changes {
                let ack = client.set(&mut transport, node, param, value)?;
                writeln!(
                    out,
                    "node {}: {param:?} = {} (read back)",
                    node.value(),
                    show(ack.value)
                )?;
            }
            let cap = client.get(&mut transport, node, ParamId::ForceCapN)?;
            writeln!(out, "node {}: ForceCapN = {}", node.value(), show(cap))?;
            Ok(())
        }
        Action::Get { target } => {
            let (mut transport, node, mut client) = connect(target)?;
            for param in ParamId::ALL.into_iter().filter(|p| *p != ParamId::Resync) {
                let value = client.get(&mut transport, node, param)?;
                writeln!(out, "node {}: {param:?} = {}", node.value(), show(value))?;
            }
            Ok(())
        }
        Action::Status { target } => {
            let (mut transport, node, _) = connect(target)?;
            let deadline = Instant::now() + Duration::from_millis(target.timeout_ms);
            while let Some(received) = transport.receive_until(deadline)? {
                if received.frame.raw_id() == FrameId::Heartbeat(node).raw() {
                    let beat = Heartbeat::parse(node, received.frame.bytes())?;
                    writeln!(
                        out,
                        "node {}: state {:?}, faults {:?}",
                        node.value(),
                        beat.state,
                        beat.faults
                    )?;
                    return Ok(());
                }
            }
            Err(format!(
                "node {}: no heartbeat within {} ms",
                node.value(),
                target.timeout_ms
            )
            .into())
        }
    }
}

fn connect(target: &Target) -> Result<(SocketTransport, NodeId, ParamClient), CommandError> {
    let node = NodeId::new(target.node).ok_or("node id out of range")?;
    let transport = SocketTransport::open(&target.bus, None)?;
    Ok((
        transport,
        node,
        ParamClient::new(Duration::from_millis(target.timeout_ms)),
    ))
}

fn show(value: ParamValue) -> String {
    match value {
        ParamValue::Float(v) => format!("{v}"),
        ParamValue::Count(n) => format!("{n}"),
    }
}
