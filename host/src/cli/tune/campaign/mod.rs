//! The campaign options of `tune`: a grid from a file, run whole, as one shard, merged, or
//! handed to Slurm (docs/campaigns.md).

mod options;

use std::io::Write;
use std::path::Path;

use damper_host::cancel::CancelToken;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::campaign::file::Campaign;
use damper_host::studies::campaign::slurm::{slurm_script, SlurmJob};
use damper_host::studies::campaign::study::{merge_shards, run_shard, run_whole, Prepared};

use crate::cli::{CommandError, CouplingArgs, ModelArgs, OutputArgs};
pub use options::CampaignArgs;

/// Runs the campaign `file` as the options say; an error if a whole run or a merge could
/// recommend no setting.
pub fn run(
    args: &CampaignArgs,
    file: &Path,
    coupling: &CouplingArgs,
    model: &ModelArgs,
    output: &OutputArgs,
    out: &Path,
    cancel: &CancelToken,
) -> Result<(), CommandError> {
    if coupling.coupling.is_some() {
        // The campaign's hash covers its configuration; a flag would escape it.
        let hint = "set numerics.coupling in the --config file";
        return Err(format!("--coupling does not combine with --campaign: {hint}").into());
    }
    let config = model.load()?;
    let campaign = Campaign::load(file, &config)?;
    if let Some(shards) = args.emit_slurm {
        let job = SlurmJob {
            campaign: file,
            config: model.config.as_deref(),
            shards: shards as usize,
            out,
        };
        crate::cli::console::require_open_stdout()?;
        write!(crate::cli::console::stdout(), "{}", slurm_script(&job)?)?;
        return Ok(());
    }
    let prepared = Prepared::new(campaign, config);
    let stdout = &mut crate::cli::console::stdout();
    if let Some(shard) = args.shard {
        run_shard(&prepared, shard, out, output.force, cancel, stdout)?;
        return Ok(());
    }
    let concluded = output.run_study(
        out,
        ("tune", &config, config.design_study_coupling()),
        |dir, w| {
            Ok(match args.merge.as_slice() {
                [] => run_whole(&prepared, cancel, dir, w)?,
                paths => merge_shards(&prepared, paths, dir, w)?,
            })
        },
        |_| RunEnd::stopped_early_if(cancel.interruption().map(|i| i.to_string())),
    )?;
    if !concluded {
        let out = out.display();
        return Err(format!("no setting recommended (outputs written to {out})").into());
    }
    Ok(())
}
