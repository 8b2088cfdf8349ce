//! The option groups of `node`: which node to talk to, and what `node set` changes.

use std::time::Duration;

use damper_host::config::DamperKind;
use damper_host::studies::live_tuning::{NodeChanges, NodeSetting, NodeTarget};
use damper_protocol::NodeId;

use crate::cli::parse::{parse_fraction, parse_positive_f32, parse_time_constant};
use crate::cli::{CommandError, ModelArgs};

/// Which node, on which bus.
#[derive(Debug, clap::Args)]
pub struct Target {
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

/// The parameters `node set` changes.
#[derive(Debug, clap::Args)]
pub struct Changes {
    /// Tuning factor tf: the host derives the relief pressure from it for the node's axle
    /// spring, with the `relief.design_*` keys of `--config` (as every other command does),
    /// and sends the pressure [default: unchanged].
    #[arg(long, value_parser = parse_positive_f32, conflicts_with = "p12_0")]
    tf: Option<f64>,
    /// Relief pressure (P12)_0 [Pa] [default: unchanged].
    #[arg(long = "p12-0", value_parser = parse_positive_f32)]
    p12_0: Option<f64>,
    /// Damper mode [default: unchanged].
    #[arg(long, value_enum)]
    mode: Option<DamperKind>,
    /// Relief-valve time constant [s] (0 = ideal valve) [default: unchanged].
    #[arg(long, value_parser = parse_time_constant)]
    valve_tau: Option<f64>,
    /// Reseat pressure as a fraction of the cracking pressure, (0, 1] [default: unchanged].
    #[arg(long, value_parser = parse_fraction)]
    reseat: Option<f64>,
    #[command(flatten)]
    model: ModelArgs,
}

impl Target {
    pub fn resolve(&self) -> Result<NodeTarget, CommandError> {
        Ok(NodeTarget {
            interface: self.bus.clone(),
            node: NodeId::new(self.node).ok_or("node id out of range")?,
            timeout: Duration::from_millis(self.timeout_ms),
        })
    }
}

impl Changes {
    /// The parameters to write to `node`, a tf turned into its relief pressure by the
    /// configuration of `--config`.
    pub fn settings(&self, node: NodeId) -> Result<Vec<NodeSetting>, CommandError> {
        let config = self.model.load()?;
        let changes = NodeChanges {
            mode: self.mode,
            tuning_factor: self.tf,
            relief_pressure_pa: self.p12_0,
            valve_time_constant_s: self.valve_tau,
            valve_reseat_ratio: self.reseat,
        };
        Ok(changes.settings(&config, node)?)
    }
}
