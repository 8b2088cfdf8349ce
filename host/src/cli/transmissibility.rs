//! `damper-host transmissibility`: steady-state displacement transmissibility sweeps.

use std::io::Write;
use std::path::PathBuf;

use damper_host::cancel::CancelToken;
use damper_host::config::{Config, DamperKind};
use damper_host::output::output_dir::{write_json, OutputDir, WriteError};
use damper_host::output::plot::{draw_panels, Panel, Series};
use damper_host::studies::transmissibility::{
    half_car_point, log_frequencies, one_dof_point_cancellable, Model, Point, PointOutcome,
    SteadyState, SweepDamper,
};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::SVector;
use rayon::prelude::*;
use serde::Serialize;

use super::{
    finish_output, parse_positive, parse_tuning_factor, CommandError, DamperChoice, ModelArgs,
    OutputArgs,
};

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

/// Arguments of `transmissibility`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle model.
    #[arg(long, value_enum, default_value = "1dof")]
    model: Model,
    /// Damper(s) to sweep.
    #[arg(long, value_enum, default_value = "both")]
    damper: DamperChoice,
    /// Tuning factor(s) tf of the sequential damper, comma-separated (e.g. 0.5,1,1.5).
    #[arg(long, value_delimiter = ',', value_parser = parse_tuning_factor)]
    tf: Vec<f64>,
    /// Lowest frequency [Hz].
    #[arg(long, default_value_t = 0.1, value_parser = parse_positive)]
    from: f64,
    /// Highest frequency [Hz].
    #[arg(long, default_value_t = 10.0, value_parser = parse_positive)]
    to: f64,
    /// Number of frequencies, log-spaced.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    points: u32,
    /// Initial state of each point: rest, or continuation up/down in frequency.
    #[arg(long, value_enum, default_value = "rest")]
    start: Start,
    /// Output directory for CSV, PNG and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/transmissibility")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model_args: ModelArgs,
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
    tuning_factor: Option<f64>,
    points: Vec<SweepPoint>,
}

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

/// Runs the sweep(s), writes CSV, PNG and metrics.json. Once `cancel` is cancelled the points in
/// progress stop; the finished ones are written, marked as stopped early.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    if args.from >= args.to && args.points > 1 {
        return Err(format!("--from ({}) must be below --to ({})", args.from, args.to).into());
    }
    let config = args.model_args.load()?;
    let mut output = args.output.prepare(&args.out, "transmissibility")?;
    let result = sweep_into(args, &config, cancel, &mut output);
    finish_output(output, result, cancel.interruption().map(|i| i.to_string()))
}

/// The sweeps, written into `output`.
fn sweep_into(
    args: &Args,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let tfs = if args.tf.is_empty() {
        vec![config.relief.tuning_factor]
    } else {
        args.tf.clone()
    };
    let mut jobs: Vec<(String, DamperKind, Option<f64>)> = Vec::new();
    for kind in args.damper.kinds() {
        match kind {
            DamperKind::Constant => jobs.push(("constant".into(), kind, None)),
            DamperKind::Sequential => {
                for &tf in &tfs {
                    jobs.push((format!("sequential tf={tf}"), kind, Some(tf)));
                }
            }
        }
    }
    let frequencies = log_frequencies(args.from, args.to, args.points as usize);
    let settings = SteadyState::default();
    let progress = ProgressBar::new((jobs.len() * frequencies.len()) as u64);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} points {elapsed_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let series: Vec<SweepSeries> = jobs
        .par_iter()
        .map(|(label, kind, tf)| {
            let config = match tf {
                Some(tf) => config.with_tuning_factor(*tf),
                None => *config,
            };
            let sweep = Sweep {
                args,
                frequencies: &frequencies,
                settings: &settings,
                progress: &progress,
                cancel,
            };
            let points = sweep.run(&config, *kind)?;
            Ok(SweepSeries {
                label: label.clone(),
                damper: *kind,
                tuning_factor: *tf,
                points,
            })
        })
        .collect::<Result<_, damper_firmware::ConfigError>>()?;
    progress.finish_and_clear();
    let stopped_early = cancel.interruption();
    let points_planned = jobs.len() * frequencies.len();

    let csv_path = output.file("transmissibility.csv")?;
    write_csv(&csv_path, &series)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let json = output.file("metrics.json")?;
    write_json(
        &json,
        &SweepFile {
            model: args.model,
            start: args.start,
            relative_tolerance: settings.relative_tolerance,
            stable_periods: settings.stable_periods,
            stopped_early: stopped_early.map(|reason| reason.to_string()),
            points_planned,
            series: &series,
        },
    )?;
    writeln!(out, "wrote {}", json.display())?;
    if let Some(reason) = stopped_early {
        let finished: usize = series.iter().map(|s| s.points.len()).sum();
        writeln!(
            out,
            "stopped early: {reason} after {finished} of {points_planned} points; the outputs \
             hold the finished points"
        )?;
    }
    let png = output.file("transmissibility.png")?;
    let panel = Panel {
        title: format!("displacement transmissibility ({:?})", args.model),
        y_label: "|x| / X_r [-]".into(),
        series: series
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
        Err(err) => eprintln!("warning: no plot: {err}"),
    }
    for s in &series {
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
    args: &'a Args,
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
        match self.args.model {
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
        match self.args.start {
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

fn write_csv(path: &std::path::Path, series: &[SweepSeries]) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_path(path).map_err(|e| WriteError::at(path, e))?;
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
