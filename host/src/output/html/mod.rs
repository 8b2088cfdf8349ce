//! One self-contained HTML page of a run directory, for sharing bench results: a verdict
//! banner, how the run was made (command, date, build, machine, coupling, the parameters of
//! params.toml), the metrics labelled with their units and the change between the dampers,
//! `tune`'s recommendation, the closed loop's timing, the plots embedded, the bus traffic by
//! frame name, and links to the data files. Everything taken from the run directory goes
//! through [`escape_html`].

mod metrics;
mod run_info;
mod traffic;
mod tune;
mod verdict;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine;

use super::output_dir::{Manifest, MANIFEST_FILE, REPORT_FILE};
use super::run_check::Findings;
use super::run_record::PARAMS_FILE;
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

/// `params.toml` as the page reads it: the directory's own file, not a link.
const PARAMS_INPUT: InputKind = InputKind {
    what: "a run's params.toml",
    max_bytes: 1 << 20,
    links: Links::Refuse,
};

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

/// The page's style: readable on a laptop and in print, nothing wider than the page (long
/// command lines and file names wrap; wide tables scroll inside their own box).
const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;\
     color:#222}h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:2px}\
     table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 8px;\
     text-align:right;vertical-align:top}th{background:#eee}td.l,th.l{text-align:left}\
     .scroll{overflow-x:auto;max-width:100%}code,td{overflow-wrap:anywhere}\
     pre{white-space:pre-wrap;overflow-wrap:anywhere;background:#f6f6f6;padding:6px}\
     img{max-width:100%;height:auto}figure{margin:1em 0}figcaption{color:#555}\
     .verdict{font-size:1.3em;font-weight:bold;padding:10px 14px;border-radius:4px;margin:1em 0}\
     .complete{background:#d7f5d7;border:2px solid #2a8a2a}\
     .degraded{background:#fff1c2;border:2px solid #c79100}\
     .stopped{background:#ffe0c2;border:2px solid #c25e00}\
     .failed{background:#fdd;border:2px solid #b00}.warning{background:#fdd;padding:4px}";

/// The page's own script: the start time also in the reader's time zone, and a mark that it
/// ran to its end (a test looks for it).
const SCRIPT: &str =
    "<script>(function(){for(const e of document.querySelectorAll('[data-unix-s]'))\
     {const d=new Date(Number(e.dataset.unixS)*1000);\
     e.textContent=' (your time: '+d.toLocaleString()+')';}\
     document.body.dataset.scriptRan='yes';})();</script>";

/// The page of the run in `dir` (its `files`, its `manifest` if it has one, and the
/// `findings` of [`check_run_dir`](super::run_check::check_run_dir) shown as warnings). The
/// data files are linked relative to `report_out`, where the page is written.
pub fn html_page(
    dir: &Path,
    files: &[PathBuf],
    manifest: Option<&Manifest>,
    findings: &Findings,
    report_out: &Path,
) -> Result<String, HtmlError> {
    let metrics = read_metrics(dir, files)?;
    let title = match manifest {
        Some(m) => format!("damper-host {}: {}", m.command, dir.display()),
        None => format!("damper-host run: {}", dir.display()),
    };
    let mut html = format!(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width\"><title>{0}</title>\
         <style>{STYLE}</style></head><body><h1>{0}</h1>",
        escape_html(&title)
    );
    html.push_str(&verdict::banner(manifest, metrics.as_ref()));
    for warning in &findings.warnings {
        let _ = write!(
            html,
            "<p class=\"warning\"><b>Warning:</b> {}</p>",
            escape_html(warning)
        );
    }
    if let Some(manifest) = manifest {
        html.push_str(&run_info::run_section(manifest, metrics.as_ref()));
    }
    if let Some(value) = &metrics {
        if let Some(runs) = value.get("runs").and_then(|r| r.as_array()) {
            html.push_str(&metrics::metrics_section(runs));
            html.push_str(&metrics::timing_section(runs));
        }
        html.push_str(&tune::tune_section(value));
    }
    html.push_str(&plots_section(files)?);
    html.push_str(&traffic::traffic_section(&dir.join("traffic.log"), files)?);
    let params = dir.join(PARAMS_FILE);
    if let Some(file) = read_if_listed(&params, files, PARAMS_INPUT)? {
        let text = file.read_text().map_err(|source| HtmlError::Read {
            path: params.clone(),
            source,
        })?;
        html.push_str(&run_info::config_section(&text));
    }
    html.push_str(&data_files_section(dir, files, report_out));
    if let Some(value) = &metrics {
        let _ = write!(
            html,
            "<details><summary>metrics.json as written</summary><pre>{}</pre></details>",
            escape_html(&serde_json::to_string_pretty(value)?)
        );
    }
    html.push_str(SCRIPT);
    html.push_str("</body></html>\n");
    Ok(html)
}

/// The run's `metrics.json`, if it has one.
fn read_metrics(dir: &Path, files: &[PathBuf]) -> Result<Option<serde_json::Value>, HtmlError> {
    let path = dir.join("metrics.json");
    let Some(file) = read_if_listed(&path, files, METRICS_INPUT)? else {
        return Ok(None);
    };
    let text = file.read_text().map_err(|source| HtmlError::Read {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|source| HtmlError::Metrics { path, source })
}

/// The name of a file of the run.
fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Every PNG of the run, embedded, captioned with its file name.
fn plots_section(files: &[PathBuf]) -> Result<String, HtmlError> {
    let mut html = String::new();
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
        if html.is_empty() {
            html.push_str("<h2>Plots</h2>");
        }
        let _ = write!(
            html,
            "<figure><img alt=\"{0}\" src=\"data:image/png;base64,{encoded}\">\
             <figcaption>{0}</figcaption></figure>",
            escape_html(&file_name(png))
        );
    }
    Ok(html)
}

/// Links to every data file of the run (all but the manifest and the page itself), with sizes.
fn data_files_section(dir: &Path, files: &[PathBuf], report_out: &Path) -> String {
    let beside = report_out.parent().is_some_and(|p| {
        let p = if p.as_os_str().is_empty() {
            Path::new(".")
        } else {
            p
        };
        same_directory(p, dir)
    });
    let mut rows = String::new();
    for path in files {
        let name = file_name(path);
        if name == MANIFEST_FILE || name == REPORT_FILE || path == report_out {
            continue;
        }
        let href = if beside {
            percent_encoded(&name)
        } else {
            let absolute = std::fs::canonicalize(path).unwrap_or_else(|_| path.clone());
            format!("file://{}", percent_encoded(&absolute.to_string_lossy()))
        };
        let bytes = std::fs::symlink_metadata(path).map_or(0, |m| m.len());
        let _ = write!(
            rows,
            "<tr><td class=\"l\"><a href=\"{}\">{}</a></td><td>{bytes}</td></tr>",
            escape_html(&href),
            escape_html(&name)
        );
    }
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "<h2>Data files</h2><table><tr><th class=\"l\">file</th><th>bytes</th></tr>{rows}\
         </table>"
    )
}

/// Whether `a` and `b` name the same directory.
fn same_directory(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// `text` with every byte outside the unreserved characters of a URL path (letters, digits,
/// `-._~/`) percent-encoded.
fn percent_encoded(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for byte in text.bytes() {
        if byte.is_ascii_alphanumeric() || b"-._~/".contains(&byte) {
            out.push(char::from(byte));
        } else {
            let _ = write!(out, "%{byte:02X}");
        }
    }
    out
}

/// A number with 4 significant digits, in scientific notation beyond 1e6 or below 1e-3; "not
/// finite" for NaN and infinities.
fn significant(value: f64) -> String {
    if !value.is_finite() {
        return "not finite".to_string();
    }
    if value == 0.0 {
        return "0".to_string();
    }
    let magnitude = value.abs().log10().floor();
    if !(-3.0..6.0).contains(&magnitude) {
        return format!("{value:.3e}");
    }
    let decimals = (3.0 - magnitude).max(0.0) as usize;
    format!("{value:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_four_significant_digits() {
        assert_eq!(significant(80.343_213), "80.34");
        assert_eq!(significant(0.051_587), "0.05159");
        assert_eq!(significant(19_911.5), "19912");
        assert_eq!(significant(6.045e6), "6.045e6");
        assert_eq!(significant(f64::NAN), "not finite");
    }

    #[test]
    fn link_targets_are_percent_encoded() {
        assert_eq!(percent_encoded("a b<\"x>.csv"), "a%20b%3C%22x%3E.csv");
        assert_eq!(
            percent_encoded("/tmp/run/half-round.csv"),
            "/tmp/run/half-round.csv"
        );
    }
}
