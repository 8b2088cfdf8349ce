//! `damper-host timing`: the bus-time budget of the frame set (DESIGN 6), the worst-case
//! response time of every frame (Davis et al. 2007) and the Motion-to-Force bound of one
//! exchange against the late threshold.

use std::io::Write;

use damper_host::coupling::bus::budget::Budget;
use damper_host::coupling::bus::response_time::{
    format_us, highest_safe_rate_hz, ExchangeSpec, ExchangeVerdict, FrameResponse, Unbounded,
    Verdict, DEFAULT_NODE_CLOCK_HZ, NODE_INSTRUCTIONS_PER_EXCHANGE,
};

use super::{parse_positive, CommandError};

/// Arguments of `timing`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Bus bitrate [bit/s].
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(10_000..=1_000_000))]
    bitrate: u32,
    /// Exchange rate [Hz].
    #[arg(long, default_value_t = 1000.0, value_parser = parse_positive)]
    rate: f64,
    /// Number of nodes (struts) on the bus.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    nodes: u32,
    /// Node core clock [Hz] (default: the STM32F405's 168 MHz).
    #[arg(long, default_value_t = DEFAULT_NODE_CLOCK_HZ, value_parser = parse_positive)]
    node_clock_hz: f64,
    /// Node instructions per exchange (default: 834, measured under QEMU by firmware/qemu).
    #[arg(long, default_value_t = NODE_INSTRUCTIONS_PER_EXCHANGE, value_parser = clap::value_parser!(u32).range(1..))]
    node_instructions: u32,
}

/// A period or deadline for the table [ms].
fn ms(ns: u64) -> String {
    format!("{:.3}", ns as f64 / 1e6)
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

fn table_row(frame: &FrameResponse) -> String {
    let m = &frame.message;
    let (response, ok) = match frame.verdict {
        Verdict::Meets => (frame.response_ns.map_or("-".into(), us), "yes".to_string()),
        Verdict::MissesDeadline => (frame.response_ns.map_or("-".into(), us), "NO".to_string()),
        Verdict::Unbounded(Unbounded::Overloaded { utilisation }) => (
            "unbounded".into(),
            format!("NO (load {:.0} %)", utilisation * 100.0),
        ),
        Verdict::Unbounded(_) => ("unbounded".into(), "NO".to_string()),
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

/// Prints the budget, the per-frame table and the exchange bound; exits non-zero if the frame
/// set does not fit or the exchange bound exceeds 0.8 T.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let budget = Budget::new(args.bitrate, args.rate, args.nodes);
    let spec = ExchangeSpec {
        node_clock_hz: args.node_clock_hz,
        node_instructions: args.node_instructions,
        ..ExchangeSpec::new(args.bitrate, args.rate, args.nodes)
    };
    let analysis = spec.analyse()?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "budget: {}", budget.report())?;
    writeln!(
        out,
        "response times (Davis, Burns, Bril, Lukkien 2007; times from the exchange start; node \
         {} instructions at {:.0} MHz = {}):",
        args.node_instructions,
        args.node_clock_hz / 1e6,
        format_us(analysis.exchange.node_execution_ns)
    )?;
    writeln!(
        out,
        "{:<15} {:<5} {:>7} {:>8} {:>7} {:>7} {:>10} {:>8}  ok",
        "frame", "id", "C [us]", "T [ms]", "J [us]", "B [us]", "R [us]", "D [ms]"
    )?;
    for frame in &analysis.frames {
        writeln!(out, "{}", table_row(frame))?;
    }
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
    let highest = highest_safe_rate_hz(&spec);
    writeln!(
        out,
        "highest rate with the exchange bound within 0.8 T: {}",
        highest.map_or("none".to_string(), |r| format!("{r} Hz"))
    )?;

    if !budget.fits() {
        return Err(format!(
            "{} nodes at {} Hz need {:.1} % of a {} bit/s bus",
            args.nodes,
            args.rate,
            budget.utilisation * 100.0,
            args.bitrate
        )
        .into());
    }
    if analysis.exchange.verdict != ExchangeVerdict::OnTime {
        return Err(format!(
            "{} nodes at {} Hz: worst-case Motion-to-Force latency {} exceeds 0.8 T = {}; \
             highest safe rate {}",
            args.nodes,
            args.rate,
            format_us(analysis.exchange.worst_ns),
            format_us(analysis.exchange.late_after_ns),
            highest.map_or("none".to_string(), |r| format!("{r} Hz"))
        )
        .into());
    }
    Ok(())
}
