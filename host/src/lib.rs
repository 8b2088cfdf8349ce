//! The plant side of the sequential-damper HIL emulator.
//!
//! - [`model`]: the 1-DOF and 4-DOF half-car plants, the paper's road inputs, ISO 8608 roads.
//! - [`coupling`]: how the plant reaches its dampers (the `DamperLink` exchange, the
//!   in-process link), the fixed-step integrator, and [`coupling::bus`]: transports, the
//!   codec link, faults, the parameter client, candump logs, bus-time budget and response time.
//! - [`config`]: parameters from TOML, the paper's tables as defaults.
//! - [`output`]: time series, metrics, plots, the output directory and its manifest.
//! - [`studies`]: the runs behind the CLI's commands.
//! - [`cancel`]: the process-wide stop flag (SIGINT, SIGTERM, SIGHUP).

pub mod cancel;
pub mod config;
pub mod coupling;
pub mod model;
pub mod output;
pub mod studies;
