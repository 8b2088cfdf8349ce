//! The metrics of a half-car run's dampers, labelled with their units, each strut's peaks, and
//! the change between two dampers in %; and the closed loop's timing figures.

use std::fmt::Write as _;

use super::{escape_html, significant};
use crate::output::tables::{change_percent, SCALAR_METRICS, STRUT_METRICS};

/// What stands in a metrics cell for a `null` value of `key` in `run`.
fn null_cell(run: &serde_json::Value, key: &str) -> &'static str {
    let listed_not_finite = run
        .get("not_finite")
        .and_then(|k| k.as_array())
        .is_some_and(|keys| keys.iter().any(|k| k.as_str() == Some(key)));
    if listed_not_finite {
        "not finite"
    } else if key.ends_with("settling_time_s") {
        if run.get("input_not_reached").is_some() {
            "not reached"
        } else {
            "not settled"
        }
    } else {
        "-"
    }
}

/// One row of the table: its label, unit, and each run's value (JSON) with the run.
struct MetricRow<'a> {
    label: String,
    unit: &'static str,
    cells: Vec<(&'a serde_json::Value, Option<&'a serde_json::Value>, String)>,
}

/// The rows: the scalar metrics, then each strut's peaks (struts named by the first run).
fn rows(runs: &[serde_json::Value]) -> Vec<MetricRow<'_>> {
    let mut rows = Vec::new();
    for (key, label, unit) in SCALAR_METRICS {
        rows.push(MetricRow {
            label: label.to_string(),
            unit,
            cells: runs
                .iter()
                .map(|run| (run, run["metrics"].get(key), key.to_string()))
                .collect(),
        });
    }
    let struts = runs
        .first()
        .and_then(|r| r["metrics"]["struts"].as_array())
        .map_or(0, Vec::len);
    for i in 0..struts {
        let name = runs[0]["metrics"]["struts"][i]["name"]
            .as_str()
            .unwrap_or("?");
        for (key, label, unit) in STRUT_METRICS {
            rows.push(MetricRow {
                label: format!("peak {name} {label}"),
                unit,
                cells: runs
                    .iter()
                    .map(|run| (run, run["metrics"]["struts"][i].get(key), key.to_string()))
                    .collect(),
            });
        }
    }
    rows
}

/// The metrics table of `runs` (metrics.json's `runs`): one column per damper, and with two
/// dampers the change of the second against the first.
pub fn metrics_section(runs: &[serde_json::Value]) -> String {
    let compare = runs.len() == 2;
    let mut html = String::from(
        "<h2>Metrics</h2><div class=\"scroll\"><table id=\"metrics\"><tr><th class=\"l\">metric\
         </th><th class=\"l\">unit</th>",
    );
    for run in runs {
        let name = run["damper"].as_str().unwrap_or("?");
        let _ = write!(html, "<th>{}</th>", escape_html(name));
    }
    if compare {
        let second = runs[1]["damper"].as_str().unwrap_or("?");
        let first = runs[0]["damper"].as_str().unwrap_or("?");
        let _ = write!(
            html,
            "<th>change, {} against {} [%]</th>",
            escape_html(second),
            escape_html(first)
        );
    }
    html.push_str("</tr>");
    for row in rows(runs) {
        let _ = write!(
            html,
            "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td>",
            escape_html(&row.label),
            escape_html(row.unit)
        );
        let mut numbers = Vec::new();
        for (run, value, key) in &row.cells {
            let cell = match value {
                Some(serde_json::Value::Number(n)) => {
                    numbers.push(n.as_f64());
                    n.as_f64().map_or("-".to_string(), significant)
                }
                Some(serde_json::Value::Null) => {
                    numbers.push(None);
                    null_cell(run, key).to_string()
                }
                _ => {
                    numbers.push(None);
                    "-".to_string()
                }
            };
            let _ = write!(html, "<td>{cell}</td>");
        }
        if compare {
            html.push_str(&change_cell(&numbers));
        }
        html.push_str("</tr>");
    }
    html.push_str("</table></div>");
    html
}

/// The change of the second value against the first [%], signed.
fn change_cell(numbers: &[Option<f64>]) -> String {
    match (numbers.first(), numbers.get(1)) {
        (Some(Some(a)), Some(Some(b))) => match change_percent(*a, *b) {
            Some(c) => format!("<td>{c:+.1}</td>"),
            None => "<td>-</td>".to_string(),
        },
        _ => "<td>-</td>".to_string(),
    }
}

/// Rows of the timing table: label and the path of the figure under a run's `bus`.
const TIMING_ROWS: [(&str, &[&str]); 13] = [
    ("exchanges", &["exchanges"]),
    ("late Force frames (held)", &["late_held"]),
    ("deadline misses", &["deadline_misses"]),
    ("stale discarded", &["stale_discarded"]),
    ("late threshold [us]", &["late_threshold_us"]),
    ("latency p50 [us]", &["latency_histogram", "p50_us"]),
    ("latency p99 [us]", &["latency_histogram", "p99_us"]),
    ("latency p99.9 [us]", &["latency_histogram", "p99_9_us"]),
    ("latency max [us]", &["latency_histogram", "max_us"]),
    (
        "latency over the histogram cap",
        &["latency_histogram", "overflow"],
    ),
    (
        "wake-up lateness p50 [us]",
        &["wakeup_lateness_histogram", "p50_us"],
    ),
    (
        "wake-up lateness p99 [us]",
        &["wakeup_lateness_histogram", "p99_us"],
    ),
    (
        "wake-up lateness max [us]",
        &["wakeup_lateness_histogram", "max_us"],
    ),
];

/// The closed-loop timing of each run (runs without bus figures: nothing).
pub fn timing_section(runs: &[serde_json::Value]) -> String {
    let with_bus: Vec<&serde_json::Value> =
        runs.iter().filter(|r| r.get("bus").is_some()).collect();
    if with_bus.is_empty() {
        return String::new();
    }
    let mut html =
        String::from("<h2>Timing</h2><div class=\"scroll\"><table><tr><th class=\"l\">figure</th>");
    for run in &with_bus {
        let name = run["damper"].as_str().unwrap_or("?");
        let mode = run["bus"]["mode"].as_str().unwrap_or("?");
        let _ = write!(
            html,
            "<th>{} ({})</th>",
            escape_html(name),
            escape_html(mode)
        );
    }
    html.push_str("</tr>");
    for (label, path) in TIMING_ROWS {
        let _ = write!(html, "<tr><td class=\"l\">{label}</td>");
        for run in &with_bus {
            let value = path.iter().fold(&run["bus"], |v, key| &v[*key]);
            let cell = match value {
                serde_json::Value::Number(n) => n.to_string(),
                _ => "-".to_string(),
            };
            let _ = write!(html, "<td>{cell}</td>");
        }
        html.push_str("</tr>");
    }
    html.push_str("</table></div>");
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_are_labelled_with_units_and_the_change() {
        let runs = serde_json::json!([
            {"damper": "constant", "metrics": {"peak_heave_accel_m_s2": 80.0,
                "heave_settling_time_s": null,
                "struts": [{"name": "front", "peak_damper_force_n": 2000.0}]}},
            {"damper": "sequential", "metrics": {"peak_heave_accel_m_s2": 32.0,
                "heave_settling_time_s": 1.5,
                "struts": [{"name": "front", "peak_damper_force_n": 1000.0}]}},
        ]);
        let html = metrics_section(runs.as_array().unwrap());
        assert!(html.contains("peak C.G. accel |x&#39;&#39;|</td><td class=\"l\">m/s^2"));
        assert!(html.contains("<td>80.00</td><td>32.00</td><td>-60.0</td>"));
        assert!(html.contains("peak front damper force</td><td class=\"l\">N"));
        assert!(html.contains("not settled"), "{html}");
        assert!(!html.contains("peak_heave_accel_m_s2"), "{html}");
    }
}
