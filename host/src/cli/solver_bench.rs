//! `damper-host solver-bench`: the six paper cases under the continuous coupling at several
//! tolerances and under the sampled-data coupling, timed, as JSON for `bench/fair.py`.

use std::io::Write;
use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::files::output::output_directory;
use damper_host::studies::solver_bench::{solver_bench, SolverBenchSpec};

use super::parse::parse_swept_tolerance;
use super::{CommandError, ModelArgs};

/// Arguments of `solver-bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Relative tolerances of the continuous coupling, comma-separated, 1e-12 to 1e-2 (wider
    /// than a run accepts: the bench measures each one's error).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = parse_swept_tolerance,
          default_value = "1e-3,1e-4,1e-5,1e-6,1e-7,1e-8")]
    rtol: Vec<f64>,
    /// Timed repetitions per case (the fastest is reported).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    repeat: u32,
    /// Directory for the JSON files (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out/bench/fair")]
    out_dir: PathBuf,
    #[command(flatten)]
    model: ModelArgs,
}

/// Measures and writes the files.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load()?;
    output_directory(&args.out_dir)?;
    let spec = SolverBenchSpec {
        relative_tolerances: args.rtol.clone(),
        repeat: args.repeat,
    };
    let written = solver_bench(&spec, &config, cancel, &args.out_dir)?;
    let mut out = crate::cli::console::stdout();
    for name in written {
        writeln!(out, "wrote {}", args.out_dir.join(name).display())?;
    }
    Ok(())
}
