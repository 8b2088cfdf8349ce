//! What `simulate` and `run` print and write for their runs (the half-car's, or `simulate`'s
//! 1-DOF): the metrics table, one CSV per damper, `metrics.json` and the PNG plot.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use super::half_car_run::PlantRun;
use crate::config::{Config, DamperKind};
use crate::files::output::create_new;
use crate::model::road::Scenario;
use crate::model::Model;
use crate::output::coupling_record::CouplingRecord;
use crate::output::metrics::Metrics;
use crate::output::output_dir::{write_json, OutputDir, WriteError};
use crate::output::plot::{draw_panels, Panel, Series};
use crate::output::run_mdf4::{write_run_mdf4, TraceCsv, TrafficLog};
use crate::output::tables::{metrics_table, Column};
use crate::output::trace::{Trace, TraceRow, WriterPriority};
use serde::Serialize;

use super::StudyError;
use crate::warning::warn;

#[derive(Serialize)]
struct MetricsFile<'a, E: Serialize> {
    model: Model,
    scenario: Scenario,
    duration_s: f64,
    tuning_factor: f64,
    /// The sequential damper's relief pressure (P12)_0 [Pa] per strut: the half-car's front
    /// and rear, the 1-DOF's one.
    relief_pressure_pa: Vec<f64>,
    coupling: CouplingRecord,
    damper_link: &'a str,
    runs: Vec<RunMetrics<'a, E>>,
}

#[derive(Serialize)]
struct RunMetrics<'a, E: Serialize> {
    damper: DamperKind,
    metrics: &'a Metrics,
    #[serde(skip_serializing_if = "Option::is_none")]
    stopped_early: Option<&'a str>,
    /// Why the run has no response to measure: it ended before the road input reached the
    /// front wheel (its settling times are `null` for that reason).
    #[serde(skip_serializing_if = "Option::is_none")]
    input_not_reached: Option<String>,
    /// Metrics that came out NaN or infinite (written as `null`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    not_finite: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bus: Option<&'a E>,
}

/// One run of a damper kind (a plant with `S` struts), with optional bus statistics for
/// metrics.json.
#[derive(Debug)]
pub struct LabelledRun<'a, E, const S: usize = 2> {
    /// Damper kind.
    pub kind: DamperKind,
    /// The run.
    pub run: &'a PlantRun<S>,
    /// Bus statistics, for `run`.
    pub bus: Option<&'a E>,
    /// Why an in-process run stopped before its end (e.g. "interrupted by SIGTERM at t = 1.2
    /// s"); `run` records it in its bus statistics instead.
    pub stopped_early: Option<String>,
    /// Where its time series was streamed.
    pub csv: PathBuf,
}

/// A trace of the struts `strut_names` that streams the time series of `kind` on `scenario`
/// into `output` as it runs, its writer thread at `priority` (idle for a loop paced in real
/// time).
pub fn streaming_trace<const S: usize>(
    output: &mut OutputDir,
    scenario: Scenario,
    kind: DamperKind,
    strut_names: [&'static str; S],
    priority: WriterPriority,
) -> Result<(Trace<S>, PathBuf), StudyError> {
    let path = output.file(&format!("{}-{}.csv", scenario.name(), kind.name()))?;
    let file = create_new(&path)?;
    let trace = Trace::streaming(strut_names, Box::new(BufWriter::new(file)), priority)
        .map_err(|e| WriteError::at(&path, e))?;
    Ok((trace, path))
}

/// Why `run` has no response to measure, if it ended before the road input reached the front
/// wheel (at l_i / V).
fn input_not_reached<const S: usize>(config: &Config, run: &PlantRun<S>) -> Option<String> {
    let reached_at_s = config.road.initial_distance_m / config.road.speed_m_s;
    let ended_at_s = run.trace.rows().last().map_or(0.0, |r| r.time_s);
    (ended_at_s <= reached_at_s).then(|| {
        format!(
            "the run ended at t = {ended_at_s:.4} s, before the road input reached the front \
             wheel at t = {reached_at_s:.4} s (l_i / V): no response, no settling time"
        )
    })
}

/// What every run of a command shares, for its table header and metrics.json.
#[derive(Debug, Clone, Copy)]
pub struct RunContext<'a> {
    /// The configuration in effect.
    pub config: &'a Config,
    /// The vehicle model run.
    pub model: Model,
    /// Road input.
    pub scenario: Scenario,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// How the plant and the dampers were coupled, with its settings.
    pub coupling: CouplingRecord,
    /// Where the dampers ran ("in-process", "SocketCAN vcan0, lockstep", ...).
    pub damper_link: &'a str,
}

/// Prints the table and writes metrics.json and the PNG into `output` (the CSVs were streamed
/// there during the runs).
pub fn write_outputs<E: Serialize, const S: usize>(
    out: &mut impl Write,
    output: &mut OutputDir,
    context: &RunContext<'_>,
    runs: &[LabelledRun<'_, E, S>],
) -> Result<(), StudyError> {
    let not_reached: Vec<Option<String>> = runs
        .iter()
        .map(|r| input_not_reached(context.config, r.run))
        .collect();
    print_table(out, context, runs, &not_reached)?;
    for run in runs {
        writeln!(out, "wrote {}", run.csv.display())?;
    }
    let RunContext {
        config,
        model,
        scenario,
        duration_s,
        coupling,
        damper_link,
    } = *context;
    let json = output.file("metrics.json")?;
    write_json(
        &json,
        &MetricsFile {
            model,
            scenario,
            duration_s,
            tuning_factor: config.relief.tuning_factor,
            relief_pressure_pa: config.relief_pressures_pa_of(model),
            coupling,
            damper_link,
            runs: runs
                .iter()
                .zip(not_reached)
                .map(|(r, input_not_reached)| RunMetrics {
                    damper: r.kind,
                    metrics: &r.run.metrics,
                    stopped_early: r.stopped_early.as_deref(),
                    input_not_reached,
                    not_finite: r.run.metrics.non_finite_keys(),
                    bus: r.bus,
                })
                .collect(),
        },
    )?;
    writeln!(out, "wrote {}", json.display())?;
    let png = output.file(&format!("{}.png", scenario.name()))?;
    let labels: Vec<&str> = runs.iter().map(|r| r.kind.name()).collect();
    let traces: Vec<&PlantRun<S>> = runs.iter().map(|r| r.run).collect();
    let case = format!(
        "{} input, {}",
        scenario.name(),
        config.relief_setting().describe()
    );
    match draw_panels(
        &png,
        &panels(model, &labels, &traces, &case),
        "time [s]",
        false,
    ) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no plot: {err}")),
    }
    Ok(())
}

/// The header line, the metrics table and a warning for each run that did not reach the
/// input or has metrics that are not finite.
fn print_table<E, const S: usize>(
    out: &mut impl Write,
    context: &RunContext<'_>,
    runs: &[LabelledRun<'_, E, S>],
    not_reached: &[Option<String>],
) -> Result<(), StudyError> {
    let config = context.config;
    let columns: Vec<Column<'_>> = runs
        .iter()
        .zip(not_reached)
        .map(|(r, not_reached)| Column {
            label: r.kind.name(),
            metrics: &r.run.metrics,
            input_reached: not_reached.is_none(),
        })
        .collect();
    writeln!(
        out,
        "{}, {} input, {} s, {}, {}, dampers {}",
        context.model.label(),
        context.scenario.name(),
        context.duration_s,
        config.relief_setting().describe(),
        context.coupling.summary(),
        context.damper_link
    )?;
    write!(out, "{}", metrics_table(&columns))?;
    for (run, not_reached) in runs.iter().zip(not_reached) {
        if let Some(reason) = not_reached {
            writeln!(out, "warning: {} run: {reason}", run.kind.name())?;
        }
        let not_finite = run.run.metrics.non_finite_keys();
        if !not_finite.is_empty() {
            writeln!(
                out,
                "warning: {} run: not finite (null in metrics.json): {}",
                run.kind.name(),
                not_finite.join(", ")
            )?;
        }
    }
    Ok(())
}

/// Writes `run.mf4` into `output` from the runs' CSVs and, for a bus run, its traffic log
/// (see [`crate::output::run_mdf4`]), and says so on `out`.
pub fn write_mdf4<E, const S: usize>(
    out: &mut impl Write,
    output: &mut OutputDir,
    context: &RunContext<'_>,
    runs: &[LabelledRun<'_, E, S>],
    traffic: Option<TrafficLog<'_>>,
) -> Result<(), StudyError> {
    let names: Vec<String> = runs
        .iter()
        .map(|r| format!("{}-{}", context.scenario.name(), r.kind.name()))
        .collect();
    let traces: Vec<TraceCsv<'_>> = names
        .iter()
        .zip(runs)
        .map(|(name, r)| TraceCsv { name, path: &r.csv })
        .collect();
    let comment = format!(
        "{}, {} input, {} s, {}, dampers {}",
        context.model.label(),
        context.scenario.name(),
        context.duration_s,
        context.coupling.summary(),
        context.damper_link
    );
    let path = write_run_mdf4(output, &traces, traffic, &comment)?;
    writeln!(out, "wrote {}", path.display())?;
    Ok(())
}

/// The plot's panels: the body's heave (and pitch, for the half-car), its acceleration, and
/// each strut's damper force; each title followed by `case` (input and setting).
fn panels<const S: usize>(
    model: Model,
    labels: &[&str],
    runs: &[&PlantRun<S>],
    case: &str,
) -> Vec<Panel> {
    let panel = |title: &str, y_label: &str, pick: &dyn Fn(&TraceRow<S>) -> f64| Panel {
        title: format!("{title}: {case}"),
        x_label: None,
        y_label: y_label.to_string(),
        series: labels
            .iter()
            .zip(runs)
            .map(|(label, run)| Series {
                label: label.to_string(),
                points: run
                    .trace
                    .rows()
                    .iter()
                    .map(|r| (r.time_s, pick(r)))
                    .collect(),
            })
            .collect(),
    };
    let mut panels = vec![panel("C.G. heave", "x [m]", &|r| r.body.heave_m)];
    if model == Model::HalfCar {
        panels.push(panel("pitch", "theta [rad]", &|r| r.body.pitch_rad));
    }
    panels.push(panel("C.G. acceleration", "x'' [m/s^2]", &|r| {
        r.body.heave_accel_m_s2
    }));
    let strut_names = runs
        .first()
        .map_or(Vec::new(), |r| r.trace.strut_names().to_vec());
    for (i, name) in strut_names.iter().enumerate() {
        panels.push(panel(&format!("{name} damper force"), "F_D [N]", &|r| {
            r.damper_forces_n.get(i).copied().unwrap_or(0.0)
        }));
    }
    panels
}
