//! `damper-host simulate`: the half-car over a road input with each damper, in-process.

use std::fs::File;
use std::io::BufWriter;
use std::io::Write;
use std::path::PathBuf;

use damper_host::metrics::Metrics;
use damper_host::params::DamperKind;
use damper_host::plot::{draw_panels, Panel, Series};
use damper_host::record::Trace;
use damper_host::report::{create_dir, metrics_table, write_json, WriteError};
use damper_host::road::Scenario;
use damper_host::simulate::{simulate_half_car, HalfCarRun, DEFAULT_DURATION_S};
use serde::Serialize;

use super::{parse_positive, parse_tuning_factor, CommandError, DamperChoice, ModelArgs};

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Road input.
    #[arg(long, value_enum, default_value = "half-round")]
    scenario: Scenario,
    /// Damper(s) to run; `both` prints them side by side with the change in %.
    #[arg(long, value_enum, default_value = "both")]
    damper: DamperChoice,
    /// Pressure-limiting tuning factor tf of the sequential damper (overrides the config file).
    #[arg(long, value_parser = parse_tuning_factor)]
    tf: Option<f64>,
    /// Simulated duration [s].
    #[arg(long, default_value_t = DEFAULT_DURATION_S, value_parser = parse_positive)]
    duration: f64,
    /// Output directory for CSV, PNG and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/simulate")]
    out: PathBuf,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(Serialize)]
struct MetricsFile<'a> {
    scenario: Scenario,
    duration_s: f64,
    tuning_factor: f64,
    exchange_period_s: f64,
    substeps_per_exchange: u32,
    runs: Vec<RunMetrics<'a>>,
}

#[derive(Serialize)]
struct RunMetrics<'a> {
    damper: DamperKind,
    metrics: &'a Metrics,
}

/// Runs the scenario with each damper, prints the table, writes the files.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let mut config = args.model.load()?;
    if let Some(tf) = args.tf {
        config.relief.tuning_factor = tf;
    }
    let kinds = args.damper.kinds();
    let runs = kinds
        .iter()
        .map(|&kind| simulate_half_car(&config, args.scenario, kind, args.duration))
        .collect::<Result<Vec<HalfCarRun>, _>>()?;

    let labels: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
    let metrics: Vec<&Metrics> = runs.iter().map(|r| &r.metrics).collect();
    writeln!(
        out,
        "half-car, {} input, {} s, tf = {}, exchange {} ms x {} RK4 sub-steps",
        args.scenario.name(),
        args.duration,
        config.relief.tuning_factor,
        config.numerics.exchange_period_s * 1e3,
        config.numerics.substeps_per_exchange
    )?;
    write!(out, "{}", metrics_table(&labels, &metrics))?;

    create_dir(&args.out)?;
    for (kind, run) in kinds.iter().zip(&runs) {
        let path = args
            .out
            .join(format!("{}-{}.csv", args.scenario.name(), kind.name()));
        let file = File::create(&path).map_err(|e| WriteError::at(&path, e))?;
        run.trace
            .write_csv(BufWriter::new(file))
            .map_err(|e| WriteError::at(&path, e))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    let json = args.out.join("metrics.json");
    write_json(
        &json,
        &MetricsFile {
            scenario: args.scenario,
            duration_s: args.duration,
            tuning_factor: config.relief.tuning_factor,
            exchange_period_s: config.numerics.exchange_period_s,
            substeps_per_exchange: config.numerics.substeps_per_exchange,
            runs: kinds
                .iter()
                .zip(&metrics)
                .map(|(&damper, metrics)| RunMetrics { damper, metrics })
                .collect(),
        },
    )?;
    writeln!(out, "wrote {}", json.display())?;
    let png = args.out.join(format!("{}.png", args.scenario.name()));
    match draw_panels(&png, &panels(&labels, &runs), "time [s]", false) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => eprintln!("warning: no plot: {err}"),
    }
    Ok(())
}

fn panels(labels: &[&str], runs: &[HalfCarRun]) -> Vec<Panel> {
    type Pick = fn(&damper_host::record::TraceRow<2>) -> f64;
    let panel = |title: &str, y_label: &str, pick: Pick| Panel {
        title: title.to_string(),
        y_label: y_label.to_string(),
        series: labels
            .iter()
            .zip(runs)
            .map(|(label, run)| series(label, &run.trace, pick))
            .collect(),
    };
    vec![
        panel("C.G. heave", "x [m]", |r| r.body.heave_m),
        panel("pitch", "theta [rad]", |r| r.body.pitch_rad),
        panel("C.G. acceleration", "x'' [m/s^2]", |r| {
            r.body.heave_accel_m_s2
        }),
        panel("front damper force", "F_D [N]", |r| r.damper_forces_n[0]),
        panel("rear damper force", "F_D [N]", |r| r.damper_forces_n[1]),
    ]
}

fn series(
    label: &str,
    trace: &Trace<2>,
    pick: fn(&damper_host::record::TraceRow<2>) -> f64,
) -> Series {
    Series {
        label: label.to_string(),
        points: trace.rows().iter().map(|r| (r.time_s, pick(r))).collect(),
    }
}
