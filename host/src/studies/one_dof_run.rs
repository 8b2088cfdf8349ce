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
    let link =
        DirectLink::new(&[strut], config.numerics.exchange_period_s).map_err(RunError::Damper)?;
    let plant = one_dof(config, scenario, cancel);
    Ok(run_plant_traced(config, &plant, link, duration_s, trace, cancel).without_link())
}

#[cfg(test)]
mod tests {
    use damper_firmware::Strut;

    use super::*;
    use crate::model::HalfCar;
    use crate::model::Plant;
    use crate::studies::half_car_run::simulate_half_car;

    fn one_dof_run(config: &Config, kind: DamperKind) -> PartialRun<(), 1> {
        let trace = Trace::new(OneDof::STRUT_NAMES);
        let never = CancelToken::new();
        let run = simulate_one_dof_partial(config, Scenario::HalfRound, kind, 2.0, trace, &never)
            .unwrap();
        assert!(run.error.is_none() && run.trace_error.is_none());
        run
    }

    #[test]
    fn the_sequential_dampers_orifice_force_stays_at_the_one_dof_relief_cap() {
        let config = Config::default();
        let strut_config =
            config.strut_config(DamperKind::Sequential, config.one_dof.spring_n_per_m);
        let strut = Strut::new(&strut_config).unwrap();
        let cap_n =
            f64::from(strut_config.relief_pressure_pa * strut_config.geometry.effective_area_m2());
        let run = one_dof_run(&config, DamperKind::Sequential);
        let mut largest_orifice_n: f64 = 0.0;
        for row in run.run.trace.rows() {
            let [motion] = row.motions;
            let (gas_n, _) = strut.gas_force_n(motion.relative_displacement_m as f32);
            largest_orifice_n =
                largest_orifice_n.max((row.damper_forces_n[0] - f64::from(gas_n)).abs());
        }
        // The obstacle drives the orifice to the cap (245.8 N at tf = 1), never past it.
        assert!(
            largest_orifice_n <= cap_n * (1.0 + 1e-6),
            "{largest_orifice_n} N > cap {cap_n} N"
        );
        assert!(
            largest_orifice_n >= cap_n * (1.0 - 1e-6),
            "{largest_orifice_n} N never reached cap {cap_n} N"
        );
        let constant = one_dof_run(&config, DamperKind::Constant);
        let peak = |r: &PartialRun<(), 1>| r.run.metrics.struts[0].peak_damper_force_n;
        assert!(
            peak(&constant) > 10.0 * peak(&run),
            "the constant orifice is not capped"
        );
    }

    #[test]
    fn the_one_dof_response_is_not_the_half_cars() {
        let config = Config::default();
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            let one_dof = one_dof_run(&config, kind).run.metrics;
            let half_car = simulate_half_car(&config, Scenario::HalfRound, kind, 2.0)
                .unwrap()
                .metrics;
            assert_eq!(one_dof.struts.len(), 1);
            assert_eq!(half_car.struts.len(), HalfCar::STRUT_NAMES.len());
            assert_eq!(one_dof.peak_pitch_rad, 0.0);
            let ratio = one_dof.peak_heave_m / half_car.peak_heave_m;
            assert!(
                !(0.9..1.1).contains(&ratio),
                "{kind:?}: heave peaks {ratio} apart"
            );
        }
    }

    #[test]
    fn the_continuous_coupling_is_refused() {
        let mut config = Config::default();
        config.numerics.coupling = Some(Coupling::Continuous);
        let trace = Trace::new(OneDof::STRUT_NAMES);
        let never = CancelToken::new();
        let refused = simulate_one_dof_partial(
            &config,
            Scenario::HalfRound,
            DamperKind::Sequential,
            1.0,
            trace,
            &never,
        );
        assert!(matches!(refused, Err(RunError::OneDofContinuous)));
    }
}
