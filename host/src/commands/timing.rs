//! `damper-host timing`: the bus-time budget of the frame set (DESIGN 6).

use std::io::Write;

use damper_host::bus::budget::Budget;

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
}

/// Prints the budget; exits non-zero if the frame set does not fit.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let budget = Budget::new(args.bitrate, args.rate, args.nodes);
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", budget.report())?;
    if budget.fits() {
        Ok(())
    } else {
        Err(format!(
            "{} nodes at {} Hz need {:.1} % of a {} bit/s bus",
            args.nodes,
            args.rate,
            budget.utilisation * 100.0,
            args.bitrate
        )
        .into())
    }
}
