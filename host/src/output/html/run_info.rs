//! How the run was made: its command line, a readable start date, the build, the machine, the
//! coupling and the case (from the manifest and metrics.json), and the configuration of its
//! params.toml, one table per section.

use std::fmt::Write as _;

use super::{escape_html, significant};
use crate::output::output_dir::Manifest;

/// A table row of a label and its (already escaped) value.
fn row(html: &mut String, label: &str, value_html: &str) {
    let _ = write!(
        html,
        "<tr><th class=\"l\">{}</th><td class=\"l\">{value_html}</td></tr>",
        escape_html(label)
    );
}

/// The "Run" section of `manifest`, with the case from `metrics` where it names one.
pub fn run_section(manifest: &Manifest, metrics: Option<&serde_json::Value>) -> String {
    let mut html = String::from("<h2>Run</h2><table>");
    row(
        &mut html,
        "command",
        &format!(
            "<code>damper-host {}</code>",
            escape_html(&manifest.arguments.join(" "))
        ),
    );
    row(
        &mut html,
        "started",
        &format!(
            "{}<span data-unix-s=\"{}\"></span>",
            escape_html(&utc_date(manifest.started_unix_s)),
            manifest.started_unix_s
        ),
    );
    if let Some(case) = metrics.and_then(case_of) {
        row(&mut html, "case", &escape_html(&case));
    }
    if let Some(link) = metrics.and_then(|m| m["damper_link"].as_str()) {
        row(&mut html, "dampers", &escape_html(link));
    }
    if let Some(coupling) = &manifest.coupling {
        row(
            &mut html,
            "coupling",
            &escape_html(&describe_object(coupling)),
        );
    }
    match &manifest.tool {
        Some(tool) => row(
            &mut html,
            "built by",
            &format!(
                "{} {}, commit <code>{}</code>",
                escape_html(&tool.name),
                escape_html(&tool.version),
                escape_html(&tool.commit)
            ),
        ),
        None => row(&mut html, "built by", "not recorded (an older damper-host)"),
    }
    match &manifest.machine {
        Some(machine) => row(&mut html, "machine", &escape_html(&machine.describe())),
        None => row(&mut html, "machine", "not recorded (an older damper-host)"),
    }
    html.push_str("</table>");
    html
}

/// The case a metrics.json of `simulate` or `run` names: scenario, duration and relief setting.
fn case_of(metrics: &serde_json::Value) -> Option<String> {
    let scenario = metrics["scenario"].as_str()?;
    let mut case = format!("{scenario} input");
    if let Some(duration) = metrics["duration_s"].as_f64() {
        let _ = write!(case, ", {} s", significant(duration));
    }
    if let Some(tf) = metrics["tuning_factor"].as_f64() {
        let _ = write!(case, ", tuning factor tf = {}", significant(tf));
    }
    if let Some([front, rear]) = metrics["relief_pressure_pa"]
        .as_array()
        .and_then(|p| <[serde_json::Value; 2]>::try_from(p.clone()).ok())
    {
        if let (Some(f), Some(r)) = (front.as_f64(), rear.as_f64()) {
            let _ = write!(
                case,
                ", relief pressure (P12)_0 front {} Pa, rear {} Pa",
                significant(f),
                significant(r)
            );
        }
    }
    Some(case)
}

/// A JSON object in a line: its `kind` first, then `key value` pairs.
fn describe_object(value: &serde_json::Value) -> String {
    let Some(object) = value.as_object() else {
        return value.to_string();
    };
    let mut parts = Vec::new();
    if let Some(kind) = object.get("kind").and_then(|k| k.as_str()) {
        parts.push(kind.to_string());
    }
    for (key, v) in object.iter().filter(|(k, _)| *k != "kind") {
        let text = match v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Number(n) if n.is_u64() => n.to_string(),
            serde_json::Value::Number(n) => n.as_f64().map_or(n.to_string(), significant),
            other => other.to_string(),
        };
        let label = match key.strip_suffix("_s") {
            Some(stem) => format!("{} [s]", stem.replace('_', " ")),
            None => key.replace('_', " "),
        };
        parts.push(format!("{label} {text}"));
    }
    parts.join(", ")
}

/// Unix seconds as a UTC date and time, "2026-12-22 02:09:44 UTC".
pub fn utc_date(unix_s: u64) -> String {
    let days = unix_s / 86_400;
    let seconds = unix_s % 86_400;
    let (year, month, day) = civil_from_days(days);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        seconds / 3600,
        seconds % 3600 / 60,
        seconds % 60
    )
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's
/// `civil_from_days`, for non-negative counts).
fn civil_from_days(days: u64) -> (u64, u64, u64) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    (year, month, day)
}

/// The "Configuration" section: every key of params.toml, one table per section, and its
/// derived constants; the text as it is if it does not parse.
pub fn config_section(params_toml: &str) -> String {
    let mut html = String::from("<h2>Configuration (params.toml)</h2>");
    let table: toml::Table = match toml::from_str(params_toml) {
        Ok(table) => table,
        Err(_) => {
            let _ = write!(html, "<pre>{}</pre>", escape_html(params_toml));
            return html;
        }
    };
    for (section, value) in &table {
        let _ = write!(html, "<h3>[{}]</h3><table>", escape_html(section));
        match value.as_table() {
            Some(keys) => {
                for (key, v) in keys {
                    row(&mut html, key, &escape_html(&v.to_string()));
                }
            }
            None => row(&mut html, section, &escape_html(&value.to_string())),
        }
        html.push_str("</table>");
    }
    let notes: Vec<&str> = params_toml
        .lines()
        .filter_map(|l| l.strip_prefix("# "))
        .collect();
    if !notes.is_empty() {
        let _ = write!(html, "<pre>{}</pre>", escape_html(&notes.join("\n")));
    }
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_read_in_utc() {
        assert_eq!(utc_date(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc_date(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(utc_date(1_797_905_384), "2026-12-22 02:09:44 UTC");
    }

    #[test]
    fn a_coupling_reads_as_words_with_units() {
        let coupling = serde_json::json!({"kind": "sampled", "exchange_period_s": 0.001,
            "substeps_per_exchange": 10});
        assert_eq!(
            describe_object(&coupling),
            "sampled, exchange period [s] 0.001000, substeps per exchange 10"
        );
    }

    #[test]
    fn every_key_of_the_configuration_is_shown_escaped() {
        let html = config_section("[relief]\ntuning_factor = 1.5\n\n[a]\nk = \"<b>\"\n# x = 1\n");
        assert!(
            html.contains("tuning_factor") && html.contains("1.5"),
            "{html}"
        );
        assert!(
            html.contains("&lt;b&gt;") && !html.contains("<b>"),
            "{html}"
        );
        assert!(html.contains("x = 1"), "{html}");
    }
}
