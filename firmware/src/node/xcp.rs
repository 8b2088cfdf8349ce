//! The node as an XCP-on-CAN slave (issue 26): every node holds an [`XcpSlave`], so that the
//! loopback nodes, `damper-node` and the board all answer XCP. Frames on the node's XCP
//! command id ([`FrameId::XcpCommand`]) go to the slave, with the node's values as its memory
//! ([`NodeMemory`]: parameters through the same gate as `ParamRequest`); its responses go out
//! on the node's XCP response id ([`FrameId::XcpResponse`]). After every answered Motion
//! (once its Force is sent) the node raises the slave's "exchange" event, after every tick its
//! "tick" event: the DAQ packets due are sampled and sent one at a time, straight to the bus
//! (no outbox), at most one per ODT ([`MAX_ODTS`](crate::xcp::daq::MAX_ODTS)). A packet the controller refuses is
//! counted ([`NodeCounters::xcp_dropped`](super::NodeCounters)) and never fails the exchange
//! or the tick; nothing waits for room.
//!
//! Packets are at most 8 bytes on a classic node and 64 on an FD node (MAX_CTO = MAX_DTO);
//! on FD a packet whose length no DLC codes is padded with zeros to the next FD length, as
//! XCP on CAN FD allows.

use damper_protocol::fd::any::FrameFormat;
use damper_protocol::fd::frame::padded_len;
use damper_protocol::FrameId;
use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

use super::{send_frame, Node, NodeConfig};
#[cfg(doc)]
use crate::xcp::daq::{EVENT_EXCHANGE, EVENT_TICK};
use crate::xcp::map::a2l_name;
use crate::xcp::packet::{CLASSIC_MAX_PACKET_BYTES, MAX_PACKET_BYTES};
use crate::xcp::XcpSlave;

/// The slave of a node: packets as long as its frame format carries, and the A2L's name.
pub(super) fn slave_for(config: &NodeConfig) -> XcpSlave {
    let max_packet_bytes = match config.format {
        FrameFormat::Classic => CLASSIC_MAX_PACKET_BYTES,
        FrameFormat::Fd => MAX_PACKET_BYTES,
    };
    XcpSlave::new(max_packet_bytes, a2l_name(config.node))
}

impl<C, P, S> Node<C, P, S>
where
    C: embedded_can::nb::Can,
    P: SetDutyCycle,
    S: OutputPin,
{
    /// The node's XCP slave (its session and DAQ state, e.g. for tests).
    pub fn xcp(&self) -> &XcpSlave {
        &self.xcp
    }

    /// Hands an XCP command to the slave and sends its response, if any.
    pub(super) fn handle_xcp_command(&mut self, command: &[u8]) {
        let id = FrameId::XcpResponse(self.config.node);
        let (mut memory, xcp, bus) = self.parts();
        let Some(response) = xcp.handle(command, &mut memory) else {
            return;
        };
        let sent = send_packet(bus, id, &response);
        self.count_xcp_sent(sent);
    }

    /// Raises DAQ event `event` ([`EVENT_EXCHANGE`] or [`EVENT_TICK`]): each due
    /// ODT is sampled and sent at once.
    pub(super) fn raise_xcp_event(&mut self, event: u16) {
        if !self.xcp.daq_running() {
            return;
        }
        let id = FrameId::XcpResponse(self.config.node);
        let (memory, xcp, bus) = self.parts();
        let mut sent = XcpSent::default();
        xcp.on_event(event, &memory, |packet| {
            sent.add(send_packet(bus, id, packet))
        });
        self.count_xcp_sent(sent);
    }

    fn count_xcp_sent(&mut self, sent: XcpSent) {
        let c = &mut self.counters;
        c.xcp_dropped = c.xcp_dropped.saturating_add(sent.dropped);
        c.transmit_dropped = c.transmit_dropped.saturating_add(sent.busy);
    }
}

/// What sending XCP packets gave: packets refused, and of them those refused for want of
/// room (the controller busy).
#[derive(Debug, Clone, Copy, Default)]
struct XcpSent {
    dropped: u32,
    busy: u32,
}

impl XcpSent {
    fn add(&mut self, other: Self) {
        self.dropped = self.dropped.saturating_add(other.dropped);
        self.busy = self.busy.saturating_add(other.busy);
    }
}

/// Sends one packet on `id`, padded to a length the bus's frames can carry.
fn send_packet<C: embedded_can::nb::Can>(bus: &mut C, id: FrameId, packet: &[u8]) -> XcpSent {
    let mut bytes = [0u8; MAX_PACKET_BYTES];
    for (slot, byte) in bytes.iter_mut().zip(packet) {
        *slot = *byte;
    }
    let padded = padded_len(packet.len()).and_then(|len| bytes.get(..len));
    let result = match padded {
        Some(padded) => send_frame(bus, id, padded),
        None => Err(super::Refused::NoFrame),
    };
    match result {
        Ok(()) => XcpSent::default(),
        Err(refused) => XcpSent {
            dropped: 1,
            busy: u32::from(refused.counts_as_transmit_dropped()),
        },
    }
}
