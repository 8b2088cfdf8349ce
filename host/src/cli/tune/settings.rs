//! The option group of `tune` that names the relief settings to try.

use damper_host::config::ReliefSetting;
use damper_host::studies::tune::sweep::tuning_factor_range;

use crate::cli::parse::{parse_positive, parse_tuning_factor};
use crate::cli::CommandError;

/// Tuning factors (a list, or an even range) or relief pressures.
#[derive(Debug, clap::Args)]
pub struct SettingsArgs {
    /// Tuning factors to try, comma-separated [default: --tf-points from --tf-from to --tf-to].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = parse_tuning_factor, conflicts_with = "p12_0")]
    tf: Vec<f64>,
    /// Lowest tuning factor of the default sweep.
    #[arg(long, default_value_t = 0.5, value_parser = parse_tuning_factor)]
    tf_from: f64,
    /// Highest tuning factor of the default sweep.
    #[arg(long, default_value_t = 2.0, value_parser = parse_tuning_factor)]
    tf_to: f64,
    /// Number of tuning factors of the default sweep (evenly spaced).
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u32).range(1..=200))]
    tf_points: u32,
    /// Relief pressures (P12)_0 [Pa] to try on both axles instead of tuning factors
    /// [default: none, tuning factors].
    #[arg(long = "p12-0", value_delimiter = ',', allow_hyphen_values = true, value_parser = parse_positive)]
    p12_0: Vec<f64>,
}

impl SettingsArgs {
    /// The settings to try: --p12-0, --tf, or --tf-points evenly from --tf-from to --tf-to;
    /// an error if the range is upside down.
    pub fn planned(&self) -> Result<Vec<ReliefSetting>, CommandError> {
        if self.tf_from > self.tf_to {
            return Err(format!(
                "--tf-from ({}) must not exceed --tf-to ({})",
                self.tf_from, self.tf_to
            )
            .into());
        }
        Ok(if !self.p12_0.is_empty() {
            let pressure = |&p: &f64| ReliefSetting::ReliefPressure(p);
            self.p12_0.iter().map(pressure).collect()
        } else if !self.tf.is_empty() {
            let factor = |&tf: &f64| ReliefSetting::TuningFactor(tf);
            self.tf.iter().map(factor).collect()
        } else {
            tuning_factor_range(self.tf_from, self.tf_to, self.tf_points)
        })
    }
}
