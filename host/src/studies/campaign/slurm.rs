//! A Slurm submission script for a campaign: a job array of its shards and a merge job that
//! runs once every shard succeeded.
//!
//! Every path from the command line enters the scripts once, through [`shell_quoted`], and the
//! job scripts are passed to `sbatch` in quoted here-documents: the submitting shell expands
//! nothing in them, and the job's shell reads each path as one literal word, whatever it holds
//! (`$(...)`, backticks, quotes, spaces, newlines). The merge job names the base directory, not
//! each shard, so its command line is as short for 100,000 shards as for one.

use std::path::Path;

/// What the script runs.
#[derive(Debug, Clone, Copy)]
pub struct SlurmJob<'a> {
    /// The campaign file.
    pub campaign: &'a Path,
    /// The `--config` file, if any.
    pub config: Option<&'a Path>,
    /// Number of shards (array tasks), at least 1.
    pub shards: usize,
    /// Base directory: shards write `OUT/shard-K`, the merge `OUT/merged`.
    pub out: &'a Path,
}

/// A path that cannot go into a script as it is.
#[derive(Debug, thiserror::Error)]
#[error("--emit-slurm: the {what} path {} is not UTF-8: not put into a script", path.display())]
pub struct SlurmError {
    /// Which path (`--out`, `--campaign`, `--config`).
    pub what: &'static str,
    /// The path.
    pub path: std::path::PathBuf,
}

/// `text` as one word of a POSIX shell, taken literally: in single quotes, each `'` written
/// as `'\''` (close the quotes, an escaped quote, open them again).
pub fn shell_quoted(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

fn quoted_path(what: &'static str, path: &Path) -> Result<String, SlurmError> {
    path.to_str().map(shell_quoted).ok_or_else(|| SlurmError {
        what,
        path: path.to_path_buf(),
    })
}

/// `body` as a here-document for `command`, quoted (nothing in it is expanded), with a
/// delimiter that no line of the body equals.
fn here_document(command: &str, body: &str) -> String {
    let mut delimiter = String::from("DAMPER_JOB");
    while body.lines().any(|line| line == delimiter) {
        delimiter.push('_');
    }
    format!("{command} <<'{delimiter}'\n{body}{delimiter}\n")
}

/// The submission script: `bash` it on the cluster's login node.
pub fn slurm_script(job: &SlurmJob<'_>) -> Result<String, SlurmError> {
    let n = job.shards.max(1);
    let last = n - 1;
    let config = match job.config {
        Some(c) => format!(" --config {}", quoted_path("--config", c)?),
        None => String::new(),
    };
    let campaign = quoted_path("--campaign", job.campaign)?;
    let out = quoted_path("--out", job.out)?;
    let tune = format!("\"${{DAMPER_HOST:-damper-host}}\" tune --campaign {campaign}{config}");
    let shard_job = format!(
        "#!/bin/bash\n\
         exec >>{out}/slurm-\"$SLURM_ARRAY_JOB_ID\"_\"$SLURM_ARRAY_TASK_ID\".log 2>&1\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         exec {tune} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --out {out}/shard-\"$SLURM_ARRAY_TASK_ID\"\n"
    );
    let merge_job = format!(
        "#!/bin/bash\n\
         exec >>{out}/slurm-merge-\"$SLURM_JOB_ID\".log 2>&1\n\
         exec {tune} --merge {out} --out {out}/merged\n"
    );
    let submit_shards = format!(
        "shards=$(sbatch --parsable --job-name=damper-campaign --array=0-{last} \
         --cpus-per-task=1 --output=/dev/null"
    );
    let submit_merge = "sbatch --parsable --dependency=\"afterok:${shards%%;*}\" \
                        --job-name=damper-campaign-merge --cpus-per-task=1 --output=/dev/null";
    Ok(format!(
        r#"#!/bin/bash
# Slurm submission of a damper-host tuning campaign: {n} shards as one job array, then a merge
# job that starts once every shard has succeeded (afterok). Run it with bash from the
# directory the paths are relative to. A shard that failed or was cut short resumes where it
# stopped when that array task runs again. Set DAMPER_HOST to the binary if it is not on
# PATH. Each job appends its output to a slurm-*.log in the base directory.
set -euo pipefail
out={out}
mkdir -p -- "$out"
{shards_doc})
{merge_doc}echo "submitted job array $shards ({n} shards) and its merge into $out/merged"
"#,
        shards_doc = here_document(&submit_shards, &shard_job),
        merge_doc = here_document(submit_merge, &merge_job),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_submits_an_array_and_a_dependent_merge() {
        let job = SlurmJob {
            campaign: Path::new("grid.toml"),
            config: Some(Path::new("car's.toml")),
            shards: 16,
            out: Path::new("out/c"),
        };
        let text = slurm_script(&job).unwrap();
        assert!(text.starts_with("#!/bin/bash\n"));
        assert!(text.contains("--array=0-15 "), "{text}");
        let shard = r#"tune --campaign 'grid.toml' --config 'car'\''s.toml' --shard "$SLURM_ARRAY_TASK_ID/16" --out 'out/c'/shard-"$SLURM_ARRAY_TASK_ID""#;
        assert!(text.contains(shard), "{text}");
        assert!(
            text.contains(r#"--dependency="afterok:${shards%%;*}""#),
            "{text}"
        );
        assert!(
            text.contains("--merge 'out/c' --out 'out/c'/merged\n"),
            "{text}"
        );
        assert_eq!(text.matches("sbatch ").count(), 2);
        assert_eq!(text.matches("<<'DAMPER_JOB'\n").count(), 2, "{text}");
    }

    #[test]
    fn a_line_equal_to_the_delimiter_gets_another_delimiter() {
        let out = Path::new("x\nDAMPER_JOB\ntouch pwned");
        let job = SlurmJob {
            campaign: Path::new("c.toml"),
            config: None,
            shards: 2,
            out,
        };
        let text = slurm_script(&job).unwrap();
        assert!(text.contains("<<'DAMPER_JOB_'\n"), "{text}");
    }

    #[test]
    fn quoting_keeps_every_character() {
        assert_eq!(shell_quoted("a'b"), r"'a'\''b'");
        assert_eq!(shell_quoted("$(x) `y` \"z\""), "'$(x) `y` \"z\"'");
    }
}
