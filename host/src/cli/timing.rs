//! `damper-host timing`: the bus-time budget of the frame set (docs/design.md §6), the
//! worst-case response time of every frame and the Motion-to-Force bound of one exchange.

use damper_host::coupling::bus::budget::BusFormat;
use damper_host::coupling::bus::node_cost::NodeCost;
use damper_host::coupling::bus::response_time::DEFAULT_NODE_CLOCK_HZ;
use damper_host::coupling::bus::xcp_traffic::{
    XcpTraffic, DEFAULT_DAQ_WORDS_PER_NODE, DEFAULT_POLL_RATE_HZ,
};
use damper_host::studies::timing::{timing, TimingSpec};

use super::parse::{parse_bitrate, parse_data_bitrate, parse_rate_hz, parse_rate_or_zero};
use super::CommandError;

/// Arguments of `timing`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Bus bitrate [bit/s] (with --fd: the arbitration phase's; SI suffixes: 500k, 1M).
    #[arg(long, default_value = "1M", value_parser = parse_bitrate)]
    bitrate: u32,
    /// Analyse the CAN FD frame set (bit-rate switching; docs/protocol.md, "CAN FD").
    #[arg(long)]
    fd: bool,
    /// CAN FD data-phase bitrate [bit/s] (SI suffixes: 5M).
    #[arg(long, requires = "fd", default_value = "5M", value_parser = parse_data_bitrate)]
    data_bitrate: u32,
    /// Exchange rate [Hz] (SI suffixes: 2k).
    #[arg(long, default_value = "1k", value_parser = parse_rate_hz)]
    rate: f64,
    /// Number of nodes (struts) on the bus.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    nodes: u32,
    /// Node core clock [Hz] (SI suffixes: 168M; the default is the STM32F405's 168 MHz).
    #[arg(long, default_value_t = DEFAULT_NODE_CLOCK_HZ, value_parser = parse_rate_hz)]
    node_clock_hz: f64,
    /// Node cycles (instructions) per exchange [default: the measured figure of
    /// firmware/exchange-cost.json: the emulated board's cycles once measured, else the QEMU
    /// instruction count of firmware/qemu/run].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    node_instructions: Option<u32>,
    /// Add an XCP master's traffic on every node: a command and its response per poll, and
    /// the DAQ packets of every exchange (docs/protocol.md, "XCP on the bus").
    #[arg(long)]
    xcp: bool,
    /// XCP command-response pairs per second on each node [Hz] (0: no polling).
    #[arg(long, requires = "xcp", default_value_t = DEFAULT_POLL_RATE_HZ, value_parser = parse_rate_or_zero)]
    xcp_poll_hz: f64,
    /// Measurement words (4 bytes) each node's DAQ samples on every exchange (0: no DAQ;
    /// default: force and valve opening).
    #[arg(long, requires = "xcp", default_value_t = DEFAULT_DAQ_WORDS_PER_NODE, value_parser = clap::value_parser!(u32).range(0..=256))]
    daq_words: u32,
}

/// Prints the analysis; exits non-zero if the frame set does not fit or the exchange bound
/// exceeds 0.8 T.
pub fn run(args: &Args) -> Result<(), CommandError> {
    super::console::require_open_stdout()?;
    let format = if args.fd {
        BusFormat::Fd {
            data_bitrate: args.data_bitrate,
        }
    } else {
        BusFormat::Classic
    };
    let spec = TimingSpec {
        format,
        bitrate_bit_s: args.bitrate,
        rate_hz: args.rate,
        nodes: args.nodes,
        node_clock_hz: args.node_clock_hz,
        node_cost: args
            .node_instructions
            .map_or(NodeCost::MEASURED, NodeCost::given),
        xcp: if args.xcp {
            XcpTraffic {
                poll_rate_hz: args.xcp_poll_hz,
                daq_words_per_node: args.daq_words,
            }
        } else {
            XcpTraffic::NONE
        },
    };
    Ok(timing(&spec, &mut super::console::stdout())?)
}
