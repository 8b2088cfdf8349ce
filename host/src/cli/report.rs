//! `damper-host report DIR`: one self-contained HTML page of a run directory (plots embedded,
//! the metrics table, a summary of the candump log), for sharing bench results.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use base64::Engine;
use damper_host::coupling::bus::candump;
use damper_host::output::output_dir::{read_manifest, Manifest, MANIFEST_FILE, REPORT_FILE};

use super::CommandError;

/// Arguments of `report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A directory written by simulate, run, transmissibility, tune or dyno. Refused (exit 1)
    /// if it is empty, has no readable manifest.json, holds a run that failed or did not
    /// finish, or a file that is unreadable, cut short or not the size the manifest says; a
    /// run stopped early is reported with a warning.
    dir: PathBuf,
    /// Output file (default DIR/report.html).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// What the checks of a run directory found.
#[derive(Debug, Default)]
struct Findings {
    /// Problems that make the directory unfit for a report, one line each.
    problems: Vec<String>,
    /// Things the report shows but that do not stop it (a run stopped early, a stray file).
    warnings: Vec<String>,
}

/// Checks `dir` against its manifest: the run finished, every file it lists is there with
/// its size, no file is unreadable or cut short. The manifest, if it could be read.
fn check_run_dir(dir: &Path, files: &[PathBuf], report_out: &Path) -> (Option<Manifest>, Findings) {
    let mut findings = Findings::default();
    let name_of = |path: &Path| {
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let names: Vec<String> = files.iter().map(|p| name_of(p)).collect();
    let is_report = |name: &str| name == REPORT_FILE || dir.join(name) == report_out;
    if names.iter().all(|n| is_report(n)) {
        findings
            .problems
            .push("empty: no run wrote into it".to_string());
        return (None, findings);
    }
    let manifest = match read_manifest(&dir.join(MANIFEST_FILE)) {
        Ok(manifest) => Some(manifest),
        Err(reason) => {
            findings.problems.push(format!(
                "no readable {MANIFEST_FILE} ({reason}): not a run directory, or written by an \
                 older damper-host"
            ));
            None
        }
    };
    if let Some(manifest) = &manifest {
        match (&manifest.error, &manifest.stopped_early, manifest.complete) {
            (Some(error), _, _) => findings.problems.push(format!(
                "the {} run failed: {error}; its files are partial",
                manifest.command
            )),
            (None, Some(reason), _) => findings.warnings.push(format!(
                "the {} run stopped early: {reason}; the report shows what it finished",
                manifest.command
            )),
            (None, None, false) => findings.problems.push(format!(
                "the {} run did not finish (no completion marker in {MANIFEST_FILE}: it was \
                 killed, or is still running); its files are partial",
                manifest.command
            )),
            (None, None, true) => {}
        }
        for listed in &manifest.files {
            let path = dir.join(&listed.name);
            match (std::fs::metadata(&path), listed.bytes) {
                (Err(_), _) => findings.problems.push(format!(
                    "{} is listed in {MANIFEST_FILE} but missing",
                    listed.name
                )),
                (Ok(meta), Some(bytes)) if meta.len() != bytes => {
                    findings.problems.push(format!(
                        "{} is {} bytes, {MANIFEST_FILE} says {bytes}: changed or cut short \
                         since the run",
                        listed.name,
                        meta.len()
                    ));
                }
                _ => {}
            }
        }
        for name in &names {
            let listed = manifest.files.iter().any(|f| &f.name == name);
            if !listed && name != MANIFEST_FILE && !is_report(name) {
                findings.warnings.push(format!(
                    "{name} is not listed in {MANIFEST_FILE}: not written by this run"
                ));
            }
        }
    }
    for path in files {
        let name = name_of(path);
        let readable = if name.ends_with(".csv") {
            check_csv(path)
        } else if name.ends_with(".json") || name.ends_with(".log") {
            check_text(path)
        } else {
            Ok(())
        };
        if let Err(problem) = readable {
            findings.problems.push(format!("{name}: {problem}"));
        }
    }
    (manifest, findings)
}

/// A text file must be UTF-8, and a JSON file valid JSON.
fn check_text(path: &Path) -> Result<(), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| format!("not UTF-8 ({e})"))?;
    if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str::<serde_json::Value>(text)
            .map_err(|e| format!("not valid JSON ({e})"))?;
    }
    Ok(())
}

/// A CSV file must be UTF-8, every row as long as the header, and end with a line break (a
/// file cut short mid-row usually does not). Read as a stream: a sample CSV can be large.
fn check_csv(path: &Path) -> Result<(), String> {
    let mut reader = csv::ReaderBuilder::new()
        .from_path(path)
        .map_err(|e| format!("cannot read: {e}"))?;
    let header_len = reader
        .headers()
        .map_err(|e| format!("unreadable header: {e}"))?
        .len();
    if header_len == 0 {
        return Err("empty: no header".to_string());
    }
    for record in reader.records() {
        match record {
            Ok(_) => {}
            Err(e) => {
                return Err(match e.kind() {
                    csv::ErrorKind::UnequalLengths { pos, len, .. } => format!(
                        "line {} has {len} fields, the header {header_len}: cut short or \
                         corrupt",
                        pos.as_ref().map_or(0, csv::Position::line)
                    ),
                    _ => format!("unreadable: {e}"),
                })
            }
        }
    }
    let mut file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut last = [0u8; 1];
    file.seek(SeekFrom::End(-1))
        .and_then(|_| file.read_exact(&mut last))
        .map_err(|e| format!("cannot read: {e}"))?;
    if last[0] != b'\n' {
        return Err("its last row has no line break: cut short".to_string());
    }
    Ok(())
}

/// Writes the page.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let dir = &args.dir;
    let entries = std::fs::read_dir(dir)
        .map_err(|e| format!("report: cannot read {}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let report_out = args.out.clone().unwrap_or_else(|| dir.join(REPORT_FILE));
    let (manifest, findings) = check_run_dir(dir, &files, &report_out);
    {
        let mut err = std::io::stderr().lock();
        for warning in &findings.warnings {
            writeln!(err, "warning: {}: {warning}", dir.display())?;
        }
        for problem in &findings.problems {
            writeln!(err, "report: {}: {problem}", dir.display())?;
        }
    }
    if !findings.problems.is_empty() {
        return Err(format!(
            "report: {} is not a complete, readable run ({} problem{} above); no report written",
            dir.display(),
            findings.problems.len(),
            if findings.problems.len() == 1 {
                ""
            } else {
                "s"
            }
        )
        .into());
    }
    let mut html = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>damper-host report</title>\
         <style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}\
         td,th{border:1px solid #999;padding:2px 8px;text-align:right}th{background:#eee}\
         img{max-width:100%}</style></head><body>",
    );
    let _ = write!(
        html,
        "<h1>Run report: {}</h1>",
        escape(&dir.display().to_string())
    );

    for warning in &findings.warnings {
        let _ = write!(
            html,
            "<p style=\"background:#fdd;padding:4px\"><b>Warning:</b> {}</p>",
            escape(warning)
        );
    }
    if let Some(manifest) = &manifest {
        html.push_str(&manifest_section(manifest));
    }
    let metrics_path = dir.join("metrics.json");
    if let Ok(text) = std::fs::read_to_string(&metrics_path) {
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| format!("report: {}: {e}", metrics_path.display()))?;
        html.push_str("<h2>Metrics</h2>");
        if let Some(runs) = value.get("runs").and_then(|r| r.as_array()) {
            html.push_str(&metrics_table(runs));
            html.push_str(&timing_table(runs));
        }
        let _ = write!(
            html,
            "<details><summary>metrics.json</summary><pre>{}</pre></details>",
            escape(&serde_json::to_string_pretty(&value)?)
        );
    }
    for png in files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        let bytes = std::fs::read(png).map_err(|e| format!("report: {}: {e}", png.display()))?;
        let encoded = base64::engine::general_purpose::STANDARD.encode(bytes);
        let name = png
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = write!(
            html,
            "<h2>{}</h2><img alt=\"{0}\" src=\"data:image/png;base64,{encoded}\">",
            escape(&name)
        );
    }
    let log = dir.join("traffic.log");
    if let Ok(text) = std::fs::read_to_string(&log) {
        let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
        let (mut first, mut last, mut bad) = (f64::INFINITY, f64::NEG_INFINITY, 0u64);
        for line in text.lines() {
            match candump::parse_line(line) {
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
    let others: Vec<String> = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .filter_map(|p| p.file_name().map(|n| escape(&n.to_string_lossy())))
        .collect();
    if !others.is_empty() {
        let _ = write!(html, "<h2>Data files</h2><p>{}</p>", others.join(", "));
    }
    html.push_str("</body></html>\n");
    let out = report_out;
    std::fs::write(&out, html)
        .map_err(|e| format!("report: cannot write {}: {e}", out.display()))?;
    writeln!(std::io::stdout().lock(), "wrote {}", out.display())?;
    Ok(())
}

/// The run's command line, start and files, from its manifest.
fn manifest_section(manifest: &Manifest) -> String {
    let state = match (&manifest.stopped_early, manifest.complete) {
        (Some(reason), _) => format!("stopped early: {reason}"),
        (None, true) => "complete".to_string(),
        (None, false) => "incomplete".to_string(),
    };
    let mut html = format!(
        "<h2>Run</h2><p><code>damper-host {}</code>, started at {} s (Unix time): {}</p>\
         <table><tr><th>file</th><th>bytes</th></tr>",
        escape(&manifest.arguments.join(" ")),
        manifest.started_unix_s,
        escape(&state)
    );
    for file in &manifest.files {
        let bytes = file.bytes.map_or("-".to_string(), |b| b.to_string());
        let _ = write!(
            html,
            "<tr><td style=\"text-align:left\">{}</td><td>{bytes}</td></tr>",
            escape(&file.name)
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

fn metrics_table(runs: &[serde_json::Value]) -> String {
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
        let _ = write!(html, "<th>{}</th>", escape(name));
    }
    html.push_str("</tr>");
    for key in keys {
        let _ = write!(
            html,
            "<tr><td style=\"text-align:left\">{}</td>",
            escape(&key)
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
fn timing_table(runs: &[serde_json::Value]) -> String {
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
        let _ = write!(html, "<th>{} ({})</th>", escape(name), escape(mode));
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
