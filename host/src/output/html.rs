//! One self-contained HTML page of a run directory: plots embedded, the metrics table, a
//! summary of the candump log, for sharing bench results.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine;

use super::output_dir::Manifest;
use super::run_check::Findings;
use crate::coupling::bus::candump;
use crate::files::input::{open_input, InputFile, InputKind, Links};

/// Why the page could not be made.
#[derive(Debug, thiserror::Error)]
pub enum HtmlError {
    /// metrics.json is not valid JSON.
    #[error("report: {}: {source}", path.display())]
    Metrics {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        source: serde_json::Error,
    },
    /// A file of the run (a plot, metrics.json, traffic.log) could not be read.
    #[error("report: {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// metrics.json could not be printed back.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
}

/// `text` made safe as HTML text and as a quoted attribute value: the five characters that
/// can end or start markup there (`& < > " '`) become character references. The one escape of
/// the page: everything from the run directory goes through it.
pub fn escape_html(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&#39;"),
            c => escaped.push(c),
        }
    }
    escaped
}

/// `metrics.json` as the page reads it: the directory's own file, not a link.
const METRICS_INPUT: InputKind = InputKind {
    what: "a run's metrics.json",
    max_bytes: 256 << 20,
    links: Links::Refuse,
};

/// A plot as the page embeds it: the directory's own PNG, not a link.
const PLOT_INPUT: InputKind = InputKind {
    what: "a run's plot",
    max_bytes: 64 << 20,
    links: Links::Refuse,
};

/// `traffic.log` as the page summarises it, line by line.
pub const TRAFFIC_LOG_INPUT: InputKind = InputKind {
    what: "a run's traffic.log",
    max_bytes: 16 << 30,
    links: Links::Refuse,
};

/// Longest line of a candump log [bytes] (an FD frame's is under 200).
pub const MAX_LOG_LINE_BYTES: usize = 4096;

/// The file `path` of the run as `kind`, if it is one of the directory's regular `files`
/// (anything else there was left out with a warning by the checks).
fn read_if_listed(
    path: &Path,
    files: &[PathBuf],
    kind: InputKind,
) -> Result<Option<InputFile>, HtmlError> {
    if !files.iter().any(|f| f == path) {
        return Ok(None);
    }
    open_input(path, kind)
        .map(Some)
        .map_err(|source| HtmlError::Read {
            path: path.to_path_buf(),
            source,
        })
}

/// The page of the run in `dir` (its `files`, its `manifest` if it has one, and the
/// `findings` of [`check_run_dir`](super::run_check::check_run_dir) shown as warnings).
pub fn html_page(
    dir: &Path,
    files: &[PathBuf],
    manifest: Option<&Manifest>,
    findings: &Findings,
) -> Result<String, HtmlError> {
    let mut html = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>damper-host report</title>\
         <style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}\
         td,th{border:1px solid #999;padding:2px 8px;text-align:right}th{background:#eee}\
         img{max-width:100%}</style></head><body>",
    );
    let _ = write!(
        html,
        "<h1>Run report: {}</h1>",
        escape_html(&dir.display().to_string())
    );

    for warning in &findings.warnings {
        let _ = write!(
            html,
            "<p style=\"background:#fdd;padding:4px\"><b>Warning:</b> {}</p>",
            escape_html(warning)
        );
    }
    if let Some(manifest) = manifest {
        html.push_str(&manifest_section(manifest));
    }
    let metrics_path = dir.join("metrics.json");
    if let Some(file) = read_if_listed(&metrics_path, files, METRICS_INPUT)? {
        let text = file.read_text().map_err(|source| HtmlError::Read {
            path: metrics_path.clone(),
            source,
        })?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|source| HtmlError::Metrics {
                path: metrics_path.clone(),
                source,
            })?;
        html.push_str("<h2>Metrics</h2>");
        if let Some(runs) = value.get("runs").and_then(|r| r.as_array()) {
            html.push_str(&metrics_section(runs));
            html.push_str(&timing_section(runs));
        }
        let _ = write!(
            html,
            "<details><summary>metrics.json</summary><pre>{}</pre></details>",
            escape_html(&serde_json::to_string_pretty(&value)?)
        );
    }
    for png in files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        let bytes = open_input(png, PLOT_INPUT)
            .and_then(InputFile::read_bytes)
            .map_err(|source| HtmlError::Read {
                path: png.clone(),
                source,
            })?;
        let encoded = base64::engine::general_purpose::STANDARD.encode(bytes);
        let name = png
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = write!(
            html,
            "<h2>{}</h2><img alt=\"{0}\" src=\"data:image/png;base64,{encoded}\">",
            escape_html(&name)
        );
    }
    html.push_str(&traffic_section(&dir.join("traffic.log"), files)?);
    let others: Vec<String> = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .filter_map(|p| p.file_name().map(|n| escape_html(&n.to_string_lossy())))
        .collect();
    if !others.is_empty() {
        let _ = write!(html, "<h2>Data files</h2><p>{}</p>", others.join(", "));
    }
    html.push_str("</body></html>\n");
    Ok(html)
}

/// A summary of the candump log at `log`, read line by line: frames per id and the time it
/// spans (nothing if there is no log).
fn traffic_section(log: &Path, files: &[PathBuf]) -> Result<String, HtmlError> {
    let mut html = String::new();
    if let Some(file) = read_if_listed(log, files, TRAFFIC_LOG_INPUT)? {
        let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
        let (mut first, mut last, mut bad) = (f64::INFINITY, f64::NEG_INFINITY, 0u64);
        for line in file.lines(MAX_LOG_LINE_BYTES) {
            let line = line.map_err(|source| HtmlError::Read {
                path: log.to_path_buf(),
                source,
            })?;
            match candump::parse_line(&line.text) {
                Some((t, _, frame)) => {
                    *counts.entry(frame.raw_id()).or_default() += 1;
                    first = first.min(t);
                    last = last.max(t);
                }
                None => bad += 1,
            }
        }
        html.push_str(
            "<h2>Bus traffic (traffic.log)</h2><table><tr><th>id</th><th>frames</th></tr>",
        );
        for (id, n) in &counts {
            let _ = write!(html, "<tr><td>0x{id:03X}</td><td>{n}</td></tr>");
        }
        let _ = write!(
            html,
            "</table><p>{:.3} s of traffic; {bad} unreadable lines.</p>",
            (last - first).max(0.0)
        );
    }
    Ok(html)
}

fn manifest_section(manifest: &Manifest) -> String {
    let state = match (&manifest.stopped_early, manifest.complete) {
        (Some(reason), _) => format!("stopped early: {reason}"),
        (None, true) => "complete".to_string(),
        (None, false) => "incomplete".to_string(),
    };
    let mut html = format!(
        "<h2>Run</h2><p><code>damper-host {}</code>, started at {} s (Unix time): {}</p>\
         <table><tr><th>file</th><th>bytes</th></tr>",
        escape_html(&manifest.arguments.join(" ")),
        manifest.started_unix_s,
        escape_html(&state)
    );
    for file in &manifest.files {
        let bytes = file.bytes.map_or("-".to_string(), |b| b.to_string());
        let _ = write!(
            html,
            "<tr><td style=\"text-align:left\">{}</td><td>{bytes}</td></tr>",
            escape_html(&file.name)
        );
    }
    html.push_str("</table>");
    html
}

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

fn metrics_section(runs: &[serde_json::Value]) -> String {
    let mut keys: Vec<String> = Vec::new();
    for run in runs {
        if let Some(m) = run.get("metrics").and_then(|m| m.as_object()) {
            for (k, v) in m {
                if (v.is_number() || v.is_null()) && !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
        }
    }
    let mut html = String::from("<table><tr><th>metric</th>");
    for run in runs {
        let name = run.get("damper").and_then(|d| d.as_str()).unwrap_or("?");
        let _ = write!(html, "<th>{}</th>", escape_html(name));
    }
    html.push_str("</tr>");
    for key in keys {
        let _ = write!(
            html,
            "<tr><td style=\"text-align:left\">{}</td>",
            escape_html(&key)
        );
        for run in runs {
            let cell = match run.get("metrics").and_then(|m| m.get(&key)) {
                Some(serde_json::Value::Number(n)) => {
                    n.as_f64().map_or("-".to_string(), |v| format!("{v:.4}"))
                }
                Some(serde_json::Value::Null) => null_cell(run, &key).to_string(),
                _ => "-".to_string(),
            };
            let _ = write!(html, "<td>{cell}</td>");
        }
        html.push_str("</tr>");
    }
    html.push_str("</table>");
    html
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
fn timing_section(runs: &[serde_json::Value]) -> String {
    let with_bus: Vec<&serde_json::Value> =
        runs.iter().filter(|r| r.get("bus").is_some()).collect();
    if with_bus.is_empty() {
        return String::new();
    }
    let mut html = String::from("<h2>Timing</h2><table><tr><th>figure</th>");
    for run in &with_bus {
        let name = run.get("damper").and_then(|d| d.as_str()).unwrap_or("?");
        let mode = run["bus"]
            .get("mode")
            .and_then(|m| m.as_str())
            .unwrap_or("?");
        let _ = write!(
            html,
            "<th>{} ({})</th>",
            escape_html(name),
            escape_html(mode)
        );
    }
    html.push_str("</tr>");
    for (label, path) in TIMING_ROWS {
        let _ = write!(html, "<tr><td style=\"text-align:left\">{label}</td>");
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
    html.push_str("</table>");
    html
}
