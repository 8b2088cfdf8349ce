//! The option group of `run` that says how exchanges are paced and what the schedulability
//! checks assume.

use std::time::Duration;

use damper_host::coupling::bus::budget::BusFormat;
use damper_host::coupling::bus::response_time::DEFAULT_NODE_CLOCK_HZ;
use damper_host::studies::bus_runs::Timing;

use crate::cli::parse::{parse_bitrate, parse_data_bitrate, parse_rate_hz};

/// Lockstep or real time, the bus and node figures the checks use, and the tolerance for
/// missing Force frames.
#[derive(Debug, clap::Args)]
pub struct PacingArgs {
    /// Lockstep: wait for every Force frame (deterministic). The default.
    #[arg(long, conflicts_with = "rate")]
    lockstep: bool,
    /// Real time at this exchange rate [Hz] (SI suffixes: 2k), paced on absolute deadlines
    /// [default: lockstep].
    #[arg(long, value_parser = parse_rate_hz)]
    rate: Option<f64>,
    /// Bus bitrate for the schedulability check [bit/s] (SI suffixes: 500k, 1M; or 1e6).
    #[arg(long, default_value = "1M", value_parser = parse_bitrate)]
    pub bitrate: u32,
    /// Exchange the CAN FD frame set (MotionFd and ForceFd; nodes started with
    /// `damper-node --fd`, an interface with MTU 72); the checks use FD timing, `--bitrate`
    /// the arbitration phase's.
    #[arg(long)]
    pub fd: bool,
    /// CAN FD data-phase bitrate for the checks [bit/s] (SI suffixes: 5M).
    #[arg(long, requires = "fd", default_value = "5M", value_parser = parse_data_bitrate)]
    pub data_bitrate: u32,
    /// Run even if the schedulability checks fail (the bus-time budget, and the response-time
    /// check that the worst-case Motion-to-Force latency stays within 0.8 T; vcan has no bit
    /// timing, so benchmarks can go past what a real bus carries); both are still printed.
    #[arg(long)]
    pub ignore_budget: bool,
    /// Node core clock for the response-time check [Hz] (SI suffixes: 168M; the default is the
    /// STM32F405's 168 MHz).
    #[arg(long, default_value_t = DEFAULT_NODE_CLOCK_HZ, value_parser = parse_rate_hz)]
    pub node_clock_hz: f64,
    /// Lockstep: longest wait for a node's Force frame [ms].
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    timeout_ms: u64,
    /// Consecutive steps per strut for which a missing Force frame is replaced by the
    /// strut's previous force (the run is flagged degraded) before the run is aborted.
    /// [default: 0 in lockstep (abort at the first missing frame), 50 in real time]
    #[arg(long)]
    pub max_held_steps: Option<u32>,
}

impl PacingArgs {
    /// The bus format `--fd` and `--data-bitrate` say.
    pub fn format(&self) -> BusFormat {
        if self.fd {
            BusFormat::Fd {
                data_bitrate: self.data_bitrate,
            }
        } else {
            BusFormat::Classic
        }
    }

    /// Real time at `--rate`, or lockstep with `--timeout-ms`.
    pub fn timing(&self) -> Timing {
        match self.rate {
            Some(rate_hz) => Timing::RealTime { rate_hz },
            None => Timing::Lockstep {
                timeout: Duration::from_millis(self.timeout_ms),
            },
        }
    }
}
