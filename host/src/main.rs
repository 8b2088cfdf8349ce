//! `damper-host`: the plant side of the sequential-damper HIL emulator.
//!
//! Every command prints one clear line and exits 1 on error (a command-line error, a write
//! error on stdout included, see `cli::console`); one stopped by SIGINT or SIGTERM exits with
//! 130 or 143 (see `damper_host::cancel`).

mod cli;

use std::io::Write;
use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use damper_host::cancel::{cancel_on_signals, CancelToken};

/// Half-car and 1-DOF plants with sequential and constant-orifice dampers
/// (in-process, or against damper nodes on a CAN bus).
#[derive(Debug, Parser)]
#[command(name = "damper-host", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the half-car (or the 1-DOF system) over one of the paper's road inputs, in-process,
    /// and compare dampers.
    Simulate(cli::simulate::Args),
    /// Sweep the steady-state displacement transmissibility over frequency.
    Transmissibility(cli::transmissibility::Args),
    /// Damper dynamometer: sinusoidal relative motion into one strut, force loops.
    Dyno(cli::dyno::Args),
    /// Measure the host-side performance figures (see bench/run for the whole set).
    Bench(cli::bench::Args),
    /// Time the six paper cases under both couplings for the fair solver comparison.
    SolverBench(cli::solver_bench::Args),
    /// Forward frames between two CAN interfaces, injecting faults (reproducibly, by seed).
    Faultproxy(cli::faultproxy::Args),
    /// Turn a run directory into one self-contained HTML page.
    Report(cli::report::Args),
    /// Sweep the relief setting (tf or P12_0) over inputs and recommend one.
    Tune(cli::tune::Args),
    /// Run the half-car closed loop against damper nodes on a CAN bus.
    Run(cli::run::Args),
    /// Set, read or watch a running damper node (live tuning).
    Node(cli::node::Args),
    /// Print the bus-time budget of the frame set and whether it fits.
    Timing(cli::timing::Args),
    /// Write a node's A2L file: its XCP characteristics, measurements and CAN ids.
    A2l(cli::a2l::Args),
    /// Print the parameters in effect (defaults: the paper's tables) as TOML, with derived constants.
    Params(cli::params::Args),
}

fn main() -> ExitCode {
    let command = cli::command_line::with_negative_numbers(Cli::command());
    let cli = match command
        .try_get_matches()
        .and_then(|matches| Cli::from_arg_matches(&matches))
    {
        Ok(cli) => cli,
        Err(e) => return argument_error(&e),
    };
    if let Err(err) = cli::console::survive_file_size_limit() {
        warn(&format!(
            "no SIGXFSZ handler ({err}): a file over ulimit -f ends the process at once"
        ));
    }
    // The first SIGINT/SIGTERM/SIGHUP cancels the long commands: they write what they finished,
    // marked as stopped early, and the process exits with 128 + the signal number; a second
    // signal exits at once (see damper_host::cancel).
    let cancel = match cancel_on_signals() {
        Ok(token) => token,
        Err(err) => {
            warn(&format!(
                "no SIGINT/SIGTERM handler ({err}): a signal ends the process at once"
            ));
            CancelToken::process()
        }
    };
    let result = match cli.command {
        Command::Simulate(args) => cli::simulate::run(&args, &cancel),
        Command::Transmissibility(args) => cli::transmissibility::run(&args, &cancel),
        Command::Params(args) => cli::params::run(&args),
        Command::A2l(args) => cli::a2l::run(&args),
        Command::Run(args) => cli::run::run(&args),
        Command::Timing(args) => cli::timing::run(&args),
        Command::Node(args) => cli::node::run(&args),
        Command::Tune(args) => cli::tune::run(&args, &cancel),
        Command::Dyno(args) => cli::dyno::run(&args, &cancel),
        Command::Report(args) => cli::report::run(&args),
        Command::Bench(args) => cli::bench::run(&args, &cancel),
        Command::SolverBench(args) => cli::solver_bench::run(&args, &cancel),
        Command::Faultproxy(args) => cli::faultproxy::run(&args),
    };
    // What is left in stdout's buffer (a last line without its line break) is written now,
    // so that its error is this command's too.
    let result = result.and_then(|()| Ok(cli::console::flush_stdout()?));
    let status = match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let _ = writeln!(std::io::stderr(), "error: {err}");
            ExitCode::FAILURE
        }
    };
    match cancel.interruption() {
        Some(interruption) => {
            let _ = writeln!(std::io::stderr(), "stopped early: {interruption}");
            ExitCode::from(interruption.exit_status())
        }
        None => status,
    }
}

/// `--help` and `--version` print and exit 0; any other command-line error is one line on
/// stderr and exit 1, as every error.
fn argument_error(error: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        error.kind(),
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion
    ) {
        let printed = write!(std::io::stdout(), "{}", error.render())
            .and_then(|()| cli::console::flush_stdout());
        return match printed {
            Ok(()) => ExitCode::SUCCESS,
            Err(err) => {
                let _ = writeln!(std::io::stderr(), "error: {err}");
                ExitCode::FAILURE
            }
        };
    }
    let _ = writeln!(
        std::io::stderr(),
        "{}",
        cli::console::argument_error_line(error)
    );
    ExitCode::FAILURE
}

/// A warning line on stderr (never a panic if stderr cannot be written).
fn warn(message: &str) {
    damper_host::warning::warn(&format!("warning: {message}"));
}
