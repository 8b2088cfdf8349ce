//! A shard's result file (`runs.jsonl` in its directory): created with its header, appended
//! to one line per finished run, read back whole, or resumed after an interruption.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::record::{RunRecord, ShardHeader};
use super::CampaignError;
use crate::files::input::{open_input, InputKind, Links};
use crate::files::output::{open_to_append, write_whole};

/// Name of the result file in a shard's directory.
pub const RESULTS_FILE: &str = "runs.jsonl";

/// A result file read back: its header and its runs in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultFile {
    /// The file.
    pub path: PathBuf,
    /// Its first line.
    pub header: ShardHeader,
    /// One per line after the header.
    pub records: Vec<RunRecord>,
}

/// Longest line of a result file [bytes]; a record is well under 2 KiB.
pub const MAX_LINE_BYTES: usize = 64 << 10;

/// A result file of a campaign of `runs_total` runs, as [`open_input`] opens it: at most one
/// line per run and the header, each up to [`MAX_LINE_BYTES`].
fn result_input(runs_total: usize, links: Links) -> InputKind {
    InputKind {
        what: "a shard's result file",
        max_bytes: (runs_total as u64 + 1).saturating_mul(MAX_LINE_BYTES as u64),
        links,
    }
}

/// Prefix of a shard's directory in a campaign's base directory (`shard-K`, as the script of
/// `--emit-slurm` lays them out).
pub const SHARD_DIR_PREFIX: &str = "shard-";

/// The result files `paths` name, in order: a file is itself; a directory holding a
/// [`RESULTS_FILE`] is that file; a directory without one is a campaign's base directory and
/// stands for the result file of each of its `shard-K` subdirectories, in the order of K.
pub fn result_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, CampaignError> {
    let mut files = Vec::with_capacity(paths.len());
    for path in paths {
        let own = path.join(RESULTS_FILE);
        if path.is_file() {
            files.push(path.clone());
        } else if std::fs::symlink_metadata(&own).is_ok() || !path.is_dir() {
            files.push(own);
        } else {
            files.extend(
                shard_directories(path)?
                    .into_iter()
                    .map(|d| d.join(RESULTS_FILE)),
            );
        }
    }
    Ok(files)
}

/// The `shard-K` subdirectories of the base directory `base`, in the order of K; an error if
/// there is none.
fn shard_directories(base: &Path) -> Result<Vec<PathBuf>, CampaignError> {
    let mut shards: Vec<(usize, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(base).map_err(io(base))? {
        let entry = entry.map_err(io(base))?;
        let name = entry.file_name();
        let index = name
            .to_str()
            .and_then(|n| n.strip_prefix(SHARD_DIR_PREFIX))
            .and_then(|k| k.parse::<usize>().ok());
        if let (Some(k), true) = (index, entry.path().is_dir()) {
            shards.push((k, entry.path()));
        }
    }
    if shards.is_empty() {
        return Err(CampaignError::BadRecord {
            path: base.to_path_buf(),
            line: 0,
            reason: format!(
                "no {RESULTS_FILE} and no {SHARD_DIR_PREFIX}K directories: not a shard's or a \
                 campaign's directory"
            ),
        });
    }
    shards.sort();
    Ok(shards.into_iter().map(|(_, dir)| dir).collect())
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> CampaignError + '_ {
    move |source| CampaignError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The lines of a result file: the complete ones, how many bytes they span, and whether a
/// partial last line follows them.
struct Lines {
    complete: Vec<String>,
    complete_bytes: u64,
    partial: bool,
}

fn read_lines(path: &Path, kind: InputKind) -> Result<Lines, CampaignError> {
    let mut lines = Lines {
        complete: Vec::new(),
        complete_bytes: 0,
        partial: false,
    };
    for line in open_input(path, kind)
        .map_err(io(path))?
        .lines(MAX_LINE_BYTES)
    {
        let line = line.map_err(io(path))?;
        if !line.complete {
            lines.partial = true;
            break;
        }
        lines.complete_bytes += line.text.len() as u64 + 1;
        lines.complete.push(line.text);
    }
    Ok(lines)
}

/// Reads a complete result file of a campaign of `runs_total` runs (a link to one is
/// followed); a last line without its line break (a shard killed while writing) is refused.
pub fn read_results(path: &Path, runs_total: usize) -> Result<ResultFile, CampaignError> {
    let lines = read_lines(path, result_input(runs_total, Links::Follow))?;
    if lines.partial {
        let reason = "ends in a partial line (the shard was stopped while writing): run the \
                      shard again to resume it";
        return Err(CampaignError::BadRecord {
            path: path.to_path_buf(),
            line: lines.complete.len() + 1,
            reason: reason.into(),
        });
    }
    parse(path, &lines.complete)
}

fn parse(path: &Path, lines: &[String]) -> Result<ResultFile, CampaignError> {
    let bad = |line: usize, reason: String| CampaignError::BadRecord {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let first = lines
        .first()
        .ok_or_else(|| bad(1, "empty: no header".into()))?;
    let header: ShardHeader =
        serde_json::from_str(first).map_err(|e| bad(1, format!("not a shard header: {e}")))?;
    let records = lines[1..]
        .iter()
        .enumerate()
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| bad(i + 2, format!("not a run record: {e}")))
        })
        .collect::<Result<_, _>>()?;
    Ok(ResultFile {
        path: path.to_path_buf(),
        header,
        records,
    })
}

/// Reads the shard's own result file to resume (never through a link): a missing file is
/// `None`; a partial last line (the run being written when the shard was stopped) is cut off
/// the file first. A file without a header line is no shard's (a shard creates its file with
/// the header in one step) and is refused, not replaced.
pub fn read_to_resume(path: &Path, runs_total: usize) -> Result<Option<ResultFile>, CampaignError> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(path)(e)),
        Ok(_) => {}
    }
    let lines = read_lines(path, result_input(runs_total, Links::Refuse))?;
    if lines.complete.is_empty() {
        return Err(CampaignError::BadRecord {
            path: path.to_path_buf(),
            line: 1,
            reason: "no shard header: not a result file a shard wrote; not replaced (pass \
                     --force to start the shard over, or choose another --out)"
                .into(),
        });
    }
    if lines.partial {
        let file = open_to_append(path)?;
        file.set_len(lines.complete_bytes).map_err(io(path))?;
    }
    parse(path, &lines.complete).map(Some)
}

/// Appends run records to a result file, one whole line per write, from any thread.
#[derive(Debug)]
pub struct Appender {
    path: PathBuf,
    file: Mutex<File>,
}

impl Appender {
    /// Creates the file at `path` with `header` as its first line, in one step (see
    /// [`write_whole`]): it exists with its header, or not at all.
    pub fn create(path: &Path, header: &ShardHeader) -> Result<Self, CampaignError> {
        write_whole(path, line_of(path, header)?.as_bytes())?;
        Self::reopen(path)
    }

    /// Opens an existing file to append to (never through a link).
    pub fn reopen(path: &Path) -> Result<Self, CampaignError> {
        Ok(Self {
            path: path.to_path_buf(),
            file: Mutex::new(open_to_append(path)?),
        })
    }

    /// Appends one run.
    pub fn append(&self, record: &RunRecord) -> Result<(), CampaignError> {
        let text = line_of(&self.path, record)?;
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        file.write_all(text.as_bytes()).map_err(io(&self.path))
    }
}

/// `value` as one JSON line, with its line break.
fn line_of(path: &Path, value: &impl serde::Serialize) -> Result<String, CampaignError> {
    let mut text = serde_json::to_string(value).map_err(|e| io(path)(e.into()))?;
    text.push('\n');
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> ShardHeader {
        ShardHeader {
            campaign_hash: "abc".into(),
            code_version: "v".into(),
            shard: 0,
            shards: 1,
            runs_total: 0,
        }
    }

    #[test]
    fn a_partial_last_line_is_refused_by_a_merge_and_cut_by_a_resume() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS_FILE);
        drop(Appender::create(&path, &header()).unwrap());
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"index\":");
        std::fs::write(&path, &text).unwrap();
        let e = read_results(&path, 1).unwrap_err().to_string();
        assert!(e.contains(":2: ends in a partial line"), "{e}");
        let resumed = read_to_resume(&path, 1).unwrap().unwrap();
        assert_eq!(resumed.header, header());
        assert!(resumed.records.is_empty());
        assert!(read_results(&path, 1).is_ok());
    }

    #[test]
    fn a_line_that_is_no_record_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS_FILE);
        let h = serde_json::to_string(&header()).unwrap();
        std::fs::write(&path, format!("{h}\n{{\"index\": 1}}\n")).unwrap();
        let e = read_results(&path, 1).unwrap_err().to_string();
        assert!(e.contains(":2: not a run record"), "{e}");
    }

    #[test]
    fn a_file_without_a_header_is_refused_not_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS_FILE);
        std::fs::write(&path, "someone's notes").unwrap();
        let e = read_to_resume(&path, 1).unwrap_err().to_string();
        assert!(
            e.contains("no shard header: not a result file a shard wrote"),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "someone's notes");
    }

    #[test]
    fn a_result_file_is_not_opened_through_a_link_to_resume() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim");
        std::fs::write(&victim, "keep\n").unwrap();
        let path = dir.path().join(RESULTS_FILE);
        std::os::unix::fs::symlink(&victim, &path).unwrap();
        let e = read_to_resume(&path, 1).unwrap_err().to_string();
        assert!(e.contains("a symbolic link"), "{e}");
        assert!(Appender::create(&path, &header()).is_err());
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep\n");
    }

    #[test]
    fn a_result_file_over_its_cap_is_refused_naming_the_cap() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS_FILE);
        let h = serde_json::to_string(&header()).unwrap();
        let line = format!("{h}\n");
        std::fs::write(&path, line.repeat(2 * MAX_LINE_BYTES / line.len() + 2)).unwrap();
        let e = read_results(&path, 0).unwrap_err().to_string();
        assert!(
            e.contains("larger than 65536 bytes, the cap for a shard's result file"),
            "{e}"
        );
    }

    #[test]
    fn a_base_directory_stands_for_its_shards_in_order() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["shard-10", "shard-2", "merged", "shard-x"] {
            std::fs::create_dir(dir.path().join(name)).unwrap();
        }
        std::fs::write(dir.path().join("slurm-1_0.log"), "").unwrap();
        let files = result_files(&[dir.path().to_path_buf()]).unwrap();
        let expected: Vec<PathBuf> = ["shard-2", "shard-10"]
            .iter()
            .map(|d| dir.path().join(d).join(RESULTS_FILE))
            .collect();
        assert_eq!(files, expected);
        let shard = dir.path().join("shard-2");
        std::fs::write(shard.join(RESULTS_FILE), "").unwrap();
        assert_eq!(
            result_files(std::slice::from_ref(&shard)).unwrap(),
            vec![shard.join(RESULTS_FILE)]
        );
        let e = result_files(&[dir.path().join("merged")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no runs.jsonl and no shard-K directories"),
            "{e}"
        );
    }
}
