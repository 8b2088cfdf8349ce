//! `damper-host faultproxy`: forward frames between two CAN interfaces, injecting faults into
//! the cyclic traffic (reproducibly, by seed); prints what it injected when it stops.

use std::io::Write;
use std::time::Duration;

use damper_host::coupling::bus::fault::FaultRates;
use damper_host::coupling::bus::proxy::{open_proxy, run_proxy, ProxySpec};

use super::parse::{parse_probability, parse_proxy_duration};
use super::CommandError;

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
    /// Probability per frame of a drop.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    drop: f64,
    /// Probability of a duplicate.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    duplicate: f64,
    /// Probability of a delay (released with the next frame or after 1 ms).
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    delay: f64,
    /// Probability of a swap with the next frame.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    reorder: f64,
    /// Probability of a flipped bit.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    bit_flip: f64,
    /// Probability of a cut payload.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    wrong_length: f64,
    /// Probability of a wrong identifier.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    wrong_id: f64,
    /// Probability of an added foreign frame.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    foreign: f64,
    /// Probability of the start of a burst of lost frames.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    burst: f64,
    /// Frames lost per burst.
    #[arg(long, default_value_t = 3)]
    burst_length: u32,
    /// Stop after this many seconds, at most a day (default: on SIGINT/SIGTERM).
    #[arg(long, value_parser = parse_proxy_duration)]
    duration: Option<f64>,
}

/// Runs the proxy until stopped.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let rates = FaultRates {
        drop: args.drop,
        duplicate: args.duplicate,
        delay: args.delay,
        reorder: args.reorder,
        bit_flip: args.bit_flip,
        wrong_length: args.wrong_length,
        wrong_id: args.wrong_id,
        foreign: args.foreign,
        burst: args.burst,
        burst_length: args.burst_length,
    };
    let spec = ProxySpec {
        host_side: args.host_side.clone(),
        node_side: args.node_side.clone(),
        seed: args.seed,
        rates,
        duration: args.duration.map(Duration::from_secs_f64),
    };
    let sockets = open_proxy(&spec)?;
    eprintln!(
        "faultproxy: {} <-> {}, seed {}",
        spec.host_side, spec.node_side, spec.seed
    );
    let (summary, outcome) = run_proxy(&spec, sockets)?;
    let json = serde_json::to_string(&summary)?;
    writeln!(std::io::stdout().lock(), "{json}")?;
    Ok(outcome?)
}
