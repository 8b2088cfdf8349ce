//! How a run's plant and dampers were coupled, as metrics.json records it and the summary line
//! prints it: the coupling with its own settings (never another coupling's).

use serde::Serialize;

use crate::config::{Config, Coupling};

/// The integration method of the continuous coupling, as recorded.
pub const CONTINUOUS_METHOD: &str = crate::coupling::continuous::method::Method::RECORDED;

/// A coupling and the settings it ran with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CouplingRecord {
    /// The sampled-data coupling: the node's law once per exchange, RK4 sub-steps between.
    Sampled {
        /// Exchange period T [s].
        exchange_period_s: f64,
        /// RK4 sub-steps per exchange.
        substeps_per_exchange: u32,
    },
    /// The continuous coupling: the law inside the right-hand side of an adaptive solver.
    Continuous {
        /// The solver ([`CONTINUOUS_METHOD`]).
        method: &'static str,
        /// Relative tolerance of its steps.
        relative_tolerance: f64,
        /// Absolute tolerance, in each state's own unit.
        absolute_tolerance: f64,
        /// Longest step [s].
        max_step_s: f64,
        /// Interval of the time-series rows and of the W_k and settling samples [s].
        row_period_s: f64,
    },
}

impl CouplingRecord {
    /// `coupling` with the settings `config` gives it.
    pub fn of(config: &Config, coupling: Coupling) -> Self {
        let numerics = &config.numerics;
        match coupling {
            Coupling::Sampled => Self::Sampled {
                exchange_period_s: numerics.exchange_period_s,
                substeps_per_exchange: numerics.substeps_per_exchange,
            },
            Coupling::Continuous => {
                let settings = config.continuous_settings();
                Self::Continuous {
                    method: CONTINUOUS_METHOD,
                    relative_tolerance: settings.tolerances.relative,
                    absolute_tolerance: settings.tolerances.absolute,
                    max_step_s: settings.max_step_s,
                    row_period_s: numerics.exchange_period_s,
                }
            }
        }
    }

    /// The coupling and its settings in a few words, for a summary line.
    pub fn summary(&self) -> String {
        match *self {
            Self::Sampled {
                exchange_period_s,
                substeps_per_exchange,
            } => format!(
                "sampled coupling, exchange {} ms x {substeps_per_exchange} RK4 sub-steps",
                exchange_period_s * 1e3
            ),
            Self::Continuous {
                method,
                relative_tolerance,
                absolute_tolerance,
                row_period_s,
                ..
            } => format!(
                "continuous coupling, {method} at rtol {relative_tolerance:e} (atol \
                 {absolute_tolerance:e}), rows every {} ms",
                row_period_s * 1e3
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_coupling_records_its_own_settings_only() {
        let config = Config::default();
        let sampled = serde_json::to_value(CouplingRecord::of(&config, Coupling::Sampled));
        let sampled = sampled.unwrap();
        assert_eq!(sampled["kind"], "sampled");
        assert_eq!(sampled["exchange_period_s"], 0.001);
        assert_eq!(sampled["substeps_per_exchange"], 10);
        assert!(sampled.get("relative_tolerance").is_none());
        let continuous = serde_json::to_value(CouplingRecord::of(&config, Coupling::Continuous));
        let continuous = continuous.unwrap();
        assert_eq!(continuous["kind"], "continuous");
        assert_eq!(continuous["relative_tolerance"], 1e-5);
        assert!(continuous.get("substeps_per_exchange").is_none());
        assert!(continuous.get("exchange_period_s").is_none());
        let line = CouplingRecord::of(&config, Coupling::Continuous).summary();
        assert!(line.starts_with("continuous coupling, Tsitouras 5(4) (Dormand-Prince 5(4) on random roads) at rtol 1e-5"));
        assert!(!line.contains("sub-steps"), "{line}");
    }
}
