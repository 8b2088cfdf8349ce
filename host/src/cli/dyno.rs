//! `damper-host dyno`: a damper dynamometer, in-process or against a node on a bus.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use damper_firmware::StrutConfig;
use damper_host::cancel::CancelToken;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::{BusLink, Pacing, Transport};
use damper_host::coupling::{DamperLink, DirectLink};
use damper_host::output::output_dir::{write_json, OutputDir, WriteError};
use damper_host::output::plot::{draw_panels, Panel, Series};
use damper_host::studies::dyno::{drive, peaks, DynoPeak, DynoSample};
use damper_protocol::frame::motion::{RELATIVE_DISPLACEMENT, RELATIVE_VELOCITY};
use damper_protocol::scaling::SignedField;
use damper_protocol::NodeId;
use serde::Serialize;

use super::{
    finish_output, parse_positive, parse_tuning_factor, shortened_number, CommandError,
    DamperChoice, ModelArgs, OutputArgs,
};

/// Arguments of `dyno`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `in-process` (the firmware core called directly), `loopback` (the node runtime through
    /// the codec, test double) or a SocketCAN interface with the node on it.
    #[arg(long, default_value = "in-process")]
    bus: String,
    /// Node id on the bus (0 = front, 1 = rear); also picks the axle spring for --tf.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=1))]
    node: u8,
    /// Displacement amplitude [m].
    #[arg(long, default_value_t = 0.025, value_parser = parse_positive)]
    amplitude: f64,
    /// Frequencies [Hz], comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = parse_positive, default_value = "0.5,1,2,4,8")]
    freq: Vec<f64>,
    /// Recorded cycles per frequency (after one warm-up cycle).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    cycles: u32,
    /// Damper(s).
    #[arg(long, value_enum, default_value = "both")]
    damper: DamperChoice,
    /// Tuning factor of the sequential damper.
    #[arg(long, value_parser = parse_tuning_factor)]
    tf: Option<f64>,
    /// Output directory for dyno.csv, dyno.png and metrics.json.
    #[arg(long, value_name = "DIR", default_value = "out/dyno")]
    out: PathBuf,
    #[command(flatten)]
    output: OutputArgs,
    #[command(flatten)]
    model: ModelArgs,
}

/// Refuses a drive the bus cannot carry or that would run for hours: the amplitude and the
/// peak velocity 2 pi f A must fit the Motion frame's fields (the same limits for every bus,
/// so that in-process and bus runs stay comparable), and the simulated time, every frequency's
/// cycles plus its warm-up cycle, at most an hour of exchanges.
fn check_drive(args: &Args, config: &Config) -> Result<(), CommandError> {
    let field_max = |field: SignedField| f64::from(field.max_raw()) * f64::from(field.scale);
    let max_z = field_max(RELATIVE_DISPLACEMENT);
    let max_dz = field_max(RELATIVE_VELOCITY);
    if args.amplitude > max_z {
        return Err(format!(
            "--amplitude {}: more than the Motion frame carries ({max_z:.2} m)",
            shortened_number(args.amplitude)
        )
        .into());
    }
    let mut simulated_s = 0.0;
    for &f in &args.freq {
        let peak = 2.0 * std::f64::consts::PI * f * args.amplitude;
        if peak > max_dz {
            return Err(format!(
                "--freq {} with --amplitude {}: peak velocity {} m/s, more than the Motion frame \
                 carries ({max_dz:.1} m/s)",
                shortened_number(f),
                shortened_number(args.amplitude),
                shortened_number(peak)
            )
            .into());
        }
        simulated_s += f64::from(args.cycles + 1) / f;
    }
    let damper_count = args.damper.kinds().len() as f64;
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

/// Runs the dyno. Once `cancel` is cancelled the run in progress stops; what it recorded is
/// written, marked as stopped early.
pub fn run(args: &Args, cancel: &CancelToken) -> Result<(), CommandError> {
    let config = args.model.load_with_tuning_factor(args.tf)?;
    check_drive(args, &config)?;
    let mut output = args.output.prepare(&args.out, "dyno")?;
    let result = drive_into(args, &config, cancel, &mut output);
    finish_output(output, result, cancel.interruption().map(|i| i.to_string()))
}

/// The dyno runs, written into `output`.
fn drive_into(
    args: &Args,
    config: &Config,
    cancel: &CancelToken,
    output: &mut OutputDir,
) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    let node = NodeId::new(args.node).ok_or("node id out of range")?;
    let spring = if node == NodeId::REAR {
        config.half_car.rear_spring_n_per_m
    } else {
        config.half_car.front_spring_n_per_m
    };
    let period = config.numerics.exchange_period_s;
    let mut runs = Vec::new();
    for kind in args.damper.kinds() {
        if cancel.is_cancelled() {
            break;
        }
        let strut = config.strut_config(kind, spring);
        let drive = Drive {
            args,
            period,
            cancel,
        };
        let samples = match args.bus.as_str() {
            "in-process" => drive.sweep(&mut DirectLink::new(&[strut], period)?)?,
            "loopback" => {
                let bus = LoopbackBus::paper_nodes(&[node], Duration::from_secs_f64(period))?;
                drive.on_bus(bus, node, strut)?
            }
            interface => drive.on_bus(SocketTransport::open(interface, None)?, node, strut)?,
        };
        let peaks = args
            .freq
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

    writeln!(
        out,
        "dyno over {}, node {}, amplitude {} m",
        args.bus, args.node, args.amplitude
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
    // The small summary first: it says whether the run stopped early even if the process is
    // ended while it writes the (possibly huge) sample CSV.
    let json = output.file("metrics.json")?;
    write_json(&json, &runs)?;
    writeln!(out, "wrote {}", json.display())?;
    let csv_path = output.file("dyno.csv")?;
    write_csv(&csv_path, &runs)?;
    writeln!(out, "wrote {}", csv_path.display())?;
    let png = output.file("dyno.png")?;
    match draw_panels(&png, &panels(&runs), "see panel titles", false) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => eprintln!("warning: no plot: {err}"),
    }
    Ok(())
}

/// How one damper is driven: the options, the exchange period and the cancellation.
struct Drive<'a> {
    args: &'a Args,
    period: f64,
    cancel: &'a CancelToken,
}

impl Drive<'_> {
    /// Drives `link` through every frequency (up to the cancellation); the recorded samples.
    fn sweep<L: DamperLink<1>>(&self, link: &mut L) -> Result<Vec<DynoSample>, CommandError> {
        let args = self.args;
        let mut samples = Vec::new();
        let mut step = 0;
        for &f in &args.freq {
            if self.cancel.is_cancelled() {
                break;
            }
            let (mut recorded, next) = drive(
                link,
                step,
                args.amplitude,
                f,
                args.cycles,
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
    ) -> Result<Vec<DynoSample>, CommandError> {
        let mut client = ParamClient::new(Duration::from_secs(1));
        client.check_exchange_period(&mut transport, node, Duration::from_secs_f64(self.period))?;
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

fn panels(runs: &[DynoRun]) -> Vec<Panel> {
    let loops = |title: &str, x: fn(&DynoSample) -> f64| Panel {
        title: title.to_string(),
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
        loops("force against velocity dZ [m/s]", |s| {
            s.relative_velocity_m_s
        }),
        loops("force against displacement Z [m]", |s| {
            s.relative_displacement_m
        }),
        Panel {
            title: "peak force against peak velocity [m/s]".into(),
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

fn write_csv(path: &std::path::Path, runs: &[DynoRun]) -> Result<(), WriteError> {
    let mut csv = csv::Writer::from_path(path).map_err(|e| WriteError::at(path, e))?;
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
