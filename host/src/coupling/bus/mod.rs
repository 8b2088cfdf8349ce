//! The plant's side of the bus: frames, transports (SocketCAN, and an in-process loopback test
//! double, chosen once in [`choice`]), the damper link that exchanges Motion and Force frames
//! through the codec ([`bus_link`]), the parameter client, fault injection and the fault
//! proxy, the candump log, the bus-time budget, the XCP traffic it counts and the response-time analysis.

pub mod budget;
pub mod bus_link;
pub mod candump;
pub mod choice;
pub mod exchange_period;
pub mod fault;
pub mod frame;
pub mod latency;
pub mod loopback;
pub mod node_cost;
pub mod param_client;
pub mod proxy;
pub mod response_time;
pub mod socket;
pub mod xcp_traffic;

pub use bus_link::{BusLink, ExchangeStats, Pacing};
pub use choice::{BusChoice, OpenBus};
pub use frame::{BusFrame, FrameFormat};

use std::time::Instant;

use crate::coupling::LinkError;

/// Something the host sends frames on and receives frames from.
pub trait Transport {
    /// Sends one frame.
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError>;

    /// The next received frame, waiting no later than `deadline`; `None` if none came.
    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError>;

    /// The frame set the bus speaks (its nodes' format). No default: a wrapper that forgot
    /// to pass its inner transport's on would send classic Motions to FD nodes.
    fn format(&self) -> FrameFormat;
}

/// A received frame and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The frame.
    pub frame: BusFrame,
    /// Arrival time (monotonic).
    pub at: Instant,
}

/// A transport lent to one run without giving it up.
impl<T: Transport> Transport for &mut T {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        (**self).send(frame)
    }

    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
        (**self).receive_until(deadline)
    }

    fn format(&self) -> FrameFormat {
        (**self).format()
    }
}
