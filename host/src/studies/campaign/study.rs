//! The three ways to run a campaign: whole, one shard, or a merge of shards.

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::execute::run_many;
use super::file::Campaign;
use super::grid::RunInputs;
use super::hash::{content_hash, CODE_VERSION};
use super::merge::{check_origin, check_record, merge};
use super::outputs::{write_outputs, Results};
use super::partition::{partition, Shard};
use super::record::{RunRecord, ShardHeader};
use super::store::{read_to_resume, Appender, ResultFile, RESULTS_FILE};
use super::CampaignError;
use crate::cancel::CancelToken;
use crate::config::Config;
use crate::files::output::output_directory;
use crate::output::output_dir::OutputDir;

/// A checked campaign on its configuration, with its run list and content hash.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The campaign.
    pub campaign: Campaign,
    /// The configuration every run starts from.
    pub config: Config,
    /// The run list.
    pub runs: Vec<RunInputs>,
    /// The content hash of campaign and configuration.
    pub campaign_hash: String,
}

impl Prepared {
    /// Expands `campaign` on `config`.
    pub fn new(campaign: Campaign, config: Config) -> Self {
        Self {
            runs: campaign.runs(),
            campaign_hash: content_hash(&campaign, &config),
            campaign,
            config,
        }
    }

    /// The run indices of `shard`, ascending.
    pub fn share(&self, shard: Shard) -> Vec<usize> {
        let costs: Vec<u64> = self.runs.iter().map(RunInputs::cost_us).collect();
        partition(&costs, shard.count).swap_remove(shard.index)
    }

    fn write(
        &self,
        records: &[RunRecord],
        stopped_early: Option<String>,
        output: &mut OutputDir,
        out: &mut impl Write,
    ) -> Result<bool, CampaignError> {
        let results = Results {
            campaign: &self.campaign,
            config: &self.config,
            campaign_hash: &self.campaign_hash,
            code_version: CODE_VERSION,
            records,
            stopped_early,
        };
        write_outputs(&results, output, out)
    }
}

/// Runs every run in-process (in parallel) and writes the outputs; false if it ran to its
/// end and could recommend no setting. Stopped by `cancel`, it writes the finished runs,
/// marked as stopped early, and recommends nothing.
pub fn run_whole(
    prepared: &Prepared,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<bool, CampaignError> {
    let all: Vec<usize> = (0..prepared.runs.len()).collect();
    let records = Mutex::new(Vec::with_capacity(all.len()));
    let keep = |r| {
        records.lock().unwrap_or_else(|e| e.into_inner()).push(r);
        Ok::<(), CampaignError>(())
    };
    run_many(&prepared.config, &prepared.runs, &all, cancel, keep)?;
    let mut records = records.into_inner().unwrap_or_else(|e| e.into_inner());
    records.sort_unstable_by_key(|r: &RunRecord| r.index);
    let stopped_early = cancel.interruption().map(|i| i.to_string());
    prepared.write(&records, stopped_early, output, out)
}

/// What a shard did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardOutcome {
    /// Its result file.
    pub path: PathBuf,
    /// Runs in its share.
    pub planned: usize,
    /// Found finished in the result file (skipped).
    pub resumed: usize,
    /// Run now.
    pub ran: usize,
    /// Of all its finished runs, the failed ones.
    pub failed: usize,
}

/// Runs the share of `shard` into `dir`/runs.jsonl, skipping runs the file already holds
/// (after checking it is this shard's of this campaign and build); `force` starts over.
/// Stopped by `cancel`, it keeps what finished, for the next call to resume.
pub fn run_shard(
    prepared: &Prepared,
    shard: Shard,
    dir: &Path,
    force: bool,
    cancel: &CancelToken,
    out: &mut impl Write,
) -> Result<ShardOutcome, CampaignError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CampaignError::Io { path, source }
    };
    output_directory(dir)?;
    let path = dir.join(RESULTS_FILE);
    if force && std::fs::symlink_metadata(&path).is_ok() {
        std::fs::remove_file(&path).map_err(io(&path))?;
    }
    let share = prepared.share(shard);
    let header = ShardHeader {
        campaign_hash: prepared.campaign_hash.clone(),
        code_version: CODE_VERSION.to_string(),
        shard: shard.index,
        shards: shard.count,
        runs_total: prepared.runs.len(),
    };
    let (appender, done) = match read_to_resume(&path, prepared.runs.len())? {
        None => (Appender::create(&path, &header)?, Vec::new()),
        Some(file) => {
            let done = check_resumable(prepared, &file, &header, &share)?;
            (Appender::reopen(&path)?, done)
        }
    };
    let skip: HashSet<usize> = done.iter().map(|r| r.index).collect();
    let todo: Vec<usize> = share
        .iter()
        .copied()
        .filter(|i| !skip.contains(i))
        .collect();
    let failed = Mutex::new(done.iter().filter(|r| r.error.is_some()).count());
    let ran = Mutex::new(0);
    let append = |record: RunRecord| {
        appender.append(&record)?;
        *ran.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        if record.error.is_some() {
            *failed.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        }
        Ok::<(), CampaignError>(())
    };
    run_many(&prepared.config, &prepared.runs, &todo, cancel, append)?;
    let outcome = ShardOutcome {
        path,
        planned: share.len(),
        resumed: done.len(),
        ran: ran.into_inner().unwrap_or_else(|e| e.into_inner()),
        failed: failed.into_inner().unwrap_or_else(|e| e.into_inner()),
    };
    writeln!(
        out,
        "shard {}/{}: {} runs ({} found done, {} run now, {} failed); wrote {}",
        shard.index,
        shard.count,
        outcome.planned,
        outcome.resumed,
        outcome.ran,
        outcome.failed,
        outcome.path.display()
    )?;
    Ok(outcome)
}

/// The records of a result file to resume, after checking it is this shard's.
fn check_resumable(
    prepared: &Prepared,
    file: &ResultFile,
    header: &ShardHeader,
    share: &[usize],
) -> Result<Vec<RunRecord>, CampaignError> {
    check_origin(file, &header.campaign_hash, &header.code_version)?;
    let (found, expected) = (&file.header, header);
    if (found.shard, found.shards) != (expected.shard, expected.shards) {
        return Err(CampaignError::Foreign {
            path: file.path.clone(),
            what: "shard",
            found: format!("{}/{}", found.shard, found.shards),
            expected: format!("{}/{}", expected.shard, expected.shards),
            of: "shard",
        });
    }
    let mut seen = HashSet::new();
    for (i, record) in file.records.iter().enumerate() {
        let bad = |reason: String| CampaignError::BadRecord {
            path: file.path.clone(),
            line: i + 2,
            reason,
        };
        check_record(file, i + 2, record, &prepared.runs)?;
        if share.binary_search(&record.index).is_err() {
            return Err(bad(format!("run {} is not in this shard", record.index)));
        }
        if !seen.insert(record.index) {
            return Err(bad(format!("run {} is in the file twice", record.index)));
        }
    }
    Ok(file.records.clone())
}

/// Merges the result files of `paths` (see [`merge`]) and writes the outputs a whole run
/// writes; false if no setting could be recommended.
pub fn merge_shards(
    prepared: &Prepared,
    paths: &[PathBuf],
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<bool, CampaignError> {
    let records = merge(paths, &prepared.campaign_hash, CODE_VERSION, &prepared.runs)?;
    prepared.write(&records, None, output, out)
}
