//! The `timing` study: the bus-time budget of the frame set (docs/design.md §6), the worst-case
//! response time of every frame (Davis et al. 2007) and the Motion-to-Force bound of one
//! exchange against the late threshold; with an XCP master's traffic (commands, responses,
//! DAQ packets) when asked, and the XCP frames' own deadlines.

use std::io::Write;

use crate::coupling::bus::budget::{Budget, BusFormat};
use crate::coupling::bus::node_cost::NodeCost;
use crate::coupling::bus::response_time::{
    format_us, highest_daq_rate_hz, highest_safe_rate_hz, ExchangeSpec, ExchangeVerdict,
    FrameResponse, TimingAnalysis, Unbounded, Verdict, DAQ_FRAME_NAME,
};
use crate::coupling::bus::xcp_traffic::XcpTraffic;

use super::StudyError;

/// The frame set `timing` analyses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingSpec {
    /// Frame format: classic CAN, or CAN FD with its data bitrate.
    pub format: BusFormat,
    /// Bus bitrate [bit/s] (the nominal, arbitration-phase one on CAN FD).
    pub bitrate_bit_s: u32,
    /// Exchange rate [Hz].
    pub rate_hz: f64,
    /// Number of nodes (struts) on the bus.
    pub nodes: u32,
    /// Node core clock [Hz].
    pub node_clock_hz: f64,
    /// Node cycles per exchange, and where the figure comes from.
    pub node_cost: NodeCost,
    /// An XCP master's traffic on each node ([`XcpTraffic::NONE`]: none).
    pub xcp: XcpTraffic,
}

/// Why the frame set is not schedulable.
#[derive(Debug, thiserror::Error)]
pub enum TimingError {
    /// The CAN FD data phase would be slower than the arbitration phase.
    #[error("data bitrate {data_bitrate_bit_s} bit/s is below the nominal {bitrate_bit_s} bit/s")]
    DataPhaseSlower {
        /// Data-phase bitrate [bit/s].
        data_bitrate_bit_s: u32,
        /// Nominal bitrate [bit/s].
        bitrate_bit_s: u32,
    },
    /// The frame set needs more of the bus than there is.
    #[error(
        "{nodes} nodes at {rate_hz} Hz need {:.1} % of a {bitrate_bit_s} bit/s bus",
        utilisation * 100.0
    )]
    OverBudget {
        /// Nodes on the bus.
        nodes: u32,
        /// Exchange rate [Hz].
        rate_hz: f64,
        /// Share of the bus needed [-].
        utilisation: f64,
        /// Bitrate [bit/s].
        bitrate_bit_s: u32,
    },
    /// The worst-case Motion-to-Force latency passes 0.8 T.
    #[error(
        "{nodes} nodes at {rate_hz} Hz: worst-case Motion-to-Force latency {worst} exceeds \
         0.8 T = {late_after}; highest safe rate {highest_safe}"
    )]
    TooLate {
        /// Nodes on the bus.
        nodes: u32,
        /// Exchange rate [Hz].
        rate_hz: f64,
        /// Worst-case latency, formatted.
        worst: String,
        /// Late threshold, formatted.
        late_after: String,
        /// Highest safe rate, or "none".
        highest_safe: String,
    },
    /// A node's DAQ packets may not all be sent within the exchange period, or a poll
    /// within its period.
    #[error("{nodes} nodes at {rate_hz} Hz with {xcp}: {verdict}")]
    XcpLate {
        /// Nodes on the bus.
        nodes: u32,
        /// Exchange rate [Hz].
        rate_hz: f64,
        /// The XCP traffic, described.
        xcp: String,
        /// The XCP limit's line.
        verdict: String,
    },
}

/// A period or deadline for the table [ms].
fn ms(ns: u64) -> String {
    format!("{:.3}", ns as f64 / 1e6)
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The mark of a per-frame row whose R > D for a Force frame or a DAQ packet: that R
/// double-counts, and the exchange bound (the DAQ bound) decides instead.
const FORCE_NOTE_MARK: &str = "*";

fn table_row(frame: &FrameResponse) -> String {
    let m = &frame.message;
    let mark = if m.name.starts_with("Force") || m.name.starts_with(DAQ_FRAME_NAME) {
        FORCE_NOTE_MARK
    } else {
        ""
    };
    let (response, ok) = match frame.verdict {
        Verdict::Meets => (frame.response_ns.map_or("-".into(), us), "yes".to_string()),
        Verdict::MissesDeadline => (
            frame.response_ns.map_or("-".into(), us),
            format!("no{mark}"),
        ),
        Verdict::Unbounded(Unbounded::Overloaded { utilisation }) => (
            "unbounded".into(),
            format!("no{mark} (load {:.0} %)", utilisation * 100.0),
        ),
        Verdict::Unbounded(_) => ("unbounded".into(), format!("no{mark}")),
    };
    format!(
        "{:<15} 0x{:03X} {:>7} {:>8} {:>7} {:>7} {:>10} {:>8}  {}",
        m.name,
        m.id,
        us(m.transmission_ns),
        ms(m.period_ns),
        us(m.jitter_ns),
        us(frame.blocking_ns),
        response,
        ms(m.deadline_ns),
        ok
    )
}

/// Prints the budget, the per-frame table, the exchange bound and one verdict per bound (the
/// bus-load limit, the response-time limit), each with the highest rate within it; exits
/// non-zero if either is not met.
pub fn timing(spec: &TimingSpec, out: &mut impl Write) -> Result<(), StudyError> {
    if let BusFormat::Fd { data_bitrate } = spec.format {
        if data_bitrate < spec.bitrate_bit_s {
            return Err(TimingError::DataPhaseSlower {
                data_bitrate_bit_s: data_bitrate,
                bitrate_bit_s: spec.bitrate_bit_s,
            }
            .into());
        }
    }
    let budget = Budget::with_xcp(
        spec.format,
        spec.bitrate_bit_s,
        spec.rate_hz,
        spec.nodes,
        spec.xcp,
    );
    let exchange = ExchangeSpec {
        format: spec.format,
        node_clock_hz: spec.node_clock_hz,
        node_cycles_per_exchange: spec.node_cost.cycles_per_exchange,
        xcp: spec.xcp,
        ..ExchangeSpec::new(spec.bitrate_bit_s, spec.rate_hz, spec.nodes)
    };
    let analysis = exchange.analyse()?;
    if spec.xcp.is_active() {
        writeln!(out, "{}", spec.xcp.describe(spec.format))?;
    }
    writeln!(out, "budget: {}", budget.report())?;
    print_frames(out, spec, &analysis)?;
    let highest = highest_safe_rate_hz(&exchange);
    let daq_highest = highest_daq_rate_hz(&exchange);
    print_verdicts(out, &budget, &analysis, highest, daq_highest)?;
    verdict(spec, &budget, &analysis, highest)
}

/// The per-frame response times and the exchange bound.
fn print_frames(
    out: &mut impl Write,
    spec: &TimingSpec,
    analysis: &TimingAnalysis,
) -> Result<(), StudyError> {
    writeln!(
        out,
        "response times (Davis, Burns, Bril, Lukkien 2007; times from the exchange start; node \
         {} at {:.0} MHz = {}); the last column says whether the frame's response time R is \
         within its deadline D:",
        spec.node_cost.describe(),
        spec.node_clock_hz / 1e6,
        format_us(analysis.exchange.node_execution_ns)
    )?;
    writeln!(
        out,
        "{:<15} {:<5} {:>7} {:>8} {:>7} {:>7} {:>10} {:>8}  R<=D",
        "frame", "id", "C [us]", "T [ms]", "J [us]", "B [us]", "R [us]", "D [ms]"
    )?;
    for frame in &analysis.frames {
        writeln!(out, "{}", table_row(frame))?;
    }
    writeln!(
        out,
        "{FORCE_NOTE_MARK} a Force's R double-counts (its jitter holds the Motions' interference, \
         which the analysis then charges again): the response-time limit below is decided by \
         the exchange bound{}",
        if analysis.daq.is_some() {
            "; a DAQ packet's likewise: the XCP limit is decided by the DAQ bound"
        } else {
            ""
        }
    )?;
    let per_frame: Vec<String> = analysis
        .per_frame_bounds_ns()
        .iter()
        .enumerate()
        .map(|(n, r)| format!("node {n} {}", r.map_or("unbounded".into(), format_us)))
        .collect();
    writeln!(
        out,
        "per-frame bound (R of the Force; sound, double-counts): {}",
        per_frame.join(", ")
    )?;
    writeln!(out, "{}", analysis.exchange.summary())?;
    Ok(())
}

/// One line per bound: what it limits, the figure against it, met or not, and the highest
/// rate within it.
fn print_verdicts(
    out: &mut impl Write,
    budget: &Budget,
    analysis: &TimingAnalysis,
    highest_on_time: Option<u32>,
    daq_highest: Option<u32>,
) -> Result<(), StudyError> {
    let met = |ok: bool| if ok { "met" } else { "NOT MET" };
    writeln!(
        out,
        "bus-load limit (each exchange's frames and the heartbeats within the bus time, load \
         <= 100 %): load {:.1} %: {}; highest rate within it {:.0} Hz",
        budget.utilisation * 100.0,
        met(budget.fits()),
        budget.max_rate_hz()
    )?;
    let exchange = &analysis.exchange;
    writeln!(
        out,
        "response-time limit (exchange bound, Motion queued to Force received, within 0.8 T = \
         {}): worst {}: {}; highest rate within it {}",
        format_us(exchange.late_after_ns),
        format_us(exchange.worst_ns),
        met(exchange.verdict == ExchangeVerdict::OnTime),
        highest_on_time.map_or("none".to_string(), |r| format!("{r} Hz"))
    )?;
    if let Some(line) = xcp_verdict_line(analysis, daq_highest) {
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// With XCP: the XCP limit, the DAQ bound and the polls' worst response against their
/// deadlines, met or not, and the highest rate the DAQ fits.
fn xcp_verdict_line(analysis: &TimingAnalysis, daq_highest: Option<u32>) -> Option<String> {
    let daq = analysis.daq.as_ref().map(|daq| {
        format!(
            "DAQ ends {} against T = {}",
            daq.per_node(),
            format_us(daq.period_ns)
        )
    });
    let polls = analysis.poll_worst().map(|(worst, deadline)| {
        format!(
            "polls' least slack R {} against D {}",
            worst.map_or("unbounded".to_string(), format_us),
            format_us(deadline)
        )
    });
    let parts: Vec<String> = daq.into_iter().chain(polls).collect();
    if parts.is_empty() {
        return None;
    }
    let met = if analysis.xcp_on_time() {
        "met"
    } else {
        "NOT MET"
    };
    let highest = match &analysis.daq {
        Some(_) => format!(
            "; highest rate the DAQ fits {}",
            daq_highest.map_or("none".to_string(), |r| format!("{r} Hz"))
        ),
        None => String::new(),
    };
    Some(format!(
        "XCP limit (each node's DAQ packets of an exchange sent within T, precedence-aware; each \
         poll's command and response within the poll period): {}: {met}{highest}",
        parts.join("; ")
    ))
}

/// An error if the frame set does not fit or the exchange bound exceeds 0.8 T.
fn verdict(
    spec: &TimingSpec,
    budget: &Budget,
    analysis: &TimingAnalysis,
    highest: Option<u32>,
) -> Result<(), StudyError> {
    if !budget.fits() {
        return Err(TimingError::OverBudget {
            nodes: spec.nodes,
            rate_hz: spec.rate_hz,
            utilisation: budget.utilisation,
            bitrate_bit_s: spec.bitrate_bit_s,
        }
        .into());
    }
    if analysis.exchange.verdict != ExchangeVerdict::OnTime {
        return Err(TimingError::TooLate {
            nodes: spec.nodes,
            rate_hz: spec.rate_hz,
            worst: format_us(analysis.exchange.worst_ns),
            late_after: format_us(analysis.exchange.late_after_ns),
            highest_safe: highest.map_or("none".to_string(), |r| format!("{r} Hz")),
        }
        .into());
    }
    if !analysis.xcp_on_time() {
        return Err(TimingError::XcpLate {
            nodes: spec.nodes,
            rate_hz: spec.rate_hz,
            xcp: spec.xcp.describe(spec.format),
            verdict: xcp_verdict_line(analysis, None).unwrap_or_default(),
        }
        .into());
    }
    Ok(())
}
