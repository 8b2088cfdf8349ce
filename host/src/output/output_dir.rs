//! The output directory that holds exactly one run, described by its manifest, and the JSON
//! files runs leave in it.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{Config, Coupling};
use crate::files::input::{read_input_text, InputKind, Links};
pub use crate::files::output::WriteError;
use crate::files::output::{output_directory, write_whole};
use crate::output::coupling_record::CouplingRecord;
use crate::output::run_record::{params_text, MachineRecord, ToolRecord, PARAMS_FILE};

/// Writes a value as pretty JSON, whole (see [`write_whole`]).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| WriteError::at(path, e))?;
    write_whole(path, (text + "\n").as_bytes())
}

/// The manifest every run writes into its output directory.
pub const MANIFEST_FILE: &str = "manifest.json";

/// A manifest, as [`read_manifest`] opens it: the directory's own file, not a link.
const MANIFEST_INPUT: InputKind = InputKind {
    what: "a manifest",
    max_bytes: 16 << 20,
    links: Links::Refuse,
};

/// The page `damper-host report DIR` writes into a run directory by default; replacing the run
/// removes it with the run's files.
pub const REPORT_FILE: &str = "report.html";

/// One file of a run directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestFile {
    /// File name inside the directory.
    pub name: String,
    /// Size once the run ended [bytes]; `None` while the run is writing it.
    pub bytes: Option<u64>,
}

/// What a run directory holds and how the run that wrote it ended. Written when the run starts
/// (`complete: false`), rewritten before each file is created, and last of all when the run
/// ends: `complete: true` is the completion marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The command (`simulate`, `run`, ...).
    pub command: String,
    /// The command line after the program name.
    pub arguments: Vec<String>,
    /// Start of the run, seconds since the Unix epoch.
    pub started_unix_s: u64,
    /// The build that ran it (absent in manifests of older builds).
    #[serde(default)]
    pub tool: Option<ToolRecord>,
    /// The machine it ran on (absent in manifests of older builds).
    #[serde(default)]
    pub machine: Option<MachineRecord>,
    /// How the plant met its dampers, with the coupling's settings, as metrics.json records
    /// it (absent in manifests of older builds).
    #[serde(default)]
    pub coupling: Option<serde_json::Value>,
    /// True once every output is written and the run did what was asked.
    pub complete: bool,
    /// Why a complete run's figures are not to be trusted as they stand (a real-time run with
    /// late Force frames, whose previous forces were held).
    #[serde(default)]
    pub degraded: Option<String>,
    /// Why the run stopped before its end (a signal, a node that went silent): what it
    /// finished is written and marked so.
    pub stopped_early: Option<String>,
    /// Why the run failed (bottoming out, a write error): its files are partial.
    pub error: Option<String>,
    /// While the run goes, the files it has begun to write; once it ends, every file in the
    /// directory but the manifest, with its size.
    pub files: Vec<ManifestFile>,
}

/// How a run ended, for its manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunEnd {
    /// Everything asked for was done and written.
    Complete,
    /// Everything was done and written, but the run was degraded (the reason).
    Degraded(String),
    /// Stopped before its end; what was finished is written (the reason).
    StoppedEarly(String),
    /// Failed; the files are partial (the error).
    Failed(String),
}

impl RunEnd {
    /// Stopped early for `reason` if there is one, else complete.
    pub fn stopped_early_if(reason: Option<String>) -> Self {
        reason.map_or(Self::Complete, Self::StoppedEarly)
    }
}

/// How a run is made, as its directory records it (manifest.json and params.toml).
#[derive(Debug, Clone)]
pub struct RunOrigin<'a> {
    /// The command (`simulate`, `run`, ...).
    pub command: &'a str,
    /// The command line after the program name.
    pub arguments: Vec<String>,
    /// The configuration the run uses, every flag applied.
    pub config: &'a Config,
    /// The coupling the run uses (the command's default when the configuration leaves it
    /// unset); params.toml names it.
    pub coupling: Coupling,
}

/// An output directory that holds one run only: empty when the run starts (or emptied of the
/// previous run its manifest describes), with a manifest that lists the files and says whether
/// the run completed.
#[derive(Debug)]
pub struct OutputDir {
    path: PathBuf,
    manifest: Manifest,
    created: bool,
}

impl OutputDir {
    /// Prepares `path` for the run `origin` describes. A missing directory is created; an
    /// empty one is used; a non-empty one is refused unless `replace`, and then only if its
    /// manifest lists every file in it (plus [`REPORT_FILE`]): those are removed. Nothing is
    /// removed when the directory is refused. The manifest records the command line, this
    /// build, the machine and the coupling; [`PARAMS_FILE`] the resolved parameters.
    pub fn prepare(path: &Path, origin: RunOrigin<'_>, replace: bool) -> Result<Self, WriteError> {
        let created = output_directory(path)?;
        let entries = directory_entries(path)?;
        if !entries.is_empty() {
            if !replace {
                return Err(WriteError::at(path, refusal(path, &entries)));
            }
            remove_previous_run(path, &entries)?;
        }
        let started_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let mut config = *origin.config;
        config.numerics.coupling = Some(origin.coupling);
        let coupling = serde_json::to_value(CouplingRecord::of(&config, origin.coupling))
            .map_err(|e| WriteError::at(&path.join(MANIFEST_FILE), e))?;
        let mut dir = Self {
            path: path.to_path_buf(),
            manifest: Manifest {
                command: origin.command.to_string(),
                arguments: origin.arguments,
                started_unix_s,
                tool: Some(ToolRecord::this_build()),
                machine: Some(MachineRecord::this_machine()),
                coupling: Some(coupling),
                complete: false,
                degraded: None,
                stopped_early: None,
                error: None,
                files: Vec::new(),
            },
            created,
        };
        dir.write_manifest()?;
        let params = dir.file(PARAMS_FILE)?;
        let text = params_text(&config).map_err(|e| WriteError::at(&params, e))?;
        write_whole(&params, text.as_bytes())?;
        Ok(dir)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// When the run started [s since 1970].
    pub fn started_unix_s(&self) -> u64 {
        self.manifest.started_unix_s
    }

    /// The path of the output file `name`, listed in the manifest before it is created (so that
    /// a run ended by SIGKILL or a crash still names what it wrote).
    pub fn file(&mut self, name: &str) -> Result<PathBuf, WriteError> {
        if !self.manifest.files.iter().any(|f| f.name == name) {
            self.manifest.files.push(ManifestFile {
                name: name.to_string(),
                bytes: None,
            });
            self.write_manifest()?;
        }
        Ok(self.path.join(name))
    }

    /// Writes the final manifest: how the run ended and every file in the directory with its
    /// size. A run that failed before it wrote any file but its parameters leaves nothing
    /// behind (its manifest and params.toml are removed, and the directory if the run created
    /// it).
    pub fn finish(mut self, end: RunEnd) -> Result<(), WriteError> {
        let mut files = Vec::new();
        for (name, is_file) in directory_entries(&self.path)? {
            let name = name.to_string_lossy().into_owned();
            if name == MANIFEST_FILE || !is_file {
                continue;
            }
            let path = self.path.join(&name);
            let bytes = std::fs::metadata(&path)
                .map_err(|e| WriteError::at(&path, e))?
                .len();
            files.push(ManifestFile {
                name,
                bytes: Some(bytes),
            });
        }
        files.sort_by(|a, b| a.name.cmp(&b.name));
        let only_params = files.iter().all(|f| f.name == PARAMS_FILE);
        if only_params && matches!(end, RunEnd::Failed(_)) {
            for file in &files {
                let path = self.path.join(&file.name);
                std::fs::remove_file(&path).map_err(|e| WriteError::at(&path, e))?;
            }
            let manifest = self.path.join(MANIFEST_FILE);
            std::fs::remove_file(&manifest).map_err(|e| WriteError::at(&manifest, e))?;
            if self.created {
                // Only if empty: a file that appeared meanwhile is not ours to delete.
                let _ = std::fs::remove_dir(&self.path);
            }
            return Ok(());
        }
        self.manifest.files = files;
        self.manifest.complete = matches!(end, RunEnd::Complete | RunEnd::Degraded(_));
        match end {
            RunEnd::Complete => {}
            RunEnd::Degraded(reason) => self.manifest.degraded = Some(reason),
            RunEnd::StoppedEarly(reason) => self.manifest.stopped_early = Some(reason),
            RunEnd::Failed(error) => self.manifest.error = Some(error),
        }
        self.write_manifest()
    }

    fn write_manifest(&self) -> Result<(), WriteError> {
        write_json(&self.path.join(MANIFEST_FILE), &self.manifest)
    }
}

/// The entries of a directory: name and whether it is a regular file.
fn directory_entries(dir: &Path) -> Result<Vec<(OsString, bool)>, WriteError> {
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| WriteError::at(dir, e))? {
        let entry = entry.map_err(|e| WriteError::at(dir, e))?;
        let is_file = entry
            .file_type()
            .map_err(|e| WriteError::at(&entry.path(), e))?
            .is_file();
        entries.push((entry.file_name(), is_file));
    }
    entries.sort();
    Ok(entries)
}

/// Why a non-empty directory is not written into without `--force`.
fn refusal(dir: &Path, entries: &[(OsString, bool)]) -> String {
    let previous = read_manifest(&dir.join(MANIFEST_FILE)).ok();
    match previous {
        Some(manifest) => format!(
            "it holds a previous {} run ({} files): pass --force to replace it, or choose another \
             --out",
            manifest.command,
            manifest.files.len()
        ),
        None => format!(
            "not empty ({} entries, e.g. '{}') and not a run directory (no readable {MANIFEST_FILE}): \
             choose an empty or new --out directory",
            entries.len(),
            entries
                .first()
                .map(|(name, _)| name.to_string_lossy())
                .unwrap_or_default()
        ),
    }
}

/// Removes the previous run from `dir`: every entry must be a file its manifest lists, the
/// manifest itself or [`REPORT_FILE`]; otherwise nothing is removed.
fn remove_previous_run(dir: &Path, entries: &[(OsString, bool)]) -> Result<(), WriteError> {
    let manifest_path = dir.join(MANIFEST_FILE);
    let manifest = read_manifest(&manifest_path).map_err(|reason| {
        WriteError::at(
            dir,
            format!(
                "not replacing: it holds files but no readable {MANIFEST_FILE} ({reason}); \
                 empty it yourself or choose another --out"
            ),
        )
    })?;
    for (name, is_file) in entries {
        let text = name.to_string_lossy();
        let listed = text == MANIFEST_FILE
            || text == REPORT_FILE
            || manifest.files.iter().any(|f| f.name == text);
        if !listed || !is_file {
            return Err(WriteError::at(
                dir,
                format!(
                    "not replacing: '{text}' is not a file the previous run's {MANIFEST_FILE} \
                     lists; remove it yourself or choose another --out"
                ),
            ));
        }
    }
    for (name, _) in entries {
        let path = dir.join(name);
        std::fs::remove_file(&path).map_err(|e| WriteError::at(&path, e))?;
    }
    Ok(())
}

/// Why a run's manifest could not be read; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read (or is not UTF-8 text).
    #[error("{}: {source}", path.display())]
    Read {
        /// The manifest's path.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The text is not a manifest.
    #[error("{}: not a manifest: {source}", path.display())]
    NotAManifest {
        /// The manifest's path.
        path: PathBuf,
        /// What the JSON parser said.
        source: serde_json::Error,
    },
}

/// Reads a run's manifest.
pub fn read_manifest(path: &Path) -> Result<Manifest, ManifestError> {
    let text = read_input_text(path, MANIFEST_INPUT).map_err(|source| ManifestError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ManifestError::NotAManifest {
        path: path.to_path_buf(),
        source,
    })
}
