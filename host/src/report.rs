//! Printed tables and the JSON / CSV files that runs leave behind.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::metrics::Metrics;

/// An output file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    /// File.
    pub path: PathBuf,
    /// Cause.
    pub message: String,
}

impl WriteError {
    /// Wraps any error with the path it concerns.
    pub fn at(path: &Path, err: impl std::fmt::Display) -> Self {
        Self {
            path: path.to_path_buf(),
            message: err.to_string(),
        }
    }
}

/// Writes a value as pretty JSON.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| WriteError::at(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| WriteError::at(path, e))
}

/// Creates a directory and its parents.
pub fn create_dir(path: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(path).map_err(|e| WriteError::at(path, e))
}

struct Row {
    name: String,
    unit: &'static str,
    values: Vec<Option<f64>>,
}

fn rows(metrics: &[&Metrics]) -> Vec<Row> {
    let scalar = |name: &str, unit, get: &dyn Fn(&Metrics) -> Option<f64>| Row {
        name: name.to_string(),
        unit,
        values: metrics.iter().map(|m| get(m)).collect(),
    };
    let mut rows = vec![
        scalar("peak heave |x|", "m", &|m| Some(m.peak_heave_m)),
        scalar("peak pitch |theta|", "rad", &|m| Some(m.peak_pitch_rad)),
        scalar("peak C.G. accel |x''|", "m/s^2", &|m| {
            Some(m.peak_heave_accel_m_s2)
        }),
        scalar("RMS C.G. accel", "m/s^2", &|m| Some(m.rms_heave_accel_m_s2)),
        scalar("W_k RMS C.G. accel", "m/s^2", &|m| {
            Some(m.wk_rms_heave_accel_m_s2)
        }),
        scalar("heave settling (2 %)", "s", &|m| m.heave_settling_time_s),
        scalar("pitch settling (2 %)", "s", &|m| m.pitch_settling_time_s),
    ];
    let strut_count = metrics.first().map_or(0, |m| m.struts.len());
    for i in 0..strut_count {
        let name = metrics
            .first()
            .and_then(|m| m.struts.get(i))
            .map_or("?", |s| s.name);
        rows.push(Row {
            name: format!("peak {name} damper force"),
            unit: "N",
            values: metrics
                .iter()
                .map(|m| m.struts.get(i).map(|s| s.peak_damper_force_n))
                .collect(),
        });
        rows.push(Row {
            name: format!("peak {name} |dZ|"),
            unit: "m/s",
            values: metrics
                .iter()
                .map(|m| m.struts.get(i).map(|s| s.peak_relative_velocity_m_s))
                .collect(),
        });
    }
    rows
}

fn cell(value: Option<f64>) -> String {
    match value {
        Some(v) => format!("{v:.4}"),
        None => "not settled".to_string(),
    }
}

/// A table of metrics, one column per run; with exactly two runs (constant, sequential) a
/// last column gives the change of the second against the first in % (negative = lower).
pub fn metrics_table(labels: &[&str], metrics: &[&Metrics]) -> String {
    let compare = metrics.len() == 2;
    let mut out = String::new();
    let _ = write!(out, "{:<28} {:<6}", "metric", "unit");
    for label in labels {
        let _ = write!(out, " {label:>13}");
    }
    if compare {
        let _ = write!(out, " {:>10}", "change %");
    }
    out.push('\n');
    for row in rows(metrics) {
        let _ = write!(out, "{:<28} {:<6}", row.name, row.unit);
        for value in &row.values {
            let _ = write!(out, " {:>13}", cell(*value));
        }
        if compare {
            let change = match (row.values.first(), row.values.get(1)) {
                (Some(Some(a)), Some(Some(b))) if *a != 0.0 => {
                    format!("{:+.1}", (b - a) / a * 100.0)
                }
                _ => "-".to_string(),
            };
            let _ = write!(out, " {change:>10}");
        }
        out.push('\n');
    }
    out
}
