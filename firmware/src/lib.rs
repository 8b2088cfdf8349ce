//! The damper side of the HIL emulator: a `no_std`, allocation-free model of a hydraulic
//! damper with pressure-relief ("sequential") valves, in single precision for a Cortex-M4F.
//!
//! A tour of the modules, bottom-up:
//! - [`geometry`]: the damper's hydraulic and gas-column parameters (paper Table 1) and the
//!   constants derived from them (orifice coefficient `K_o`, `lambda`, `alpha`).
//! - [`tuning`]: the limiting pressure `(P12)_0` from a tuning factor `tf` (paper eqs. 12-14).
//! - [`config`]: a validated strut configuration (mode, relief pressure, valve dynamics); a
//!   rejected parameter says which and why.
//! - [`strut`]: the force law of one strut at one instant: orifice pressure, relief limit, gas
//!   column, and the local slope dF/d(dZ) that keeps a sampled coupling stable.
//! - [`valve`]: the relief-valve opening, ideal (instantaneous) or a first-order lag with
//!   cracking/reseat hysteresis.
//! - [`integrator`]: the fixed-step integrator that a node runs once per exchange period.
//! - [`node`]: the node runtime: Motion frames in, Force frames out through `embedded_can`,
//!   the valve actuator through `embedded_hal` PWM, watchdog, failsafe, parameters, heartbeat.
//! - [`xcp`]: an XCP 1.5 slave engine (calibration and DAQ) over the node's memory map,
//!   independent of the transport.
//! - [`recording`]: a valve actuator and a status pin that only remember their state, for
//!   nodes without hardware.
//!
//! Nothing here allocates or panics: every fallible operation returns a `Result`, and the
//! strut reports bottoming-out as a status instead of producing a NaN.
//!
//! # Example
//!
//! A node's damper core for the front strut at tf = 1, stepping at 1 kHz: a slow stroke
//! meets the orifice, a fast one the relief valve's cap.
//!
//! ```
//! use damper_firmware::{DamperCore, DamperGeometry, MotionSample, ReliefTuning, StrutConfig};
//!
//! let relief_pa = ReliefTuning::PAPER.relief_pressure_pa(1.0, 19960.0, &DamperGeometry::PAPER);
//! let mut core = DamperCore::new(&StrutConfig::sequential(relief_pa), 0.001).expect("valid");
//! let at = |dz| MotionSample {
//!     relative_velocity_m_s: dz,
//!     relative_displacement_m: Some(0.0),
//! };
//! let (slow, _) = core.step(Some(at(0.2)));
//! assert!(slow.force_n > 0.0 && slow.slope_n_s_per_m > 0.0);
//! let (fast, _) = core.step(Some(at(5.0)));
//! let cap_n = core.strut().force_cap_n();
//! assert!((fast.force_n - fast.gas_force_n - cap_n).abs() < 1e-3 * cap_n);
//! assert_eq!(fast.slope_n_s_per_m, 0.0);
//! assert_eq!(core.steps(), 2);
//! ```
#![cfg_attr(not(test), no_std)]

pub mod config;
pub mod geometry;
pub mod integrator;
pub mod node;
pub mod recording;
pub mod strut;
pub mod tuning;
pub mod valve;
pub mod xcp;

pub use crate::config::{ConfigError, DamperMode, StrutConfig, ValveDynamics};
pub use crate::geometry::DamperGeometry;
pub use crate::integrator::{DamperCore, MotionSample};
pub use crate::strut::{Strut, StrutOutput, StrutStatus};
pub use crate::tuning::ReliefTuning;
pub use crate::valve::ReliefValve;
