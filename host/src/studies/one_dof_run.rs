//! The 1-DOF system of docs/design.md §3.2 over one of the road inputs: its base follows the
//! road under the front wheel (there is no tyre), both dampers as the half-car's runs have them,
//! in-process under the sampled coupling.

use super::half_car_run::{run_plant_traced, PartialRun, RunError};
use crate::cancel::CancelToken;
use crate::config::{Config, Coupling, DamperKind};
use crate::coupling::DirectLink;
use crate::model::road::Scenario;
use crate::model::OneDof;
use crate::output::trace::Trace;

/// The 1-DOF plant of a scenario: the config's `one_dof` mass and spring over the road under
/// the front wheel (a random road's generation stops on `cancel`: see [`Config::road_input`]).
pub fn one_dof(config: &Config, scenario: Scenario, cancel: &CancelToken) -> OneDof {
    OneDof {
        params: config.one_dof,
        base: config.road_input(scenario, cancel),
    }
}

/// Runs the 1-DOF system from rest over `scenario` for `duration_s` with a strut of `kind`
/// (its relief pressure from the 1-DOF's spring), recording into `trace`, stopping once
/// `cancel` is cancelled; a run that stops early is returned with its reason. The
/// continuous coupling is refused ([`RunError::OneDofContinuous`]).
pub fn simulate_one_dof_partial(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    trace: Trace<1>,
    cancel: &CancelToken,
) -> Result<PartialRun<(), 1>, RunError> {
    if config.coupling_or(Coupling::Sampled) == Coupling::Continuous {
        return Err(RunError::OneDofContinuous);
    }
    let strut = config.strut_config(kind, config.one_dof.spring_n_per_m);
    let link = DirectLink::new(&[strut], config.numerics.exchange_period_s)
        .map_err(RunError::Damper)?;
    let plant = one_dof(config, scenario, cancel);
    let final_heave_m = plant.base.final_height_m();
    let partial = run_plant_traced(config, &plant, final_heave_m, link, duration_s, trace, cancel);
    Ok(PartialRun {
        run: partial.run,
        link: (),
        error: partial.error,
        trace_error: partial.trace_error,
    })
}
