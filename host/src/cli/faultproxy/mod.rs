//! `damper-host faultproxy`: forward frames between two CAN interfaces, injecting faults into
//! the cyclic traffic (reproducibly, by seed); prints what it injected when it stops.

mod rates;

use std::io::Write;
use std::time::Duration;

use damper_host::coupling::bus::proxy::{open_proxy, run_proxy, ProxySpec};

use super::parse::parse_proxy_duration;
use super::CommandError;
use rates::FaultRateArgs;

/// Arguments of `faultproxy`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Interface the host is on.
    #[arg(long, default_value = "vcan0")]
    host_side: String,
    /// Interface the nodes are on.
    #[arg(long, default_value = "vcan1")]
    node_side: String,
    /// Seed of the fault stream (same seed, same faults for the same traffic).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    rates: FaultRateArgs,
    /// Stop after this many seconds, at most a day [default: at SIGINT or SIGTERM].
    #[arg(long, value_parser = parse_proxy_duration)]
    duration: Option<f64>,
}

/// Runs the proxy until stopped.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let spec = ProxySpec {
        host_side: args.host_side.clone(),
        node_side: args.node_side.clone(),
        seed: args.seed,
        rates: args.rates.rates(),
        duration: args.duration.map(Duration::from_secs_f64),
    };
    let sockets = open_proxy(&spec)?;
    damper_host::warning::warn(&format!(
        "faultproxy: {} <-> {}, seed {}",
        spec.host_side, spec.node_side, spec.seed
    ));
    let (summary, outcome) = run_proxy(&spec, sockets)?;
    let json = serde_json::to_string(&summary)?;
    writeln!(crate::cli::console::stdout(), "{json}")?;
    Ok(outcome?)
}
