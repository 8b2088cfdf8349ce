//! `damper-host tune`: sweep the relief setting, judge each on a set of inputs, recommend one.

mod campaign;
mod judging;
mod settings;

use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::output::output_dir::RunEnd;
use damper_host::studies::tune::sweep::{check_inputs_reached, road_coupling, tune, TuneSpec};

use super::{
    coupling_with_default, CommandError, CouplingArgs, ModelArgs, OutputArgs,
    DESIGN_STUDY_COUPLING_DEFAULT,
};
use campaign::CampaignArgs;
use judging::JudgingArgs;
use settings::SettingsArgs;

/// Arguments of `tune`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("coupling", |a| coupling_with_default(a, DESIGN_STUDY_COUPLING_DEFAULT)))]
pub struct Args {
    #[command(flatten)]
    settings: SettingsArgs,
    #[command(flatten)]
    judging: JudgingArgs,
    /// Output directory for tune.csv, tune.png and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/tune")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    coupling: CouplingArgs,
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    campaign: CampaignArgs,
}

/// Runs the sweep; an error if it could recommend no setting.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    if let Some(file) = &args.campaign.campaign {
        let (model, output) = (&args.model, &args.output);
        let coupling = &args.coupling;
        return campaign::run(
            &args.campaign,
            file,
            coupling,
            model,
            output,
            &args.out,
            cancel,
        );
    }
    let config = args.coupling.apply(args.model.load()?);
    let spec = TuneSpec {
        settings: args.settings.planned()?,
        inputs: args.judging.inputs.clone(),
        criterion: args.judging.criterion,
        duration_s: args.judging.duration,
        harmonic_points: args.judging.harmonic_points as usize,
        bus: args.judging.bus.clone(),
    };
    check_inputs_reached(&spec, &config)?;
    let concluded = args.output.run_study(
        &args.out,
        ("tune", &config, road_coupling(&spec, &config)),
        |output, out| tune(&spec, &config, cancel, output, out),
        |_| RunEnd::stopped_early_if(cancel.interruption().map(|i| i.to_string())),
    )?;
    if !concluded {
        let out = args.out.display();
        return Err(format!("no setting recommended (outputs written to {out})").into());
    }
    Ok(())
}
