//! The option group of `tune` that names a campaign file and what to do with it.

use std::path::PathBuf;

use damper_host::studies::campaign::partition::{Shard, MAX_SHARDS};

/// `--campaign FILE` and what to do with it.
#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// Run the grid of a campaign file (TOML: settings x road classes x seeds x speeds x
    /// sprung masses x valve time constants x durations, see docs/campaigns.md) instead of
    /// the sweep options [default: none, the sweep].
    #[arg(long, value_name = "FILE", conflicts_with_all = [
        "tf", "tf_from", "tf_to", "tf_points", "p12_0", "inputs", "criterion", "duration",
        "harmonic_points", "bus",
    ])]
    pub campaign: Option<PathBuf>,
    /// Run only shard K of N (0 <= K < N) of the campaign into --out/runs.jsonl; run again,
    /// it resumes (skips the runs it holds); --force starts it over [default: the whole
    /// campaign].
    #[arg(long, value_name = "K/N", requires = "campaign", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Merge the shards' directories (or runs.jsonl files, or a base directory of shard-K
    /// directories, as --emit-slurm lays them out) of the campaign into --out, after checking
    /// every run is there once, of this campaign and this build [default: none].
    #[arg(long, value_name = "DIR", num_args = 1.., requires = "campaign",
          conflicts_with = "shard")]
    pub merge: Vec<PathBuf>,
    /// Print a Slurm submission script running the campaign as N shards (a job array) and
    /// then the merge, with --out as the base directory; runs nothing [default: none].
    #[arg(long, value_name = "N", requires = "campaign", conflicts_with_all = ["shard", "merge"],
          value_parser = clap::value_parser!(u32).range(1..=MAX_SHARDS as i64))]
    pub emit_slurm: Option<u32>,
}
