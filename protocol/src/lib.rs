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
//! - [`exchange`]: the exchange's Motion and Force in either frame set behind one view, so
//!   that the node and the host handle the exchange once for both formats.
//! - [`fd`]: the CAN FD frame set beside the classic one (f32 signals, E2E in the manner of
//!   AUTOSAR Profile 5, `protocol/damper_fd.dbc`).
//! - [`can`]: the classic CAN frame that carries a payload, as an `embedded_can::Frame`;
//!   beside it the FD frame ([`fd::frame`]) and [`fd::any::AnyFrame`], either of the two,
//!   which the host's transports and the nodes' ports carry.
//!
//! Every payload starts with the same two bytes: byte 0 is the CRC, byte 1 holds the alive
//! counter in its low nibble and four frame-specific flags in its high nibble (covered by the
//! CRC). Nothing here allocates or panics.
//!
//! # Example
//!
//! The host encodes a Motion for the front node; the node reads it back, and a payload with a
//! flipped bit fails its CRC:
//!
//! ```
//! use damper_protocol::frame::motion::Motion;
//! use damper_protocol::{AliveCounter, CanFrame, FrameId, NodeId};
//!
//! let motion = Motion::new(AliveCounter::for_step(3), 0.5, -0.01);
//! let (payload, as_sent) = motion.emit(NodeId::FRONT);
//! let frame = CanFrame::of(FrameId::Motion(NodeId::FRONT), &payload);
//! assert_eq!(frame.raw_id(), 0x100);
//!
//! let received = Motion::parse(NodeId::FRONT, &payload).expect("a valid Motion");
//! assert_eq!(received, as_sent);
//! assert!((received.relative_velocity_m_s - 0.5).abs() < 1e-4);
//! assert!(!received.saturated && !received.invalid);
//!
//! let mut corrupted = payload;
//! corrupted[4] ^= 0x01;
//! assert!(Motion::parse(NodeId::FRONT, &corrupted).is_err());
//! ```
#![cfg_attr(not(test), no_std)]

pub mod can;
pub mod e2e;
pub mod exchange;
pub mod fd;
pub mod frame;
pub mod id;
pub mod scaling;

pub use crate::can::CanFrame;
pub use crate::e2e::{AliveCounter, E2eCheck, E2eReceiver};
pub use crate::frame::{FrameError, PAYLOAD_LEN};
pub use crate::id::{FrameId, NodeId};
