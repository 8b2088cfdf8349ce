//! `damper-host node`: set, read and watch the parameters and status of a running node.

mod options;

use damper_host::studies::live_tuning::{print_parameters, print_status, set_parameters};

use super::CommandError;
use options::{Changes, Target};

/// Arguments of `node`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Change parameters (applied at the node's next step boundary) and print the read-back.
    Set {
        #[command(flatten)]
        target: Target,
        #[command(flatten)]
        changes: Changes,
    },
    /// Print every parameter of a node.
    Get {
        #[command(flatten)]
        target: Target,
    },
    /// Wait for the node's next heartbeat and print its state and fault counters.
    Status {
        #[command(flatten)]
        target: Target,
    },
}

/// Runs the action.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = crate::cli::console::stdout();
    match &args.action {
        Action::Set { target, changes } => {
            // Every value is checked (by the argument parsers) before the bus is opened.
            let target = target.resolve()?;
            let settings = changes.settings(target.node)?;
            if settings.is_empty() {
                return Err(
                    "node set: give at least one of --tf, --p12-0, --mode, --valve-tau, --reseat"
                        .into(),
                );
            }
            Ok(set_parameters(&target, &settings, &mut out)?)
        }
        Action::Get { target } => Ok(print_parameters(&target.resolve()?, &mut out)?),
        Action::Status { target } => Ok(print_status(&target.resolve()?, &mut out)?),
    }
}
