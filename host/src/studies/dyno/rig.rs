//! The `dyno` study: sinusoidal relative motion into one strut, in-process or against a node on
//! a bus, each damper in turn; the force loops and peaks as CSV, JSON, a table and a plot.

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use damper_firmware::StrutConfig;
use damper_protocol::frame::motion::{RELATIVE_DISPLACEMENT, RELATIVE_VELOCITY};
use damper_protocol::scaling::SignedField;
use damper_protocol::NodeId;
use serde::Serialize;

use super::{drive, peaks, DynoPeak, DynoSample};
use crate::cancel::CancelToken;
use crate::config::{Config, DamperKind};
use crate::coupling::bus::exchange_period::ExchangePeriod;
use crate::coupling::bus::param_client::ParamClient;
use crate::coupling::bus::{BusChoice, BusLink, Pacing, Transport};
use crate::coupling::{DamperLink, DirectLink};
use crate::files::output::create_new;
use crate::output::output_dir::{write_json, OutputDir, WriteError};
use crate::output::plot::{draw_panels, Panel, Series};
use crate::output::tables::shortened_number;
use crate::studies::StudyError;
use crate::warning::warn;

/// What `dyno` drives.
#[derive(Debug, Clone, PartialEq)]
pub struct DynoSpec {
    /// The bus with the node on it; `None`: the firmware core called in-process.
    pub bus: Option<BusChoice>,
    /// The node driven (front or rear); also picks the axle spring for the relief pressure.
    pub node: NodeId,
    /// Displacement amplitude [m].
    pub amplitude_m: f64,
    /// Frequencies [Hz], in order.
    pub frequencies_hz: Vec<f64>,
    /// Recorded cycles per frequency (after one warm-up cycle).
    pub cycles: u32,
    /// Dampers, one after the other.
    pub dampers: Vec<DamperKind>,
}

/// A drive the Motion frame cannot carry.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The displacement amplitude is out of the frame's range.
    #[error("--amplitude {amplitude}: more than the Motion frame carries ({max_m:.2} m)")]
    Amplitude {
        /// The amplitude asked for, as given.
        amplitude: String,
        /// The largest the frame carries [m].
        max_m: f64,
    },
    /// The peak velocity 2 pi f A is out of the frame's range.
    #[error(
        "--freq {frequency} with --amplitude {amplitude}: peak velocity {peak} m/s, more than \
         the Motion frame carries ({max_m_s:.1} m/s)"
    )]
    Velocity {
        /// The frequency, as given.
        frequency: String,
        /// The amplitude, as given.
        amplitude: String,
        /// The peak velocity [m/s].
        peak: String,
        /// The largest the frame carries [m/s].
        max_m_s: f64,
    },
}

/// Refuses a drive the bus cannot carry or that would run for hours: the amplitude and the
/// peak velocity 2 pi f A must fit the Motion frame's fields (the same limits for every bus,
/// so that in-process and bus runs stay comparable), and the simulated time, every frequency's
/// cycles plus its warm-up cycle, at most an hour of exchanges.
pub fn check_drive(spec: &DynoSpec, config: &Config) -> Result<(), StudyError> {
    let field_max = |field: SignedField| f64::from(field.max_raw()) * f64::from(field.scale);
    let max_z = field_max(RELATIVE_DISPLACEMENT);
    let max_dz = field_max(RELATIVE_VELOCITY);
    if spec.amplitude_m > max_z {
        return Err(DriveError::Amplitude {
            amplitude: shortened_number(spec.amplitude_m),
            max_m: max_z,
        }
        .into());
    }
    let mut simulated_s = 0.0;
    for &f in &spec.frequencies_hz {
        let peak = 2.0 * std::f64::consts::PI * f * spec.amplitude_m;
        if peak > max_dz {
            return Err(DriveError::Velocity {
                frequency: shortened_number(f),
                amplitude: shortened_number(spec.amplitude_m),
                peak: shortened_number(peak),
                max_m_s: max_dz,
            }
            .into());
        }
        simulated_s += f64::from(spec.cycles + 1) / f;
    }
    let damper_count = spec.dampers.len() as f64;
    config.check_run_size(
        simulated_s * damper_count,
        "command line (--freq, --cycles)",
    )?;
    Ok(())
}

#[derive(Debug, Serialize)]
struct DynoRun {
    damper: DamperKind,
    peaks: Vec<DynoPeak>,
    /// Why this damper's run stopped before its last cycle (absent if it did not).
    #[serde(skip_serializing_if = "Option::is_none")]
    stopped_early: Option<String>,
    #[serde(skip)]
    samples: Vec<DynoSample>,
}

/// Drives each damper of `spec`, prints the peaks to `out`, writes metrics.json, dyno.csv and
/// dyno.png into `output`. Once `cancel` is cancelled the run in progress stops; what it
/// recorded is written, marked as stopped early.
pub fn dyno(
    spec: &DynoSpec,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let runs = run_dampers(spec, config, cancel)?;
    let bus = spec.bus.as_ref().map_or("in-process", BusChoice::interface);
    writeln!(
        out,
        "dyno over {bus}, node {}, amplitude {} m",
        spec.node.value(),
        spec.amplitude_m
    )?;
    writeln!(
        out,
        "{:<12} {:>10} {:>16} {:>14}",
        "damper", "freq [Hz]", "peak |dZ| [m/s]", "peak |F| [N]"
    )?;
    for run in &runs {
        for p in &run.peaks {
            writeln!(
                out,
                "{:<12} {:>10.3} {:>16.4} {:>14.2}",
                run.damper.name(),
                p.frequency_hz,
                p.peak_velocity_m_s,
                p.peak_force_n
            )?;
        }
    }
    if let Some(reason) = cancel.interruption() {
        writeln!(
            out,
            "stopped early: {reason}; the outputs hold the cycles recorded up to then"
        )?;
    }
    let case = format!(
        " ({}, Z = {} m sin 2 pi f t, {})",
        spec.node,
        shortened_number(spec.amplitude_m),
        config.relief_setting().describe()
    );
    write_files(output, out, &runs, &case)
}

/// Drives each damper in turn (a fresh bus for each), up to the cancellation.
fn run_dampers(
    spec: &DynoSpec,
    config: &Config,
    cancel: &CancelToken,
) -> Result<Vec<DynoRun>, StudyError> {
    let node = spec.node;
    let spring = config.axle_spring_n_per_m(node);
    let period = config.numerics.exchange_period_s;
    let mut runs = Vec::new();
    for &kind in &spec.dampers {
        if cancel.is_cancelled() {
            break;
        }
        let strut = config.strut_config(kind, spring);
        let drive = Drive {
            spec,
            period,
            cancel,
        };
        let samples = match &spec.bus {
            None => drive.sweep(&mut DirectLink::new(&[strut], period)?)?,
            Some(choice) => {
                let exchange_period = config.bus_exchange_period()?;
                let bus = choice.open(&[node], exchange_period, None)?;
                drive.on_bus(bus, node, strut, exchange_period)?
            }
        };
        let peaks = spec
            .frequencies_hz
            .iter()
            .filter_map(|f| {
                peaks(
                    &samples
                        .iter()
                        .copied()
                        .filter(|s| s.frequency_hz == *f)
                        .collect::<Vec<_>>(),
                )
            })
            .collect();
        runs.push(DynoRun {
            damper: kind,
            peaks,
            stopped_early: cancel.interruption().map(|reason| reason.to_string()),
            samples,
        });
    }
    Ok(runs)
}

/// metrics.json, dyno.csv and dyno.png (its titles followed by `case`).
fn write_files(
    output: &mut OutputDir,
    out: &mut impl Write,
    runs: &[DynoRun],
    case: &str,
) -> Result<(), StudyError> {
    // The small summary first: it says whether the run stopped early even if the process is
    // ended while it writes the (possibly huge) sample CSV.
    let json = output.file("metrics.json")?;
    write_json(&json, &runs)?;
    writeln!(out, "wrote {}", json.display())?;
    let csv_path = output.file("dyno.csv")?;
    write_csv(&csv_path, runs)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let png = output.file("dyno.png")?;
    match draw_panels(
        &png,
        &panels(runs, case),
        "relative velocity dZ [m/s]",
        false,
    ) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no plot: {err}")),
    }
    Ok(())
}

/// How one damper is driven: the spec, the exchange period and the cancellation.
struct Drive<'a> {
    spec: &'a DynoSpec,
    period: f64,
    cancel: &'a CancelToken,
}

impl Drive<'_> {
    /// Drives `link` through every frequency (up to the cancellation); the recorded samples.
    fn sweep<L: DamperLink<1>>(&self, link: &mut L) -> Result<Vec<DynoSample>, StudyError> {
        let spec = self.spec;
        let mut samples = Vec::new();
        let mut step = 0;
        for &f in &spec.frequencies_hz {
            if self.cancel.is_cancelled() {
                break;
            }
            let (mut recorded, next) = drive(
                link,
                step,
                spec.amplitude_m,
                f,
                spec.cycles,
                self.period,
                self.cancel,
            )?;
            step = next;
            samples.append(&mut recorded);
        }
        Ok(samples)
    }

    /// Configures the node on `transport` and drives it.
    fn on_bus<T: Transport>(
        &self,
        mut transport: T,
        node: NodeId,
        strut: StrutConfig,
        exchange_period: ExchangePeriod,
    ) -> Result<Vec<DynoSample>, StudyError> {
        let mut client = ParamClient::new(Duration::from_secs(1));
        client.check_exchange_period(&mut transport, node, exchange_period)?;
        client.configure_strut(&mut transport, node, &strut)?;
        client.resync(&mut transport, node)?;
        let pacing = Pacing::Lockstep {
            timeout: Duration::from_secs(1),
            max_held_steps: 0,
        };
        let mut link = BusLink::new(transport, [node], [strut], pacing)?;
        self.sweep(&mut link)
    }
}

/// The dyno plot's panels, each title followed by `case` (what was driven).
fn panels(runs: &[DynoRun], case: &str) -> Vec<Panel> {
    let loops = |title: &str, x_label: &str, x: fn(&DynoSample) -> f64| Panel {
        title: format!("{title}{case}"),
        x_label: Some(x_label.to_string()),
        y_label: "F_D [N]".into(),
        series: runs
            .iter()
            .flat_map(|run| {
                let mut freqs: Vec<f64> = run.samples.iter().map(|s| s.frequency_hz).collect();
                freqs.dedup();
                freqs.into_iter().map(move |f| Series {
                    label: format!("{} {f} Hz", run.damper.name()),
                    points: run
                        .samples
                        .iter()
                        .filter(|s| s.frequency_hz == f)
                        .map(|s| (x(s), s.force_n))
                        .collect(),
                })
            })
            .collect(),
    };
    vec![
        loops(
            "force against relative velocity",
            "relative velocity dZ [m/s]",
            |s| s.relative_velocity_m_s,
        ),
        loops(
            "force against relative displacement",
            "relative displacement Z [m]",
            |s| s.relative_displacement_m,
        ),
        Panel {
            title: format!("peak force against peak velocity{case}"),
            x_label: Some("peak |dZ| [m/s]".into()),
            y_label: "peak |F_D| [N]".into(),
            series: runs
                .iter()
                .map(|run| Series {
                    label: run.damper.name().to_string(),
                    points: run
                        .peaks
                        .iter()
                        .map(|p| (p.peak_velocity_m_s, p.peak_force_n))
                        .collect(),
                })
                .collect(),
        },
    ]
}

fn write_csv(path: &Path, runs: &[DynoRun]) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_writer(create_new(path)?);
    csv.write_record([
        "damper",
        "frequency_hz",
        "time_s",
        "relative_displacement_m",
        "relative_velocity_m_s",
        "force_n",
    ])
    .map_err(|e| WriteError::at(path, e))?;
    for run in runs {
        for s in &run.samples {
            csv.write_record([
                run.damper.name().to_string(),
                format!("{}", s.frequency_hz),
                format!("{:.6}", s.time_s),
                format!("{:e}", s.relative_displacement_m),
                format!("{:e}", s.relative_velocity_m_s),
                format!("{:e}", s.force_n),
            ])
            .map_err(|e| WriteError::at(path, e))?;
        }
    }
    csv.flush().map_err(|e| WriteError::at(path, e))
}
