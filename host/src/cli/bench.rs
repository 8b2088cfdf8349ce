//! `damper-host bench`: the host-side performance figures of the README, measured in one run
//! and written as JSON (the `bench/run` script adds SciPy, the Cortex-M4 count and the VM).

use std::io::Write;
use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::studies::bench::{bench, BenchSpec};

use super::CommandError;

/// Arguments of `bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Repetitions of each timed run (the minimum is reported).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    repeat: u32,
    /// Output JSON file.
    #[arg(long, default_value = "out/bench/host.json")]
    out: PathBuf,
}

/// Measures and writes the figures; stops without writing them once `cancel` is cancelled.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    bench(
        &BenchSpec {
            repeat: args.repeat,
        },
        cancel,
        &args.out,
    )?;
    writeln!(
        crate::cli::console::stdout(),
        "wrote {}",
        args.out.display()
    )?;
    Ok(())
}
