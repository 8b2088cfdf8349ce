//! `damper-host params`: the parameters in effect and the constants derived from them.

use std::io::Write;

use damper_host::output::run_record::params_text;

use super::{coupling_with_default, CommandError, CouplingArgs, ModelArgs};

/// What `params` prints for `numerics.coupling` when neither `--coupling` nor the file sets it.
const PARAMS_COUPLING_DEFAULT: &str =
    "the config file's; unset, a comment names each command's own default";

/// Arguments of `params`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("coupling", |a| coupling_with_default(a, PARAMS_COUPLING_DEFAULT)))]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    coupling: CouplingArgs,
}

/// Prints the configuration as TOML, every key, followed by the derived damper constants as
/// comments (the text a run directory's params.toml holds).
pub fn run(args: &Args) -> Result<(), CommandError> {
    super::console::require_open_stdout()?;
    let config = args.coupling.apply(args.model.load()?);
    write!(super::console::stdout(), "{}", params_text(&config)?)?;
    Ok(())
}
