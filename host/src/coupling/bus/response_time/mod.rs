//! Worst-case response times of the frame set, classic CAN or CAN FD, and the Motion-to-Force
//! latency bound of one exchange, in three parts:
//!
//! - [`analysis`]: the per-frame response-time analysis of Davis, Burns, Bril and Lukkien
//!   (2007) for any CAN message set;
//! - [`frame_set`]: the project's frame set ([`ExchangeSpec`]: Motion, Force, parameter frames
//!   and heartbeats of `N` nodes), its per-frame analysis and the precedence-aware exchange
//!   bound that decisions use;
//! - [`daq_bound`]: with an XCP master's DAQ, the precedence-aware end of each node's DAQ
//!   packets of one exchange, against the exchange period;
//! - `simulator` (tests only): a non-preemptive fixed-priority CAN bus simulated frame by
//!   frame, against which the tests check both bounds.

pub mod analysis;
pub mod daq_bound;
pub mod frame_set;
#[cfg(test)]
mod simulator;

pub use analysis::*;
pub use daq_bound::*;
pub use frame_set::*;
