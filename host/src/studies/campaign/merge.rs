//! The merge: every run of the campaign present exactly once, from result files of this
//! campaign and this build.

use std::path::PathBuf;

use super::error::index_ranges;
use super::grid::RunInputs;
use super::record::RunRecord;
use super::store::{read_results, result_files, ResultFile};
use super::CampaignError;

/// Checks a result file's header against the campaign's hash and the build's version.
pub fn check_origin(
    file: &ResultFile,
    campaign_hash: &str,
    code_version: &str,
) -> Result<(), CampaignError> {
    let foreign = |what, found: &str, expected: &str, of| CampaignError::Foreign {
        path: file.path.clone(),
        what,
        found: found.to_string(),
        expected: expected.to_string(),
        of,
    };
    let h = &file.header;
    if h.campaign_hash != campaign_hash {
        let of = "campaign, or of another --config";
        return Err(foreign(
            "campaign_hash",
            &h.campaign_hash,
            campaign_hash,
            of,
        ));
    }
    if h.code_version != code_version {
        return Err(foreign(
            "code_version",
            &h.code_version,
            code_version,
            "build",
        ));
    }
    Ok(())
}

/// Checks that `record`, on `line` of `file`, is run `record.index` of `runs`, with what a
/// run can write ([`RunRecord::implausibility`]).
pub fn check_record(
    file: &ResultFile,
    line: usize,
    record: &RunRecord,
    runs: &[RunInputs],
) -> Result<(), CampaignError> {
    match runs.get(record.index) {
        Some(inputs) if *inputs == record.inputs => match record.implausibility() {
            None => Ok(()),
            Some(reason) => Err(CampaignError::BadRecord {
                path: file.path.clone(),
                line,
                reason: format!("run {}: {reason}", record.index),
            }),
        },
        found => Err(CampaignError::BadRecord {
            path: file.path.clone(),
            line,
            reason: match found {
                Some(_) => format!(
                    "run {}'s values are not the campaign's run {0}",
                    record.index
                ),
                None => format!(
                    "run {} is past the campaign's {} runs",
                    record.index,
                    runs.len()
                ),
            },
        }),
    }
}

/// Reads the result files of `paths` (shard directories, result files, or base directories of
/// `shard-K` directories, see [`result_files`]) and returns every
/// run of `runs` once, by index; refuses a foreign file, a run held twice or a run missing.
pub fn merge(
    paths: &[PathBuf],
    campaign_hash: &str,
    code_version: &str,
    runs: &[RunInputs],
) -> Result<Vec<RunRecord>, CampaignError> {
    let mut slots: Vec<Option<(RunRecord, usize)>> = vec![None; runs.len()];
    let paths = result_files(paths)?;
    let mut files = Vec::with_capacity(paths.len());
    let mut doubled: Vec<(usize, usize, usize)> = Vec::new();
    for (f, path) in paths.iter().enumerate() {
        let file = read_results(path, runs.len())?;
        check_origin(&file, campaign_hash, code_version)?;
        for (i, record) in file.records.iter().enumerate() {
            check_record(&file, i + 2, record, runs)?;
        }
        for record in file.records.iter().cloned() {
            let index = record.index;
            match &slots[index] {
                Some((_, first)) => doubled.push((index, *first, f)),
                None => slots[index] = Some((record, f)),
            }
        }
        files.push(file.path);
    }
    if let Some(&(_, a, b)) = doubled.first() {
        let mut indices: Vec<usize> = doubled.iter().map(|d| d.0).collect();
        indices.sort_unstable();
        indices.dedup();
        let places = if a == b {
            format!("twice in {}", files[a].display())
        } else {
            format!("{} and {}", files[a].display(), files[b].display())
        };
        return Err(CampaignError::Doubled {
            indices: index_ranges(&indices),
            places,
        });
    }
    let missing: Vec<usize> = (0..runs.len()).filter(|&i| slots[i].is_none()).collect();
    if !missing.is_empty() {
        return Err(CampaignError::Missing {
            indices: index_ranges(&missing),
            count: missing.len(),
            total: runs.len(),
        });
    }
    Ok(slots.into_iter().flatten().map(|(r, _)| r).collect())
}
