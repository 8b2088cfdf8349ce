//! The host's CAN frame: the protocol's [`CanFrame`](damper_protocol::CanFrame) (11-bit id,
//! up to 8 data bytes), the one frame type the transports, the node firmware's tests and the
//! fuzz tests share, under the name the host's transports use.

pub use damper_protocol::CanFrame as BusFrame;
