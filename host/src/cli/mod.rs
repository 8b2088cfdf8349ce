//! The CLI's commands, one module each, and what they share: the option groups, and running a
//! study into an output directory.

pub mod a2l;
pub mod bench;
pub mod command_line;
pub mod console;
pub mod dyno;
pub mod faultproxy;
pub mod node;
pub mod params;
pub mod parse;
pub mod report;
pub mod run;
pub mod simulate;
pub mod solver_bench;
pub mod timing;
pub mod transmissibility;
pub mod tune;

use std::path::{Path, PathBuf};

use damper_host::config::{Config, Coupling, DamperKind, ReliefSetting};
use damper_host::output::output_dir::{OutputDir, RunEnd, RunOrigin};
use damper_host::output::tables::shortened_number;
use damper_host::studies::StudyError;

use parse::{parse_dampers, parse_tuning_factor};

/// Any error a command reports: one line for the user.
pub type CommandError = Box<dyn std::error::Error>;

/// Options shared by the commands that run a model.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    /// Parameter file (TOML); keys left out keep the paper's values (see `damper-host params`)
    /// [default: none, the paper's values].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl ModelArgs {
    /// The configuration in effect.
    pub fn load(&self) -> Result<Config, CommandError> {
        Ok(match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        })
    }

    /// The configuration in effect with `flag` (a `--tf` or `--p12-0` given on the command
    /// line) laid over the file by the rule of [`Config::with_relief`]: the flag beats the
    /// file, and setting one of tf and (P12)_0 clears the other.
    pub fn load_with_relief(&self, flag: Option<ReliefSetting>) -> Result<Config, CommandError> {
        let config = self.load()?;
        let Some(setting) = flag else {
            return Ok(config);
        };
        let config = config.with_relief(setting);
        let flag = match setting {
            ReliefSetting::TuningFactor(tf) => format!("--tf {}", shortened_number(tf)),
            ReliefSetting::ReliefPressure(pa) => format!("--p12-0 {}", shortened_number(pa)),
        };
        config.validate(&format!("command line ({flag})"))?;
        Ok(config)
    }
}

/// The `--coupling` option of the in-process studies; each command adds its own default to
/// the help ([`coupling_with_default`]).
#[derive(Debug, clap::Args)]
pub struct CouplingArgs {
    /// How the plant meets its dampers: `sampled` (the node's fixed-step core, one exchange
    /// per period: what a bus does) or `continuous` (the paper's equations, adaptive
    /// Tsitouras 5(4)); beats the config file's numerics.coupling.
    #[arg(long, value_enum)]
    pub coupling: Option<Coupling>,
}

/// What `simulate` couples by when neither `--coupling` nor the config file says (the
/// study's `Coupling::Sampled`).
pub const SIMULATE_COUPLING_DEFAULT: &str = "sampled";

/// What the design studies (`transmissibility`, `tune`, campaigns) couple by when neither
/// `--coupling` nor the config file says ([`Config::design_study_coupling`]).
pub const DESIGN_STUDY_COUPLING_DEFAULT: &str =
    "continuous, or sampled if the relief valve has a time constant";

/// `--coupling`'s help with the default of the command it is in.
pub fn coupling_with_default(arg: clap::Arg, default: &str) -> clap::Arg {
    let help = arg.get_help().map(ToString::to_string).unwrap_or_default();
    arg.help(format!("{help} [default: {default}]"))
}

impl CouplingArgs {
    /// `config` with `--coupling` laid over it, if given.
    pub fn apply(&self, mut config: Config) -> Config {
        if let Some(coupling) = self.coupling {
            config.numerics.coupling = Some(coupling);
        }
        config
    }
}

/// The `--force` option of the commands that write an output directory.
#[derive(Debug, clap::Args)]
pub struct OutputArgs {
    /// Replace the previous run in a non-empty --out directory: the files its manifest.json
    /// lists (and report.html) are removed first. Without it a non-empty directory is
    /// refused; with it, a directory holding anything else still is.
    #[arg(long)]
    pub force: bool,
}

impl OutputArgs {
    /// Prepares `dir` for a run of `command` with `config` and `coupling` (see
    /// [`OutputDir::prepare`]); the manifest records this process's command line.
    pub fn prepare(
        &self,
        dir: &Path,
        command: &str,
        config: &Config,
        coupling: Coupling,
    ) -> Result<OutputDir, CommandError> {
        let arguments = std::env::args_os()
            .skip(1)
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let origin = RunOrigin {
            command,
            arguments,
            config,
            coupling,
        };
        Ok(OutputDir::prepare(dir, origin, self.force)?)
    }

    /// Prepares `dir` for `command` with `config` and `coupling`, runs `study` into it (its
    /// table to stdout), and ends the manifest: failed if the study failed, else as `end` says
    /// of its value. The study's value, or the manifest's write error.
    pub fn run_study<T>(
        &self,
        dir: &Path,
        (command, config, coupling): (&str, &Config, Coupling),
        study: impl FnOnce(&mut OutputDir, &mut console::Stdout) -> Result<T, StudyError>,
        end: impl FnOnce(&T) -> RunEnd,
    ) -> Result<T, CommandError> {
        let mut output = self.prepare(dir, command, config, coupling)?;
        let result = study(&mut output, &mut console::stdout());
        let end = match &result {
            Err(e) => RunEnd::Failed(e.to_string()),
            Ok(value) => end(value),
        };
        let finished = output.finish(end);
        let value = result?;
        finished?;
        Ok(value)
    }
}

/// The `--mdf4` option of the half-car runs.
#[derive(Debug, clap::Args)]
pub struct Mdf4Args {
    /// Also write run.mf4 (ASAM MDF 4.1, for CANape, INCA and asammdf): each damper's time
    /// series with units and, for a bus run, every frame of traffic.log as CAN bus logging.
    /// Off by default: it holds the CSVs' data again.
    #[arg(long)]
    pub mdf4: bool,
}

/// The damper options of the commands that run one strut kind after the other.
#[derive(Debug, clap::Args)]
pub struct DamperArgs {
    /// Damper(s): constant, sequential, or both (one after the other; `both` compares them).
    // `::std::vec::Vec`: one value that is a list, not a repeatable option (clap's rule).
    #[arg(long, default_value = "both", value_parser = parse_dampers)]
    pub damper: ::std::vec::Vec<DamperKind>,
    /// Tuning factor tf of the sequential damper; beats the config file's tf and
    /// relief_pressure_pa [default: the config file's relief setting, tf 1 without one].
    #[arg(long, value_parser = parse_tuning_factor)]
    pub tf: Option<f64>,
}

impl DamperArgs {
    /// The relief setting `--tf` lays over the configuration, if given.
    pub fn relief_flag(&self) -> Option<ReliefSetting> {
        self.tf.map(ReliefSetting::TuningFactor)
    }
}
