//! Whether a run directory is fit for a report: it finished, and every file its manifest lists
//! is there, readable, whole and of the size the manifest says.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::files::input::{open_input, read_input_text, InputKind, Links};
use crate::output::html::{MAX_LOG_LINE_BYTES, TRAFFIC_LOG_INPUT};
use crate::output::output_dir::{read_manifest, Manifest, MANIFEST_FILE, REPORT_FILE};

/// What the checks of a run directory found.
#[derive(Debug, Default)]
pub struct Findings {
    /// Problems that make the directory unfit for a report, one line each.
    pub problems: Vec<String>,
    /// Things the report shows but that do not stop it (a run stopped early, a stray file).
    pub warnings: Vec<String>,
}

/// Checks `dir` against its manifest: the run finished, every file it lists is there with
/// its size, no file is unreadable or cut short. The manifest, if it could be read.
pub fn check_run_dir(
    dir: &Path,
    files: &[PathBuf],
    report_out: &Path,
) -> (Option<Manifest>, Findings) {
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
        check_against_manifest(dir, manifest, &names, &is_report, &mut findings);
    }
    for (name, kind) in other_entries(dir) {
        if is_report(&name) {
            continue; // not read; writing the page refuses it if it is a link
        }
        findings.warnings.push(format!(
            "{name} is {kind}, not a regular file: left out of the report"
        ));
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

/// The run's end as its manifest records it, and each file against the manifest's list.
fn check_against_manifest(
    dir: &Path,
    manifest: &Manifest,
    names: &[String],
    is_report: &dyn Fn(&str) -> bool,
    findings: &mut Findings,
) {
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
        match (std::fs::symlink_metadata(&path), listed.bytes) {
            (Err(_), _) => findings.problems.push(format!(
                "{} is listed in {MANIFEST_FILE} but missing",
                listed.name
            )),
            (Ok(meta), _) if !meta.is_file() => findings.problems.push(format!(
                "{} is listed in {MANIFEST_FILE} but is {}, not a file the run wrote",
                listed.name,
                entry_kind(&meta.file_type())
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
    for name in names {
        let listed = manifest.files.iter().any(|f| &f.name == name);
        if !listed && name != MANIFEST_FILE && !is_report(name) {
            findings.warnings.push(format!(
                "{name} is not listed in {MANIFEST_FILE}: not written by this run"
            ));
        }
    }
}

/// A JSON file of a run, as the checks read it.
const JSON_INPUT: InputKind = InputKind {
    what: "a run's JSON file",
    max_bytes: 256 << 20,
    links: Links::Refuse,
};

/// A CSV file of a run, as the checks (and the MDF4 export) stream it.
pub const CSV_INPUT: InputKind = InputKind {
    what: "a run's CSV file",
    max_bytes: 64 << 30,
    links: Links::Refuse,
};

/// A text file must be UTF-8 (a log is read line by line), and a JSON file valid JSON.
fn check_text(path: &Path) -> Result<(), String> {
    let cannot = |e: std::io::Error| format!("cannot read: {e}");
    if path.extension().is_some_and(|e| e == "json") {
        let text = read_input_text(path, JSON_INPUT).map_err(cannot)?;
        serde_json::from_str::<serde_json::Value>(&text)
            .map_err(|e| format!("not valid JSON ({e})"))?;
        return Ok(());
    }
    for line in open_input(path, TRAFFIC_LOG_INPUT)
        .map_err(cannot)?
        .lines(MAX_LOG_LINE_BYTES)
    {
        line.map_err(cannot)?;
    }
    Ok(())
}

/// A CSV file must be UTF-8, every row as long as the header, and end with a line break (a
/// file cut short mid-row usually does not). Read as a stream: a sample CSV can be large.
fn check_csv(path: &Path) -> Result<(), String> {
    let open = || open_input(path, CSV_INPUT).map_err(|e| format!("cannot read: {e}"));
    let mut reader = csv::ReaderBuilder::new().from_reader(open()?.into_file());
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
    let mut file = open()?.into_file();
    let mut last = [0u8; 1];
    file.seek(SeekFrom::End(-1))
        .and_then(|_| file.read_exact(&mut last))
        .map_err(|e| format!("cannot read: {e}"))?;
    if last[0] != b'\n' {
        return Err("its last row has no line break: cut short".to_string());
    }
    Ok(())
}

/// The regular files directly in `dir`, sorted (a symbolic link is not one, wherever it
/// points).
pub fn files_in(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| e.path())
        .collect();
    files.sort();
    Ok(files)
}

/// The entries of `dir` that are not regular files (links, FIFOs, devices, sockets; not
/// directories), with what each is, sorted.
fn other_entries(dir: &Path) -> Vec<(String, &'static str)> {
    let mut others: Vec<(String, &'static str)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .filter_map(|e| {
            let kind = e.file_type().ok()?;
            (!kind.is_file() && !kind.is_dir()).then(|| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    entry_kind(&kind),
                )
            })
        })
        .collect();
    others.sort();
    others
}

/// What a directory entry that is not a regular file is, for a message.
fn entry_kind(kind: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if kind.is_symlink() {
        "a symbolic link"
    } else if kind.is_dir() {
        "a directory"
    } else if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_char_device() || kind.is_block_device() {
        "a device"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "a regular file"
    }
}
