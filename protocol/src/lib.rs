//! The bus contract between the plant (host) and the damper nodes: classic CAN 2.0A (8-byte
//! payloads) or CAN FD ([`fd`]), 11-bit ids, little-endian signals. `protocol/damper.dbc`
//! describes the same frames for other tools; a test checks that the two agree.
//!
//! A tour of the layers, bottom-up:
//! - [`scaling`]: physical values to fixed-point integers and back, saturating, NaN-safe.
//! - [`e2e`]: protection in the manner of AUTOSAR E2E Profile 11 (CRC-8 0x1D over a Data ID
//!   and the payload, 4-bit alive counter) and the receiver's check states.
//! - [`id`]: which frame an identifier is, and for which node.
//! - [`frame`]: one module per frame, each a typed message with `parse` (from bytes) and
//!   `emit` (to bytes), in the style of smoltcp's `wire` module.
//! - [`fd`]: the CAN FD frame set beside the classic one (f32 signals, E2E in the manner of
//!   AUTOSAR Profile 5, `protocol/damper_fd.dbc`).
//! - [`can`]: the classic CAN frame that carries a payload, as an `embedded_can::Frame`;
//!   beside it the FD frame ([`fd::frame`]) and [`fd::any::AnyFrame`], either of the two,
//!   which the host's transports and the nodes' ports carry.
//!
//! Every payload starts with the same two bytes: byte 0 is the CRC, byte 1 holds the alive
//! counter in its low nibble and four frame-specific flags in its high nibble (covered by the
//! CRC). Nothing here allocates or panics.
#![cfg_attr(not(test), no_std)]

pub mod can;
pub mod e2e;
pub mod fd;
pub mod frame;
pub mod id;
pub mod scaling;

pub use crate::can::CanFrame;
pub use crate::e2e::{AliveCounter, E2eCheck, E2eReceiver};
pub use crate::frame::{FrameError, PAYLOAD_LEN};
pub use crate::id::{FrameId, NodeId};
