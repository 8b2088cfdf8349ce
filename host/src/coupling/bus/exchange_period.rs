//! The exchange period of a run against damper nodes, as one typed value: a whole number of
//! microseconds, the unit the nodes step in (`damper-node --period-us`, read back as
//! `ParamId::ExchangePeriodUs`). It is made once, from `--rate` or the configuration's
//! `numerics.exchange_period_s`, and every consumer (the plant's step, the pacing, the bus
//! budget and response time, the loopback nodes, the connect check) takes it from there. A
//! period that is not a whole number of microseconds is refused: the host and the nodes would
//! step differently while the connect check, which compares microseconds, passed.

use std::time::Duration;

/// Longest period a node carries [us] (`u32` microseconds).
const MAX_MICROS: f64 = u32::MAX as f64;

/// Relative distance from a whole microsecond still taken as that microsecond (the rounding
/// of a decimal rate such as 3003.003003 Hz, never a step of its own).
const WHOLE_TOLERANCE: f64 = 1e-9;

/// A run's exchange period: whole microseconds, > 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct ExchangePeriod {
    micros: u32,
}

/// Why a rate or period cannot be the exchange period of a run against nodes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PeriodError {
    /// The period is not a whole number of microseconds.
    #[error(
        "{source_name}: the exchange period {period_us} us is not a whole number of microseconds, \
         the unit the nodes step in (damper-node --period-us); {suggestion}"
    )]
    NotWholeMicroseconds {
        /// Where the value came from (`--rate 3000`).
        source_name: String,
        /// The period, formatted [us].
        period_us: String,
        /// What to give instead.
        suggestion: String,
    },
    /// Not a finite period of at least 1 us that a node can carry.
    #[error("{source_name}: the exchange period must be between 1 us and {MAX_MICROS} us, got {period_us} us")]
    OutOfRange {
        /// Where the value came from.
        source_name: String,
        /// The period, formatted [us].
        period_us: String,
    },
}

impl ExchangePeriod {
    /// A period of `micros` microseconds; `None` for 0.
    pub fn from_micros(micros: u32) -> Option<Self> {
        (micros > 0).then_some(Self { micros })
    }

    /// The period of an exchange rate given as `--rate` [Hz].
    pub fn from_rate_hz(rate_hz: f64) -> Result<Self, PeriodError> {
        let source_name = format!("--rate {rate_hz}");
        let period = Self::whole(1e6 / rate_hz, &source_name)?;
        period.map_err(|period_us| PeriodError::NotWholeMicroseconds {
            source_name,
            period_us: format_micros(period_us),
            suggestion: rate_suggestion(period_us),
        })
    }

    /// The period of a configuration's `numerics.exchange_period_s` [s].
    pub fn from_secs(period_s: f64, source_name: &str) -> Result<Self, PeriodError> {
        let period = Self::whole(period_s * 1e6, source_name)?;
        period.map_err(|period_us| PeriodError::NotWholeMicroseconds {
            source_name: source_name.to_string(),
            period_us: format_micros(period_us),
            suggestion: format!(
                "set it to {:e} or {:e} s",
                period_us.floor().max(1.0) / 1e6,
                period_us.ceil() / 1e6
            ),
        })
    }

    /// `Ok(Ok(period))` if `period_us` is a whole number of microseconds in range,
    /// `Ok(Err(period_us))` if it is in range but not whole.
    fn whole(period_us: f64, source_name: &str) -> Result<Result<Self, f64>, PeriodError> {
        if !(period_us.is_finite() && (1.0 - WHOLE_TOLERANCE..=MAX_MICROS).contains(&period_us)) {
            return Err(PeriodError::OutOfRange {
                source_name: source_name.to_string(),
                period_us: format_micros(period_us),
            });
        }
        let nearest = period_us.round();
        Ok(
            if (period_us - nearest).abs() <= WHOLE_TOLERANCE * nearest {
                Ok(Self {
                    micros: nearest as u32,
                })
            } else {
                Err(period_us)
            },
        )
    }

    /// The period in whole microseconds, as a node carries it.
    pub fn micros(self) -> u32 {
        self.micros
    }

    /// The period [s], the f64 nearest the whole microseconds (the plant's step).
    pub fn secs_f64(self) -> f64 {
        f64::from(self.micros) / 1e6
    }

    /// The period as a `Duration` (exact).
    pub fn duration(self) -> Duration {
        Duration::from_micros(u64::from(self.micros))
    }

    /// The exchange rate [Hz].
    pub fn rate_hz(self) -> f64 {
        1e6 / f64::from(self.micros)
    }
}

/// A period [us] for a message: as short as it reads exactly to 3 decimals.
fn format_micros(period_us: f64) -> String {
    let text = format!("{period_us:.3}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The whole-number rates nearest `period_us` whose periods are whole microseconds (the
/// divisors of 1,000,000 around 1e6 / period).
fn rate_suggestion(period_us: f64) -> String {
    let rate = 1e6 / period_us;
    let divides = |r: &u32| 1_000_000 % r == 0;
    let below = (1..=rate.floor() as u32).rev().find(divides);
    let above = (rate.ceil() as u32..=1_000_000).find(divides);
    let show = |r: u32| format!("{r} Hz ({} us)", 1_000_000 / r);
    match (below, above) {
        (Some(b), Some(a)) => format!("take e.g. --rate {} or --rate {}", show(b), show(a)),
        (Some(r), None) | (None, Some(r)) => format!("take e.g. --rate {}", show(r)),
        (None, None) => "take a rate that divides 1,000,000".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rate_of_whole_microseconds_is_carried_exactly() {
        let period = ExchangePeriod::from_rate_hz(2500.0).unwrap();
        assert_eq!(period.micros(), 400);
        assert_eq!(period.duration(), Duration::from_micros(400));
        assert_eq!(period.secs_f64(), 400e-6);
        assert_eq!(period.rate_hz(), 2500.0);
        // A decimal rate whose period is a whole microsecond to within its rounding.
        assert_eq!(
            ExchangePeriod::from_rate_hz(1e6 / 333.0).unwrap().micros(),
            333
        );
    }

    #[test]
    fn three_kilohertz_is_refused_in_one_line_with_rates_that_work() {
        let error = ExchangePeriod::from_rate_hz(3000.0)
            .unwrap_err()
            .to_string();
        assert_eq!(
            error,
            "--rate 3000: the exchange period 333.333 us is not a whole number of \
             microseconds, the unit the nodes step in (damper-node --period-us); take e.g. \
             --rate 2500 Hz (400 us) or --rate 3125 Hz (320 us)"
        );
        assert!(!error.contains('\n'));
    }

    #[test]
    fn a_config_period_of_fractional_microseconds_is_refused_with_its_neighbours() {
        let error = ExchangePeriod::from_secs(1.0 / 3000.0, "config c.toml")
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("config c.toml: the exchange period 333.333 us"),
            "{error}"
        );
        assert!(error.ends_with("set it to 3.33e-4 or 3.34e-4 s"), "{error}");
        assert_eq!(
            ExchangePeriod::from_secs(0.001, "config").unwrap().micros(),
            1000
        );
    }

    #[test]
    fn periods_outside_what_a_node_carries_are_refused() {
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e6, 1e-6] {
            assert!(
                matches!(
                    ExchangePeriod::from_rate_hz(rate),
                    Err(PeriodError::OutOfRange { .. })
                ),
                "{rate}"
            );
        }
        assert_eq!(ExchangePeriod::from_micros(0), None);
    }
}
