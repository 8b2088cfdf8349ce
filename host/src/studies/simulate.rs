//! The `simulate` study: the half-car, or the 1-DOF system, over one road input with each
//! damper, in-process, its table and files.

use std::io::Write;
use std::path::PathBuf;

use super::half_car_outputs::{
    streaming_trace, write_mdf4, write_outputs, LabelledRun, RunContext,
};
use super::half_car_run::{simulate_half_car_partial, PartialRun, PlantRun, RunError};
use super::one_dof_run::simulate_one_dof_partial;
use super::StudyError;
use crate::cancel::CancelToken;
use crate::config::{Config, Coupling, DamperKind};
use crate::coupling::integrator::SimError;
use crate::model::road::Scenario;
use crate::model::{HalfCar, Model, OneDof, Plant};
use crate::output::coupling_record::CouplingRecord;
use crate::output::output_dir::{OutputDir, WriteError};
use crate::output::trace::{Trace, WriterPriority};

/// What `simulate` runs: a vehicle model over one road input with each damper, in-process.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateSpec {
    /// Vehicle model: the half-car, or the 1-DOF system (whose base follows the road under the
    /// front wheel).
    pub model: Model,
    /// Road input.
    pub scenario: Scenario,
    /// Dampers to run, one after the other; two are compared side by side.
    pub dampers: Vec<DamperKind>,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Whether to write `run.mf4` too.
    pub mdf4: bool,
}

/// Runs `spec` with each damper, prints the table to `out`, writes the CSVs, metrics.json and
/// the plot into `output`. Once `cancel` is cancelled the run in progress stops; what was
/// recorded is written, marked as stopped early.
pub fn simulate(
    spec: &SimulateSpec,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<(), StudyError> {
    match spec.model {
        Model::HalfCar => simulate_model(
            spec,
            config,
            HalfCar::STRUT_NAMES,
            simulate_half_car_partial,
            cancel,
            output,
            out,
        ),
        Model::OneDof => simulate_model(
            spec,
            config,
            OneDof::STRUT_NAMES,
            simulate_one_dof_partial,
            cancel,
            output,
            out,
        ),
    }
}

/// One in-process run of a model with `S` struts: configuration, scenario, damper, duration,
/// the trace to record into, the cancel token.
type ModelRun<const S: usize> = fn(
    &Config,
    Scenario,
    DamperKind,
    f64,
    Trace<S>,
    &CancelToken,
) -> Result<PartialRun<(), S>, RunError>;

/// [`simulate`] for a model whose struts are `strut_names`, each damper's run made by `run`.
fn simulate_model<const S: usize>(
    spec: &SimulateSpec,
    config: &Config,
    strut_names: [&'static str; S],
    run: ModelRun<S>,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let mut runs: Vec<(DamperKind, PlantRun<S>, PathBuf, Option<String>)> = Vec::new();
    for &kind in &spec.dampers {
        if cancel.is_cancelled() {
            break;
        }
        let (trace, csv) = streaming_trace(
            output,
            spec.scenario,
            kind,
            strut_names,
            WriterPriority::Ordinary,
        )?;
        let partial = run(config, spec.scenario, kind, spec.duration_s, trace, cancel)?;
        if let Some(e) = partial.trace_error {
            return Err(WriteError::at(&csv, e).into());
        }
        let stopped_early = match partial.error {
            None => None,
            Some(e @ SimError::Interrupted { .. }) => Some(e.to_string()),
            Some(e) => return Err(e.into()),
        };
        runs.push((kind, partial.run, csv, stopped_early));
    }
    let labelled: Vec<LabelledRun<'_, (), S>> = runs
        .iter()
        .map(|(kind, run, csv, stopped_early)| LabelledRun {
            kind: *kind,
            run,
            bus: None,
            stopped_early: stopped_early.clone(),
            csv: csv.clone(),
        })
        .collect();
    for (kind, _, _, stopped_early) in &runs {
        if let Some(reason) = stopped_early {
            writeln!(
                out,
                "{} run stopped early: {reason}; its outputs hold what it recorded",
                kind.name()
            )?;
        }
    }
    let context = RunContext {
        config,
        model: spec.model,
        scenario: spec.scenario,
        duration_s: spec.duration_s,
        coupling: CouplingRecord::of(config, config.coupling_or(Coupling::Sampled)),
        damper_link: "in-process",
    };
    write_outputs(out, output, &context, &labelled)?;
    if spec.mdf4 {
        write_mdf4(out, output, &context, &labelled, None)?;
    }
    Ok(())
}
