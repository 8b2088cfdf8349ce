//! The solver comparison of `bench/run`: the six paper cases (three inputs x two dampers, 5 s)
//! under the continuous coupling at each of several tolerances, and under the sampled-data
//! coupling at its defaults, timed in-process; one JSON file per setting in the format of the
//! peers' (`bench/peers/`, `bench/scipy_continuous.py`) for `bench/fair.py`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::bench::stop_if_cancelled;
use super::half_car_run::{continuous_half_car_peaks, simulate_half_car_partial};
use super::StudyError;
use crate::cancel::CancelToken;
use crate::config::{Config, Coupling, DamperKind, SWEPT_RELATIVE_TOLERANCE_RANGE};
use crate::model::road::Scenario;
use crate::model::{HalfCar, Plant};
use crate::output::metrics::{Metrics, StrutMetrics};
use crate::output::output_dir::write_json;
use crate::output::trace::Trace;

/// Duration of each case [s].
pub const CASE_DURATION_S: f64 = 5.0;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverBenchSpec {
    /// Relative tolerances of the continuous coupling.
    pub relative_tolerances: Vec<f64>,
    /// Timed repetitions per case (the fastest is reported).
    pub repeat: u32,
}

/// One case's figures.
#[derive(Debug, Clone, Serialize)]
struct CaseFigure {
    scenario: &'static str,
    damper: &'static str,
    success: bool,
    wall_time_s: f64,
    rhs_evaluations: u64,
    /// Every peak of metrics.json, by its key there (a strut's as `struts.NAME.KEY`, the
    /// keys of `bench/scipy_continuous.py`).
    #[serde(flatten)]
    peaks: BTreeMap<String, f64>,
}

/// The peaks by the keys of [`CaseFigure::peaks`]: heave [m], pitch [rad] and C.G.
/// acceleration [m/s^2], and each strut's.
fn peak_figures(
    [heave_m, pitch_rad, accel_m_s2]: [f64; 3],
    struts: &[StrutMetrics],
) -> BTreeMap<String, f64> {
    let mut peaks = BTreeMap::from([
        ("peak_heave_m".to_string(), heave_m),
        ("peak_pitch_rad".to_string(), pitch_rad),
        ("peak_heave_accel_m_s2".to_string(), accel_m_s2),
    ]);
    for strut in struts {
        let name = strut.name;
        peaks.insert(
            format!("struts.{name}.peak_damper_force_n"),
            strut.peak_damper_force_n,
        );
        peaks.insert(
            format!("struts.{name}.peak_relative_velocity_m_s"),
            strut.peak_relative_velocity_m_s,
        );
    }
    peaks
}

/// One setting's figures over the six cases.
#[derive(Debug, Clone, Serialize)]
struct SettingFigures {
    tool: &'static str,
    method: &'static str,
    rtol: Option<f64>,
    atol: Option<f64>,
    runs: Vec<CaseFigure>,
}

/// Right-hand-side evaluations of a sampled-data run: four RK4 stages per sub-step.
fn sampled_evaluations(config: &Config) -> u64 {
    let exchanges = (CASE_DURATION_S / config.numerics.exchange_period_s).round() as u64;
    4 * exchanges * u64::from(config.numerics.substeps_per_exchange)
}

/// Measures every setting of `spec` on `config` and writes `ours_<method>_<rtol>.json` into
/// `directory`; the files' names are returned.
pub fn solver_bench(
    spec: &SolverBenchSpec,
    config: &Config,
    cancel: &CancelToken,
    directory: &Path,
) -> Result<Vec<String>, StudyError> {
    let mut written = Vec::new();
    for &rtol in &spec.relative_tolerances {
        let figures = continuous_figures(spec.repeat, config, rtol, cancel)?;
        let name = format!("ours_tsit5_{rtol:e}.json");
        write_json(&directory.join(&name), &figures)?;
        written.push(name);
    }
    let name = "ours_sampled-rk4.json".to_string();
    write_json(
        &directory.join(&name),
        &sampled_figures(spec.repeat, config, cancel)?,
    )?;
    written.push(name);
    Ok(written)
}

/// The six cases under the continuous coupling at `rtol`, peaks only, best of `repeat`.
fn continuous_figures(
    repeat: u32,
    config: &Config,
    rtol: f64,
    cancel: &CancelToken,
) -> Result<SettingFigures, StudyError> {
    let mut continuous = *config;
    continuous.numerics.coupling = Some(Coupling::Continuous);
    continuous.validate("bench")?;
    if !SWEPT_RELATIVE_TOLERANCE_RANGE.contains(&rtol) {
        return Err(StudyError::BenchTolerance(rtol));
    }
    // Set after validation: a swept tolerance may be looser than a run accepts (the CLI holds
    // it to SWEPT_RELATIVE_TOLERANCE_RANGE), since the bench measures its error.
    continuous.numerics.relative_tolerance = rtol;
    let tolerances = continuous.continuous_settings().tolerances;
    let runs = cases(|scenario, kind| {
        let mut best = f64::INFINITY;
        let mut last = None;
        for _ in 0..repeat {
            let start = Instant::now();
            let outcome =
                continuous_half_car_peaks(&continuous, scenario, kind, CASE_DURATION_S, cancel)?;
            best = best.min(start.elapsed().as_secs_f64());
            last = Some(outcome);
            stop_if_cancelled(cancel)?;
        }
        let (peaks, stats) = last.ok_or(StudyError::BenchRunFailed)?;
        Ok(CaseFigure {
            scenario: scenario.name(),
            damper: kind.name(),
            success: true,
            wall_time_s: best,
            rhs_evaluations: stats.rhs_evaluations,
            peaks: peak_figures(
                [peaks.heave_m, peaks.pitch_rad, peaks.heave_accel_m_s2],
                &peaks.strut_metrics(HalfCar::STRUT_NAMES),
            ),
        })
    })?;
    Ok(SettingFigures {
        tool: "ours",
        method: "tsit5",
        rtol: Some(tolerances.relative),
        atol: Some(tolerances.absolute),
        runs,
    })
}

/// The six cases under the sampled coupling at its defaults (whole runs: metrics and the
/// in-memory trace), best of `repeat`.
fn sampled_figures(
    repeat: u32,
    config: &Config,
    cancel: &CancelToken,
) -> Result<SettingFigures, StudyError> {
    let mut sampled = *config;
    sampled.numerics.coupling = Some(Coupling::Sampled);
    let runs = cases(|scenario, kind| {
        let mut best = f64::INFINITY;
        let mut last = None;
        for _ in 0..repeat {
            let trace = Trace::new(HalfCar::STRUT_NAMES);
            let start = Instant::now();
            let partial = simulate_half_car_partial(
                &sampled,
                scenario,
                kind,
                CASE_DURATION_S,
                trace,
                cancel,
            )?;
            best = best.min(start.elapsed().as_secs_f64());
            last = Some(partial);
            stop_if_cancelled(cancel)?;
        }
        let partial = last.ok_or(StudyError::BenchRunFailed)?;
        let evaluations = sampled_evaluations(&sampled);
        let success = partial.error.is_none();
        Ok(figure(
            scenario,
            kind,
            best,
            evaluations,
            success,
            &partial.run.metrics,
        ))
    })?;
    Ok(SettingFigures {
        tool: "ours",
        method: "sampled-rk4",
        rtol: None,
        atol: None,
        runs,
    })
}

/// `run` over the six cases, in the peers' order (scenario, then damper).
fn cases(
    mut run: impl FnMut(Scenario, DamperKind) -> Result<CaseFigure, StudyError>,
) -> Result<Vec<CaseFigure>, StudyError> {
    let mut figures = Vec::new();
    for scenario in Scenario::ALL {
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            figures.push(run(scenario, kind)?);
        }
    }
    Ok(figures)
}

fn figure(
    scenario: Scenario,
    kind: DamperKind,
    wall_time_s: f64,
    rhs_evaluations: u64,
    success: bool,
    metrics: &Metrics,
) -> CaseFigure {
    CaseFigure {
        scenario: scenario.name(),
        damper: kind.name(),
        success,
        wall_time_s,
        rhs_evaluations,
        peaks: peak_figures(
            [
                metrics.peak_heave_m,
                metrics.peak_pitch_rad,
                metrics.peak_heave_accel_m_s2,
            ],
            &metrics.struts,
        ),
    }
}
