//! `damper-host node`: set, read and watch the parameters and status of a running node.

use std::time::Duration;

use damper_host::config::DamperKind;
use damper_host::studies::live_tuning::{
    print_parameters, print_status, set_parameters, NodeTarget,
};
use damper_protocol::frame::param::{ParamId, ParamValue};
use damper_protocol::NodeId;

use super::parse::{parse_fraction, parse_positive_f32, parse_time_constant};
use super::CommandError;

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
        #[command(flatten)]
        changes: Changes,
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

/// The parameters `node set` changes.
#[derive(Debug, clap::Args)]
struct Changes {
    /// Tuning factor tf (sets the relief pressure from the node's axle spring).
    #[arg(long, value_parser = parse_positive_f32)]
    tf: Option<f64>,
    /// Relief pressure (P12)_0 [Pa].
    #[arg(long = "p12-0", value_parser = parse_positive_f32)]
    p12_0: Option<f64>,
    /// Damper mode.
    #[arg(long, value_enum)]
    mode: Option<DamperKind>,
    /// Relief-valve time constant [s] (0 = ideal valve).
    #[arg(long, value_parser = parse_time_constant)]
    valve_tau: Option<f64>,
    /// Reseat pressure as a fraction of the cracking pressure, (0, 1].
    #[arg(long, value_parser = parse_fraction)]
    reseat: Option<f64>,
}

/// Runs the action.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    match &args.action {
        Action::Set { target, changes } => {
            // Every value is checked (by the argument parsers) before the bus is opened.
            let changes = changes.params();
            if changes.is_empty() {
                return Err(
                    "node set: give at least one of --tf, --p12-0, --mode, --valve-tau, --reseat"
                        .into(),
                );
            }
            Ok(set_parameters(&target.resolve()?, &changes, &mut out)?)
        }
        Action::Get { target } => Ok(print_parameters(&target.resolve()?, &mut out)?),
        Action::Status { target } => Ok(print_status(&target.resolve()?, &mut out)?),
    }
}

impl Target {
    fn resolve(&self) -> Result<NodeTarget, CommandError> {
        Ok(NodeTarget {
            interface: self.bus.clone(),
            node: NodeId::new(self.node).ok_or("node id out of range")?,
            timeout: Duration::from_millis(self.timeout_ms),
        })
    }
}

impl Changes {
    /// The parameters to set, in the order mode, tf, (P12)_0, valve tau, reseat.
    fn params(&self) -> Vec<(ParamId, ParamValue)> {
        let float = |value: f64| ParamValue::Float(value as f32);
        let mode_code = |kind: DamperKind| f64::from(kind.mode().code());
        [
            (ParamId::Mode, self.mode.map(mode_code)),
            (ParamId::TuningFactor, self.tf),
            (ParamId::ReliefPressurePa, self.p12_0),
            (ParamId::ValveTimeConstantS, self.valve_tau),
            (ParamId::ValveReseatRatio, self.reseat),
        ]
        .into_iter()
        .filter_map(|(param, value)| value.map(|v| (param, float(v))))
        .collect()
    }
}
