//! Printed tables of metrics: one column per run, NaN and infinities spelled out.

use std::fmt::Write as _;

use crate::output::metrics::{Metrics, StrutMetrics};

/// One column of [`metrics_table`]: a run's label and metrics.
#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    /// Header of the column (e.g. the damper kind).
    pub label: &'a str,
    /// The run's metrics.
    pub metrics: &'a Metrics,
    /// Whether the run reached the road input; one that did not has no settling time to
    /// report ("not reached" instead of "not settled").
    pub input_reached: bool,
}

/// What a metric cell holds.
#[derive(Debug, Clone, Copy)]
enum Value {
    Number(f64),
    Unsettled,
}

/// Each scalar metric of metrics.json: its key, the name the tables give it, and its unit.
pub const SCALAR_METRICS: [(&str, &str, &str); 7] = [
    ("peak_heave_m", "peak heave |x|", "m"),
    ("peak_pitch_rad", "peak pitch |theta|", "rad"),
    ("peak_heave_accel_m_s2", "peak C.G. accel |x''|", "m/s^2"),
    ("rms_heave_accel_m_s2", "RMS C.G. accel", "m/s^2"),
    ("wk_rms_heave_accel_m_s2", "W_k RMS C.G. accel", "m/s^2"),
    ("heave_settling_time_s", "heave settling (2 %)", "s"),
    ("pitch_settling_time_s", "pitch settling (2 %)", "s"),
];

/// Each per-strut metric of metrics.json: its key, the name the tables give it (after the
/// strut's name), and its unit.
pub const STRUT_METRICS: [(&str, &str, &str); 2] = [
    ("peak_damper_force_n", "damper force", "N"),
    ("peak_relative_velocity_m_s", "|dZ|", "m/s"),
];

/// The name and unit of the scalar metric `key` ([`SCALAR_METRICS`]).
fn scalar_label(key: &str) -> (&'static str, &'static str) {
    SCALAR_METRICS
        .iter()
        .find(|(k, _, _)| *k == key)
        .map_or(("?", ""), |(_, name, unit)| (name, unit))
}

/// The change of `b` against `a` in % (negative = lower), if it is a finite number.
pub fn change_percent(a: f64, b: f64) -> Option<f64> {
    let change = (b - a) / a * 100.0;
    (a != 0.0 && change.is_finite()).then_some(change)
}

struct Row {
    name: String,
    unit: &'static str,
    values: Vec<Option<Value>>,
}

fn rows(columns: &[Column<'_>]) -> Vec<Row> {
    let scalar = |key: &str, get: &dyn Fn(&Metrics) -> f64| Row {
        name: scalar_label(key).0.to_string(),
        unit: scalar_label(key).1,
        values: columns
            .iter()
            .map(|c| Some(Value::Number(get(c.metrics))))
            .collect(),
    };
    let settling = |key: &str, get: &dyn Fn(&Metrics) -> Option<f64>| Row {
        name: scalar_label(key).0.to_string(),
        unit: scalar_label(key).1,
        values: columns
            .iter()
            .map(|c| match (c.input_reached, get(c.metrics)) {
                (false, _) => None,
                (true, Some(t)) => Some(Value::Number(t)),
                (true, None) => Some(Value::Unsettled),
            })
            .collect(),
    };
    let mut rows = vec![
        scalar("peak_heave_m", &|m| m.peak_heave_m),
        scalar("peak_pitch_rad", &|m| m.peak_pitch_rad),
        scalar("peak_heave_accel_m_s2", &|m| m.peak_heave_accel_m_s2),
        scalar("rms_heave_accel_m_s2", &|m| m.rms_heave_accel_m_s2),
        scalar("wk_rms_heave_accel_m_s2", &|m| m.wk_rms_heave_accel_m_s2),
        settling("heave_settling_time_s", &|m| m.heave_settling_time_s),
        settling("pitch_settling_time_s", &|m| m.pitch_settling_time_s),
    ];
    let strut_count = columns.first().map_or(0, |c| c.metrics.struts.len());
    for i in 0..strut_count {
        let name = columns
            .first()
            .and_then(|c| c.metrics.struts.get(i))
            .map_or("?", |s| s.name);
        let strut = |get: fn(&StrutMetrics) -> f64| -> Vec<Option<Value>> {
            columns
                .iter()
                .map(|c| c.metrics.struts.get(i).map(|s| Value::Number(get(s))))
                .collect()
        };
        let [(_, force, force_unit), (_, speed, speed_unit)] = STRUT_METRICS;
        rows.push(Row {
            name: format!("peak {name} {force}"),
            unit: force_unit,
            values: strut(|s| s.peak_damper_force_n),
        });
        rows.push(Row {
            name: format!("peak {name} {speed}"),
            unit: speed_unit,
            values: strut(|s| s.peak_relative_velocity_m_s),
        });
    }
    rows
}

/// The text of a table cell: a value, or what stands in for one (never NaN or inf).
fn cell(value: Option<Value>) -> String {
    match value {
        Some(Value::Number(v)) => number_cell(v),
        Some(Value::Unsettled) => "not settled".to_string(),
        None => "not reached".to_string(),
    }
}

/// A number for a table: 4 decimals, or "not finite" for NaN and infinities.
pub fn number_cell(value: f64) -> String {
    if value.is_finite() {
        format!("{value:.4}")
    } else {
        "not finite".to_string()
    }
}

/// A number for an error message: `{:e}` for very large or small magnitudes, at most 4
/// decimals otherwise.
pub fn shortened_number(value: f64) -> String {
    if value != 0.0 && !(1e-3..1e6).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        let text = format!("{value:.4}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A table of metrics, one column per run; with exactly two runs (constant, sequential) a
/// last column gives the change of the second against the first in % (negative = lower).
pub fn metrics_table(columns: &[Column<'_>]) -> String {
    let compare = columns.len() == 2;
    let mut out = String::new();
    let _ = write!(out, "{:<28} {:<6}", "metric", "unit");
    for column in columns {
        let _ = write!(out, " {:>13}", column.label);
    }
    if compare {
        let _ = write!(out, " {:>10}", "change %");
    }
    out.push('\n');
    for row in rows(columns) {
        let _ = write!(out, "{:<28} {:<6}", row.name, row.unit);
        for value in &row.values {
            let _ = write!(out, " {:>13}", cell(*value));
        }
        if compare {
            let change = match (row.values.first(), row.values.get(1)) {
                (Some(Some(Value::Number(a))), Some(Some(Value::Number(b)))) => {
                    change_percent(*a, *b).map_or("-".to_string(), |c| format!("{c:+.1}"))
                }
                _ => "-".to_string(),
            };
            let _ = write!(out, " {change:>10}");
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(peak_accel: f64, settling: Option<f64>) -> Metrics {
        Metrics {
            peak_heave_m: 0.05,
            peak_pitch_rad: 0.02,
            peak_heave_accel_m_s2: peak_accel,
            rms_heave_accel_m_s2: f64::NAN,
            wk_rms_heave_accel_m_s2: 1.0,
            heave_settling_time_s: settling,
            pitch_settling_time_s: None,
            struts: vec![StrutMetrics {
                name: "front",
                peak_damper_force_n: f64::NEG_INFINITY,
                peak_relative_velocity_m_s: 1.0,
            }],
        }
    }

    #[test]
    fn the_table_never_prints_nan_or_inf() {
        let (a, b) = (metrics(f64::INFINITY, Some(1.5)), metrics(80.0, None));
        let table = metrics_table(&[
            Column {
                label: "constant",
                metrics: &a,
                input_reached: true,
            },
            Column {
                label: "sequential",
                metrics: &b,
                input_reached: true,
            },
        ]);
        let lower = table.to_lowercase();
        assert!(!lower.contains("nan") && !lower.contains("inf"), "{table}");
        let row = |name: &str| table.lines().find(|l| l.starts_with(name)).unwrap();
        assert!(row("peak C.G. accel").contains("not finite"), "{table}");
        assert!(row("RMS C.G. accel").contains("not finite"), "{table}");
        assert!(row("peak front damper force").contains("not finite"));
        assert!(row("heave settling").contains("1.5000"));
        assert!(row("heave settling").contains("not settled"));
    }

    #[test]
    fn a_run_that_did_not_reach_the_input_has_no_settling_cell() {
        let m = metrics(1.0, None);
        let table = metrics_table(&[Column {
            label: "constant",
            metrics: &m,
            input_reached: false,
        }]);
        let row = table
            .lines()
            .find(|l| l.starts_with("pitch settling"))
            .unwrap();
        assert!(row.contains("not reached"), "{table}");
    }
}
