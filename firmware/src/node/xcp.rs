//! The node's hook for a third kind of frame: XCP on CAN (issue 26). Frames on the node's
//! XCP command id ([`FrameId::XcpCommand`](damper_protocol::FrameId)) go to the
//! [`XcpHandler`] the node holds, which answers on the node's XCP response id; after every
//! answered Motion and every tick the handler is told the event, for its DAQ lists. The node
//! holds [`NoXcp`] unless it is given another ([`Node::with_xcp`](super::Node::with_xcp)):
//! it answers nothing. Fixed capacities, no heap: a packet is at most 64 bytes (XCP on CAN
//! FD), an event sends at most [`XcpOutbox::CAPACITY`] packets.

use damper_protocol::fd::any::FrameFormat;
use damper_protocol::frame::heartbeat::NodeState;
use damper_protocol::NodeId;

use super::{NodeConfig, NodeCounters};
use crate::integrator::DamperCore;

/// Largest XCP packet [bytes]: a CAN FD frame's payload.
pub const MAX_PACKET_LEN: usize = 64;

/// One XCP packet (a response, an error, an event or a DAQ packet), up to 64 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct XcpPacket {
    bytes: [u8; MAX_PACKET_LEN],
    len: usize,
}

impl XcpPacket {
    /// A packet of these bytes; `None` above [`MAX_PACKET_LEN`].
    pub fn new(bytes: &[u8]) -> Option<Self> {
        if bytes.len() > MAX_PACKET_LEN {
            return None;
        }
        let mut packet = [0u8; MAX_PACKET_LEN];
        for (slot, byte) in packet.iter_mut().zip(bytes) {
            *slot = *byte;
        }
        Some(Self {
            bytes: packet,
            len: bytes.len(),
        })
    }

    /// The packet's bytes.
    pub fn as_bytes(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or(&[])
    }
}

/// The events a node reports to its XCP handler (the DAQ events).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XcpEvent {
    /// A Motion was answered with its Force: once per exchange, after the Force went out.
    Exchange,
    /// One exchange period elapsed ([`Node::tick`](super::Node::tick)).
    Tick,
}

/// What the node shows its XCP handler during one command or event: read-only views of the
/// node, so that a handler cannot disturb the exchange. (Calibration writes, which must pass
/// the parameter gate, are issue 26's to add.)
#[derive(Debug)]
pub struct XcpContext<'a> {
    /// The node's configuration in force (its id and frame format among it).
    pub config: &'a NodeConfig,
    /// The damper core, its strut and its last step.
    pub core: &'a DamperCore,
    /// The node's state.
    pub state: NodeState,
    /// The node's counters.
    pub counters: &'a NodeCounters,
}

impl XcpContext<'_> {
    /// The node the handler serves.
    pub fn node(&self) -> NodeId {
        self.config.node
    }

    /// The frame format its packets travel in: classic (packets up to 8 bytes) or FD (up to 64).
    pub fn format(&self) -> FrameFormat {
        self.config.format
    }

    /// The longest packet the node's bus carries [bytes].
    pub fn max_packet_len(&self) -> usize {
        match self.config.format {
            FrameFormat::Classic => damper_protocol::PAYLOAD_LEN,
            FrameFormat::Fd => MAX_PACKET_LEN,
        }
    }
}

/// The packets an event sends, in order; at most [`XcpOutbox::CAPACITY`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct XcpOutbox {
    packets: [Option<XcpPacket>; XcpOutbox::CAPACITY],
}

impl XcpOutbox {
    /// Packets one event can send.
    pub const CAPACITY: usize = 8;

    pub(super) fn new() -> Self {
        Self {
            packets: [None; Self::CAPACITY],
        }
    }

    /// Queues a packet; hands it back when the outbox is full (the handler counts the overrun).
    pub fn push(&mut self, packet: XcpPacket) -> Result<(), XcpPacket> {
        match self.packets.iter_mut().find(|slot| slot.is_none()) {
            Some(slot) => {
                *slot = Some(packet);
                Ok(())
            }
            None => Err(packet),
        }
    }

    /// The queued packets, in order.
    pub fn packets(&self) -> impl Iterator<Item = &XcpPacket> {
        self.packets.iter().map_while(Option::as_ref)
    }
}

/// An XCP slave plugged into the node. Both calls must return promptly (they run in the
/// exchange's path) and must not panic.
pub trait XcpHandler {
    /// A packet on the node's XCP command id (its data bytes, as received): the response to
    /// send on the node's XCP response id, if any.
    fn on_command(&mut self, command: &[u8], ctx: &XcpContext<'_>) -> Option<XcpPacket>;

    /// An event happened: the DAQ packets it triggers go in `outbox` (sent in order on the
    /// response id). By default nothing is sent.
    fn on_event(&mut self, event: XcpEvent, ctx: &XcpContext<'_>, outbox: &mut XcpOutbox) {
        let _ = (event, ctx, outbox);
    }
}

/// The node's default XCP handler: no XCP slave; commands get no answer, events send nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NoXcp;

impl XcpHandler for NoXcp {
    fn on_command(&mut self, _command: &[u8], _ctx: &XcpContext<'_>) -> Option<XcpPacket> {
        None
    }
}
