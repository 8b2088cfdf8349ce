//! The option group of `tune` that says what each setting is judged on, and how.

use damper_host::coupling::bus::BusChoice;
use damper_host::studies::tune::{Criterion, TuneInput};

use crate::cli::parse::parse_positive;

/// The inputs, the criterion, the durations and where the road inputs run.
#[derive(Debug, clap::Args)]
pub struct JudgingArgs {
    /// Inputs each setting is judged on: half-round, sine-bump, ramp, random (ISO 8608, see
    /// [road] in the config), harmonic (half-car transmissibility).
    #[arg(long, value_delimiter = ',', value_parser = TuneInput::parse,
          default_value = "half-round,sine-bump,ramp,harmonic")]
    pub inputs: Vec<TuneInput>,
    /// What the recommendation minimises (mean over the inputs that define it). Default:
    /// ISO 2631-1 W_k-weighted RMS acceleration of the C.G. (ride comfort).
    #[arg(long, value_enum, default_value = "wk-rms")]
    pub criterion: Criterion,
    /// Simulated duration of each road input [s].
    #[arg(long, default_value_t = 5.0, value_parser = parse_positive)]
    pub duration: f64,
    /// Frequencies of the harmonic input (log-spaced, 0.5-10 Hz).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=200))]
    pub harmonic_points: u32,
    /// Run the road inputs against live nodes on this bus (`loopback` for the in-process test
    /// double, or a SocketCAN interface); harmonic inputs always run in-process [default:
    /// none, every input in-process].
    #[arg(long, value_parser = BusChoice::parse)]
    pub bus: Option<BusChoice>,
}
