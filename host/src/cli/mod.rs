//! The CLI's commands, one module each, and what they share.

pub mod bench;
pub mod dyno;
pub mod faultproxy;
pub mod node;
pub mod params;
pub mod report;
pub mod run;
pub mod simulate;
pub mod timing;
pub mod transmissibility;
pub mod tune;

use std::path::{Path, PathBuf};

use damper_host::config::{Config, DamperKind, ReliefSetting};
use damper_host::output::output_dir::{OutputDir, RunEnd};
pub use damper_host::output::tables::shortened_number;

/// Any error a command reports: one line for the user.
pub type CommandError = Box<dyn std::error::Error>;

/// Options shared by the commands that run a model.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    /// Parameter file (TOML); keys left out keep the paper's values (see `damper-host params`).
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
    /// Prepares `dir` for a run of `command` (see [`OutputDir::prepare`]); the manifest records
    /// this process's command line.
    pub fn prepare(&self, dir: &Path, command: &str) -> Result<OutputDir, CommandError> {
        let arguments = std::env::args_os()
            .skip(1)
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        Ok(OutputDir::prepare(dir, command, arguments, self.force)?)
    }
}

/// Ends the manifest of `output` by the command's `result`: failed if it is an error,
/// stopped early if `stopped_early` says why, complete otherwise. Returns the command's
/// result, or the manifest's write error if the command had none.
pub fn finish_output(
    output: OutputDir,
    result: Result<(), CommandError>,
    stopped_early: Option<String>,
) -> Result<(), CommandError> {
    let end = match (&result, stopped_early) {
        (Err(e), _) => RunEnd::Failed(e.to_string()),
        (Ok(()), Some(reason)) => RunEnd::StoppedEarly(reason),
        (Ok(()), None) => RunEnd::Complete,
    };
    let finished = output.finish(end);
    result?;
    Ok(finished?)
}

/// Parses `--damper`: `constant`, `sequential`, or `both` (constant first, then sequential).
pub fn parse_dampers(text: &str) -> Result<Vec<DamperKind>, String> {
    match text.trim() {
        "constant" => Ok(vec![DamperKind::Constant]),
        "sequential" => Ok(vec![DamperKind::Sequential]),
        "both" => Ok(vec![DamperKind::Constant, DamperKind::Sequential]),
        other => Err(format!(
            "{} is not a damper (constant, sequential, both)",
            quoted(other)
        )),
    }
}

/// A `--tf` flag as the relief setting it lays over the configuration.
pub fn tf_flag(tf: Option<f64>) -> Option<ReliefSetting> {
    tf.map(ReliefSetting::TuningFactor)
}

/// Parses a tuning factor: finite and > 0.
pub fn parse_tuning_factor(text: &str) -> Result<f64, String> {
    parse_positive(text).map_err(|reason| format!("tuning factor {reason}"))
}

/// Longest simulated duration a run accepts [s]: its CSV holds one row per exchange (about
/// 120 bytes), so an hour at 1 kHz is about 0.4 GB of disk.
pub const MAX_DURATION_S: f64 = 3600.0;

/// Parses a simulated duration: finite, > 0 and at most [`MAX_DURATION_S`].
pub fn parse_duration(text: &str) -> Result<f64, String> {
    let value = parse_positive(text)?;
    if value <= MAX_DURATION_S {
        Ok(value)
    } else {
        Err(format!(
            "at most {MAX_DURATION_S} s (the run writes one CSV row per exchange), got {value}"
        ))
    }
}

/// `text` quoted for an error message, cut to 40 characters.
fn quoted(text: &str) -> String {
    const MAX_CHARS: usize = 40;
    let total = text.chars().count();
    if total <= MAX_CHARS {
        format!("'{text}'")
    } else {
        let kept: String = text.chars().take(MAX_CHARS).collect();
        format!("'{kept}...' ({total} characters)")
    }
}

/// Parses a number, naming the text (cut to 40 characters) if it is not one.
pub fn parse_number(text: &str) -> Result<f64, String> {
    text.trim()
        .parse()
        .map_err(|_| format!("{} is not a number", quoted(text)))
}

/// Parses a finite, strictly positive number.
pub fn parse_positive(text: &str) -> Result<f64, String> {
    let value = parse_number(text)?;
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!("must be finite and > 0, got {value}"))
    }
}

/// Parses a finite, strictly positive number the node's f32 arithmetic holds.
pub fn parse_positive_f32(text: &str) -> Result<f64, String> {
    let value = parse_positive(text)?;
    if value <= f64::from(f32::MAX) {
        Ok(value)
    } else {
        Err(format!(
            "too large for the node's f32 arithmetic (at most 3.4e38), got {value:e}"
        ))
    }
}

/// Parses a time constant for the node: finite, >= 0 and within f32.
pub fn parse_time_constant(text: &str) -> Result<f64, String> {
    let value = parse_number(text)?;
    if value == 0.0 {
        Ok(value)
    } else {
        parse_positive_f32(text)
    }
}

/// Parses a fraction in (0, 1].
pub fn parse_fraction(text: &str) -> Result<f64, String> {
    let value = parse_number(text)?;
    if value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(format!("must be in (0, 1], got {value}"))
    }
}
