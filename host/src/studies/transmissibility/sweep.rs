//! The `transmissibility` study: sweeps of the steady-state displacement transmissibility over
//! frequency, one series per damper (and per tuning factor), written as CSV, JSON and a plot.

use std::io::Write;
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::SVector;
use rayon::prelude::*;
use serde::Serialize;

use super::{
    half_car_point, log_frequencies, one_dof_point_cancellable, Model, Point, PointOutcome,
    SteadyState, SweepDamper,
};
use crate::cancel::CancelToken;
use crate::config::{Config, DamperKind, ReliefSetting};
use crate::files::output::create_new;
use crate::output::output_dir::{write_json, OutputDir, WriteError};
use crate::output::plot::{draw_panels, Panel, Series};
use crate::studies::StudyError;
use crate::warning::warn;

/// Where each point of a sweep starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// Every point from rest (points run in parallel).
    Rest,
    /// Each point from the final state of the next lower frequency (sweep up).
    Up,
    /// Each point from the final state of the next higher frequency (sweep down).
    Down,
}

/// What `transmissibility` sweeps.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// Vehicle model.
    pub model: Model,
    /// Dampers to sweep; the sequential one once per tuning factor.
    pub dampers: Vec<DamperKind>,
    /// Tuning factors of the sequential damper (empty: the configuration's).
    pub tuning_factors: Vec<f64>,
    /// Lowest frequency [Hz].
    pub from_hz: f64,
    /// Highest frequency [Hz].
    pub to_hz: f64,
    /// Number of frequencies, log-spaced.
    pub points: usize,
    /// Initial state of each point.
    pub start: Start,
}

#[derive(Debug, Clone, Serialize)]
struct SweepPoint {
    frequency_hz: f64,
    #[serde(flatten)]
    outcome: PointOutcome,
}

#[derive(Debug, Clone, Serialize)]
struct SweepSeries {
    label: String,
    damper: DamperKind,
    /// The tuning factor that set the relief pressure (`null` for the constant damper, or
    /// when the configuration's fixed `relief_pressure_pa` did).
    tuning_factor: Option<f64>,
    /// The relief pressure [Pa] of each strut of the model (1-DOF: one; half-car: front,
    /// rear); empty for the constant damper.
    relief_pressure_pa: Vec<f64>,
    points: Vec<SweepPoint>,
}

/// metrics.json of a sweep.
#[derive(Serialize)]
struct SweepFile<'a> {
    model: Model,
    start: Start,
    relative_tolerance: f64,
    stable_periods: u32,
    /// Why the sweep stopped before every point was done (`null` if it did not); `series` then
    /// hold the finished points only.
    stopped_early: Option<String>,
    points_planned: usize,
    series: &'a [SweepSeries],
}

/// Runs the sweeps of `spec`, writes CSV, PNG and metrics.json into `output` and a summary to
/// `out`. Once `cancel` is cancelled the points in progress stop; the finished ones are
/// written, marked as stopped early.
pub fn sweep(
    spec: &SweepSpec,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let jobs = jobs(spec, config);
    let frequencies = log_frequencies(spec.from_hz, spec.to_hz, spec.points);
    let settings = SteadyState::default();
    let progress = ProgressBar::new((jobs.len() * frequencies.len()) as u64);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} points {elapsed_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let series: Vec<SweepSeries> = jobs
        .par_iter()
        .map(|(label, kind, relief)| {
            let config = match relief {
                Some(setting) => config.with_relief(*setting),
                None => *config,
            };
            let sweep = Sweep {
                spec,
                frequencies: &frequencies,
                settings: &settings,
                progress: &progress,
                cancel,
            };
            let points = sweep.run(&config, *kind)?;
            Ok(SweepSeries {
                label: label.clone(),
                damper: *kind,
                tuning_factor: match relief {
                    Some(ReliefSetting::TuningFactor(tf)) => Some(*tf),
                    _ => None,
                },
                relief_pressure_pa: match relief {
                    Some(_) => config.relief_pressures_pa_of(spec.model),
                    None => Vec::new(),
                },
                points,
            })
        })
        .collect::<Result<_, damper_firmware::ConfigError>>()?;
    progress.finish_and_clear();
    let file = SweepFile {
        model: spec.model,
        start: spec.start,
        relative_tolerance: settings.relative_tolerance,
        stable_periods: settings.stable_periods,
        stopped_early: cancel.interruption().map(|reason| reason.to_string()),
        points_planned: jobs.len() * frequencies.len(),
        series: &series,
    };
    write_files(output, out, &file)?;
    print_summary(out, &series)
}

/// The series to sweep: their labels, dampers and relief settings. Without `--tf` the
/// sequential damper runs at the configuration's own setting (its fixed relief pressure, if
/// it has one, else its tf).
fn jobs(spec: &SweepSpec, config: &Config) -> Vec<(String, DamperKind, Option<ReliefSetting>)> {
    let settings: Vec<ReliefSetting> = if spec.tuning_factors.is_empty() {
        vec![config.relief_setting()]
    } else {
        spec.tuning_factors
            .iter()
            .map(|&tf| ReliefSetting::TuningFactor(tf))
            .collect()
    };
    let mut jobs = Vec::new();
    for &kind in &spec.dampers {
        match kind {
            DamperKind::Constant => jobs.push(("constant".into(), kind, None)),
            DamperKind::Sequential => {
                for &setting in &settings {
                    let label = format!("sequential {}", setting.describe().replace(" = ", "="));
                    jobs.push((label, kind, Some(setting)));
                }
            }
        }
    }
    jobs
}

/// transmissibility.csv, metrics.json and transmissibility.png.
fn write_files(
    output: &mut OutputDir,
    out: &mut impl Write,
    file: &SweepFile<'_>,
) -> Result<(), StudyError> {
    let csv_path = output.file("transmissibility.csv")?;
    write_csv(&csv_path, file.series)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let json = output.file("metrics.json")?;
    write_json(&json, file)?;
    writeln!(out, "wrote {}", json.display())?;
    if let Some(reason) = &file.stopped_early {
        let finished: usize = file.series.iter().map(|s| s.points.len()).sum();
        writeln!(
            out,
            "stopped early: {reason} after {finished} of {} points; the outputs \
             hold the finished points",
            file.points_planned
        )?;
    }
    let png = output.file("transmissibility.png")?;
    let panel = Panel {
        title: format!("displacement transmissibility ({})", file.model.name()),
        x_label: None,
        y_label: "|x| / X_r [-]".into(),
        series: file
            .series
            .iter()
            .map(|s| Series {
                label: s.label.clone(),
                points: s
                    .points
                    .iter()
                    .filter_map(|p| p.outcome.transmissibility().map(|t| (p.frequency_hz, t)))
                    .collect(),
            })
            .collect(),
    };
    match draw_panels(&png, &[panel], "frequency [Hz]", true) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no plot: {err}")),
    }
    Ok(())
}

/// One line per series: its peak and how many points had no bounded periodic state.
fn print_summary(out: &mut impl Write, series: &[SweepSeries]) -> Result<(), StudyError> {
    for s in series {
        let not_periodic = s
            .points
            .iter()
            .filter(|p| p.outcome.transmissibility().is_none())
            .count();
        let peak = s
            .points
            .iter()
            .filter_map(|p| p.outcome.transmissibility().map(|t| (t, p.frequency_hz)))
            .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
        writeln!(
            out,
            "{:<22} peak {:.3} at {:.3} Hz; {} of {} points without a bounded periodic state",
            s.label,
            peak.0,
            peak.1,
            not_periodic,
            s.points.len()
        )?;
    }
    Ok(())
}

/// One damper's sweep over the frequencies.
struct Sweep<'a> {
    spec: &'a SweepSpec,
    frequencies: &'a [f64],
    settings: &'a SteadyState,
    progress: &'a ProgressBar,
    cancel: &'a CancelToken,
}

impl Sweep<'_> {
    /// The finished points of the sweep of `kind` (all of them unless cancelled).
    fn run(
        &self,
        config: &Config,
        kind: DamperKind,
    ) -> Result<Vec<SweepPoint>, damper_firmware::ConfigError> {
        let damper = SweepDamper::Strut(kind);
        let (settings, cancel) = (self.settings, self.cancel);
        match self.spec.model {
            Model::OneDof => self.points(|f, state| {
                one_dof_point_cancellable(config, damper, f, state, settings, cancel)
            }),
            Model::HalfCar => {
                self.points(|f, state| half_car_point(config, damper, f, state, settings, cancel))
            }
        }
    }

    /// Runs every frequency from rest in parallel, or in order carrying the state along;
    /// points interrupted by the cancellation are left out.
    fn points<const D: usize>(
        &self,
        point: impl Fn(f64, SVector<f64, D>) -> Result<Point<D>, damper_firmware::ConfigError> + Sync,
    ) -> Result<Vec<SweepPoint>, damper_firmware::ConfigError> {
        let finish = |p: Point<D>| {
            self.progress.inc(1);
            SweepPoint {
                frequency_hz: p.frequency_hz,
                outcome: p.outcome,
            }
        };
        let continued = |order: &mut dyn Iterator<Item = &f64>| {
            let mut state = SVector::zeros();
            let mut points = Vec::new();
            for &f in order {
                let p = point(f, state)?;
                if matches!(p.outcome, PointOutcome::Interrupted { .. }) {
                    break;
                }
                state = p.final_state;
                points.push(finish(p));
            }
            Ok(points)
        };
        match self.spec.start {
            Start::Rest => {
                let points: Vec<Point<D>> = self
                    .frequencies
                    .par_iter()
                    .map(|&f| point(f, SVector::zeros()))
                    .collect::<Result<_, _>>()?;
                Ok(points
                    .into_iter()
                    .filter(|p| !matches!(p.outcome, PointOutcome::Interrupted { .. }))
                    .map(finish)
                    .collect())
            }
            Start::Up => continued(&mut self.frequencies.iter()),
            Start::Down => {
                let mut points: Vec<SweepPoint> = continued(&mut self.frequencies.iter().rev())?;
                points.reverse();
                Ok(points)
            }
        }
    }
}

fn write_csv(path: &Path, series: &[SweepSeries]) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_writer(create_new(path)?);
    csv.write_record([
        "series",
        "frequency_hz",
        "transmissibility",
        "outcome",
        "periods",
    ])
    .map_err(|e| WriteError::at(path, e))?;
    for s in series {
        for p in &s.points {
            let (t, outcome, periods) = match &p.outcome {
                PointOutcome::Periodic {
                    transmissibility,
                    periods,
                } => (
                    format!("{transmissibility:.6}"),
                    "periodic",
                    periods.to_string(),
                ),
                PointOutcome::NotPeriodic { periods, .. } => {
                    (String::new(), "not-periodic", periods.to_string())
                }
                PointOutcome::Unbounded { .. } => (String::new(), "unbounded", String::new()),
                PointOutcome::Interrupted { periods, .. } => {
                    (String::new(), "interrupted", periods.to_string())
                }
            };
            csv.write_record([
                s.label.as_str(),
                &format!("{:.6}", p.frequency_hz),
                &t,
                outcome,
                &periods,
            ])
            .map_err(|e| WriteError::at(path, e))?;
        }
    }
    csv.flush().map_err(|e| WriteError::at(path, e))
}
