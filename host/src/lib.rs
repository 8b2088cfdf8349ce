//! The plant side of the sequential-damper HIL emulator: the vehicle models, how they reach
//! their dampers (in-process or over a CAN bus), the studies the CLI runs, and what they write.
//!
//! # The rooms
//!
//! - [`model`]: the plants (the 1-DOF system and the 4-DOF half-car, as first-order systems
//!   x' = f(t, x, F_D)), the paper's road inputs and ISO 8608 random roads. Physics only.
//! - [`coupling`]: how a plant reaches its dampers. The [`DamperLink`](coupling::DamperLink)
//!   exchange (motion out, force and slope back, once per period), the in-process links
//!   ([`coupling::direct`]), the fixed-step RK4 [`Simulator`](coupling::integrator::Simulator)
//!   with sub-steps inside each exchange, and [`coupling::bus`]: frames, transports (SocketCAN
//!   and the loopback test double, chosen once as a [`BusChoice`](coupling::bus::BusChoice)),
//!   the codec link [`BusLink`](coupling::bus::BusLink), fault injection and the fault proxy,
//!   the parameter client, candump logs, the bus-time budget and the response-time analysis.
//! - [`config`]: every parameter, from TOML with the paper's tables as defaults, and the rule
//!   by which a `--tf` or `--p12-0` flag is laid over it ([`Config::with_relief`](config::Config::with_relief)).
//! - [`output`]: the time series ([`Trace`](output::trace::Trace)), metrics and ride comfort,
//!   printed tables, plots, the output directory with its manifest, the HTML report.
//! - [`studies`]: the runs behind the commands: half-car runs ([`studies::half_car_run`]), the
//!   1-DOF's over a road ([`studies::one_dof_run`]) and the studies built on them (simulate, the closed loop on a bus, transmissibility, tune,
//!   dyno, bench, timing, live tuning); each study takes a typed spec.
//! - [`cancel`]: the process-wide stop flag that SIGINT, SIGTERM and SIGHUP trip.
//! - [`warning`]: diagnostics on stderr that a closed stderr cannot turn into a panic.
//! - [`files`]: how every file is opened: an input as a regular file only, never blocking, up
//!   to a size cap; an output never through a symbolic link, a whole file in one rename.
//!
//! The binary's `cli` module holds one thin file per command: arguments to a spec, the spec to
//! a study, the study's error to one line for the user.
//!
//! # How data flows
//!
//! A study builds a plant from the [`Config`](config::Config) and a road, and a
//! [`Simulator`](coupling::integrator::Simulator) steps it: at every exchange the plant's
//! strut motions go through a `DamperLink` (the firmware's damper core in-process, or Motion
//! and Force frames to damper nodes on a bus) and the forces come back; observers (a
//! [`Trace`](output::trace::Trace), a [`PeakTracker`](output::metrics::PeakTracker)) see
//! every step. The study then writes the trace, metrics and plots through [`output`].
//!
//! # Example
//!
//! What `simulate` does for one damper, in-process: the half-car over the half-round
//! obstacle with the paper's parameters, the sequential damper on both struts.
//!
//! ```
//! use damper_host::config::{Config, DamperKind};
//! use damper_host::model::road::Scenario;
//! use damper_host::studies::half_car_run::simulate_half_car;
//!
//! let config = Config::default();
//! let run = simulate_half_car(&config, Scenario::HalfRound, DamperKind::Sequential, 1.0)
//!     .expect("the paper's configuration runs");
//! let metrics = &run.metrics;
//! assert!(metrics.peak_heave_m > 0.0 && metrics.peak_heave_m < 0.1);
//! let [front, rear] = config.half_car_relief_pressures_pa();
//! assert!(front > rear, "the stiffer front spring gets the higher relief pressure");
//! assert_eq!(metrics.struts[0].name, "front");
//! ```
//!
//! # Dependency order
//!
//! `cancel`, `files` -> `model` -> `coupling` -> `config`, `output` -> `studies` -> `cli`: a room
//! imports only rooms before it (`config` and `output` do not import each other), so `model`
//! uses nothing of the crate and nothing below `studies` calls a study.

pub mod cancel;
pub mod config;
pub mod coupling;
pub mod files;
pub mod model;
pub mod output;
pub mod studies;
pub mod warning;
