//! The parsers of the CLI's option values: each names the text it refuses and why.

use damper_host::config::DamperKind;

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

/// Parses a number with an optional SI suffix: `k` (10^3), `M` (10^6) or `G` (10^9), so that
/// `500k`, `1M`, `1e6` and `1000000` are the same kind of value. A lower-case `m` (milli) is
/// refused, naming `M`.
pub fn parse_si_number(text: &str) -> Result<f64, String> {
    let trimmed = text.trim();
    let (number, scale) = match trimmed.char_indices().last() {
        Some((at, 'k' | 'K')) => (&trimmed[..at], 1e3),
        Some((at, 'M')) => (&trimmed[..at], 1e6),
        Some((at, 'G')) => (&trimmed[..at], 1e9),
        Some((_, 'm')) => {
            return Err(format!(
                "{} has the suffix m (milli); mega is M (e.g. 1M)",
                quoted(text)
            ))
        }
        _ => (trimmed, 1.0),
    };
    number
        .parse::<f64>()
        .map(|value| value * scale)
        .map_err(|_| format!("{} is not a number (SI suffixes: k, M, G)", quoted(text)))
}

/// Parses a rate or frequency [Hz] (e.g. `--rate 2k`, `--node-clock-hz 168M`): finite, > 0,
/// SI suffixes allowed.
pub fn parse_rate_hz(text: &str) -> Result<f64, String> {
    let value = parse_si_number(text)?;
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!("must be finite and > 0 Hz, got {value}"))
    }
}

/// The nominal (arbitration-phase) bit rates the checks accept [bit/s].
pub const BITRATE_RANGE_BIT_S: std::ops::RangeInclusive<u32> = 10_000..=1_000_000;

/// The CAN FD data-phase bit rates the checks accept [bit/s].
pub const DATA_BITRATE_RANGE_BIT_S: std::ops::RangeInclusive<u32> = 10_000..=15_000_000;

/// Parses a CAN bit rate [bit/s] within `range`: a whole number, SI suffixes allowed
/// (`500k`, `1M`, `1e6`).
fn parse_bitrate_in(text: &str, range: &std::ops::RangeInclusive<u32>) -> Result<u32, String> {
    let value = parse_si_number(text)?;
    let whole = value.round();
    if whole != value || !(f64::from(*range.start())..=f64::from(*range.end())).contains(&value) {
        return Err(format!(
            "a bit rate must be a whole number of bit/s from {} to {}, got {value}",
            range.start(),
            range.end()
        ));
    }
    Ok(whole as u32)
}

/// Parses `--bitrate` (the nominal, arbitration-phase bit rate) within [`BITRATE_RANGE_BIT_S`].
pub fn parse_bitrate(text: &str) -> Result<u32, String> {
    parse_bitrate_in(text, &BITRATE_RANGE_BIT_S)
}

/// Parses `--data-bitrate` (CAN FD's data phase) within [`DATA_BITRATE_RANGE_BIT_S`].
pub fn parse_data_bitrate(text: &str) -> Result<u32, String> {
    parse_bitrate_in(text, &DATA_BITRATE_RANGE_BIT_S)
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

/// Parses a rate from 0 to 1 MHz [Hz] (0: none).
pub fn parse_rate_or_zero(text: &str) -> Result<f64, String> {
    let value = parse_number(text)?;
    if (0.0..=1e6).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be from 0 to 1e6 Hz, got {value}"))
    }
}

/// Parses a relative tolerance `solver-bench` may sweep
/// ([`SWEPT_RELATIVE_TOLERANCE_RANGE`](damper_host::config::SWEPT_RELATIVE_TOLERANCE_RANGE)).
pub fn parse_swept_tolerance(text: &str) -> Result<f64, String> {
    let value = parse_number(text)?;
    let range = damper_host::config::SWEPT_RELATIVE_TOLERANCE_RANGE;
    if range.contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "must be {:e} to {:e}, got {value}",
            range.start(),
            range.end()
        ))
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

/// Longest `--duration` [s]: a day.
const MAX_PROXY_DURATION_S: f64 = 86_400.0;

/// Parses the proxy's `--duration`: positive, at most a day.
pub fn parse_proxy_duration(text: &str) -> Result<f64, String> {
    let seconds = parse_positive(text)?;
    if seconds <= MAX_PROXY_DURATION_S {
        Ok(seconds)
    } else {
        Err(format!(
            "at most {MAX_PROXY_DURATION_S} s (a day), got {seconds:e}"
        ))
    }
}

/// Parses a probability in [0, 1].
pub fn parse_probability(text: &str) -> Result<f64, String> {
    let p = parse_number(text)?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("a probability must be in [0, 1], got {p}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_dampers_run_constant_first() {
        assert_eq!(
            parse_dampers("both"),
            Ok(vec![DamperKind::Constant, DamperKind::Sequential])
        );
        assert_eq!(
            parse_dampers("sequential"),
            Ok(vec![DamperKind::Sequential])
        );
    }

    #[test]
    fn rates_and_bit_rates_take_si_suffixes() {
        assert_eq!(parse_bitrate("500k"), Ok(500_000));
        assert_eq!(parse_bitrate("1M"), Ok(1_000_000));
        assert_eq!(parse_bitrate("1e6"), Ok(1_000_000));
        assert_eq!(parse_bitrate("125000"), Ok(125_000));
        assert_eq!(parse_data_bitrate("5M"), Ok(5_000_000));
        assert_eq!(parse_rate_hz("2k"), Ok(2000.0));
        assert_eq!(parse_rate_hz("168M"), Ok(168e6));
        assert_eq!(parse_rate_hz("2.5k"), Ok(2500.0));
    }

    #[test]
    fn a_bit_rate_out_of_range_or_not_whole_is_refused_naming_the_range() {
        for text in ["2M", "5k", "1.5", "-1M"] {
            let err = parse_bitrate(text).unwrap_err();
            assert!(err.contains("10000 to 1000000"), "{text}: {err}");
        }
        let milli = parse_bitrate("1m").unwrap_err();
        assert!(milli.contains("mega is M"), "{milli}");
        assert!(parse_rate_hz("-1k").unwrap_err().contains("> 0 Hz"));
        assert!(parse_rate_hz("fast").unwrap_err().contains("not a number"));
    }

    #[test]
    fn an_unknown_damper_is_named_with_the_choices() {
        let err = parse_dampers("linear").unwrap_err();
        assert!(
            err.contains("'linear'") && err.contains("constant, sequential, both"),
            "{err}"
        );
    }
}
