//! **Test double**: an in-process bus with the damper nodes on it. Frames the host sends are
//! handed to each node's runtime at once (through the node's `embedded_can` port, so the
//! codec, E2E and the node state machine are all in the path); what the nodes transmit comes
//! back to the host in order. Each delivered Motion frame also ticks its node once, standing
//! in for the node's period timer. No real time passes: this is for fast, deterministic tests
//! and is not SocketCAN.
//!
//! [`LoopbackBus::paper_nodes`] puts on it the nodes `damper-node --node N --period-us P`
//! (with `--fd` for [`FrameFormat::Fd`]) would run: the host then configures them over the bus
//! exactly as it does on SocketCAN. The bus speaks its nodes' frame set: on an FD bus every
//! frame crosses as an FD frame, as on SocketCAN with `run --fd`. Each node is an XCP slave
//! as on SocketCAN: an XCP command sent on the bus reaches the node it names, and its
//! responses and DAQ packets come back with the node's other frames.

use std::collections::VecDeque;
use std::time::Instant;

use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_protocol::{FrameId, NodeId};

use super::exchange_period::ExchangePeriod;
use super::{BusFrame, FrameFormat, Received, Transport};
use crate::coupling::LinkError;

/// One node's CAN port on the loopback bus: it sends every frame in its bus's format.
#[derive(Debug, Default)]
pub struct LoopbackPort {
    transmitted: Vec<BusFrame>,
    format: FrameFormat,
}

impl embedded_can::nb::Can for LoopbackPort {
    type Frame = BusFrame;
    type Error = embedded_can::ErrorKind;

    fn transmit(&mut self, frame: &BusFrame) -> nb::Result<Option<BusFrame>, Self::Error> {
        let frame = frame
            .in_format(self.format)
            .ok_or(nb::Error::Other(embedded_can::ErrorKind::Other))?;
        self.transmitted.push(frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<BusFrame, Self::Error> {
        Err(nb::Error::WouldBlock)
    }
}

/// A node on the loopback bus.
pub type LoopbackNode = Node<LoopbackPort, RecordingValve, RecordingPin>;

/// The in-process bus with its nodes (a test double, see the module docs).
#[derive(Debug)]
pub struct LoopbackBus {
    nodes: Vec<LoopbackNode>,
    /// Frames the nodes sent, with the time they arrived.
    to_host: VecDeque<Received>,
    log: Option<Vec<BusFrame>>,
    format: FrameFormat,
}

impl LoopbackBus {
    /// A bus with the nodes `damper-node` starts as (the paper's strut) for `nodes`, each
    /// stepping at `exchange_period` as `--period-us` sets it: the host's exchange period,
    /// so that the nodes agree with the host as nodes started for it on SocketCAN do; all
    /// speaking `format`.
    pub fn paper_nodes(
        nodes: &[NodeId],
        exchange_period: ExchangePeriod,
        format: FrameFormat,
    ) -> Result<Self, damper_firmware::ConfigError> {
        let configs: Vec<NodeConfig> = nodes
            .iter()
            .map(|node| NodeConfig {
                exchange_period_us: exchange_period.micros(),
                format,
                ..NodeConfig::paper(*node)
            })
            .collect();
        Self::new(&configs)
    }

    /// A bus with one node per configuration, speaking the first node's frame set (classic
    /// if there is none; a node of the other set refuses every frame for it).
    pub fn new(configs: &[NodeConfig]) -> Result<Self, damper_firmware::ConfigError> {
        let format = configs.first().map_or(FrameFormat::Classic, |c| c.format);
        let mut nodes = Vec::with_capacity(configs.len());
        for config in configs {
            let port = LoopbackPort {
                transmitted: Vec::new(),
                format,
            };
            let mut node = Node::new(
                *config,
                port,
                RecordingValve::default(),
                RecordingPin::default(),
            )?;
            node.start()
                .map_err(|_| damper_firmware::ConfigError::StepNotPositive)?;
            nodes.push(node);
        }
        Ok(Self {
            nodes,
            to_host: VecDeque::new(),
            log: None,
            format,
        })
    }

    /// Keeps every frame that crosses the bus, in order (see [`LoopbackBus::traffic`]).
    pub fn record_traffic(&mut self) {
        self.log = Some(Vec::new());
    }

    /// The frames that crossed the bus since [`LoopbackBus::record_traffic`].
    pub fn traffic(&self) -> &[BusFrame] {
        self.log.as_deref().unwrap_or(&[])
    }

    /// The nodes, e.g. to read their counters.
    pub fn nodes(&self) -> &[LoopbackNode] {
        &self.nodes
    }

    fn deliver(&mut self, frame: &BusFrame) {
        let is_motion = matches!(FrameId::from_raw(frame.raw_id()), Some(FrameId::Motion(_)));
        for node in &mut self.nodes {
            // The loopback's ports never fail and the recording valve and pin are infallible.
            let _ = node.handle_frame_as(frame, frame.format());
            if is_motion
                && matches!(FrameId::from_raw(frame.raw_id()), Some(FrameId::Motion(n)) if n == node.config().node)
            {
                let _ = node.tick();
            }
            // Drained, not taken: the port keeps its buffer, so an exchange allocates nothing.
            let sent = &mut node.bus().transmitted;
            if let Some(log) = &mut self.log {
                log.extend_from_slice(sent);
            }
            // A node answers the moment the Motion is sent: that is when its frames arrive.
            let at = Instant::now();
            self.to_host
                .extend(sent.drain(..).map(|frame| Received { frame, at }));
        }
    }
}

impl Transport for LoopbackBus {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        let frame = frame
            .in_format(self.format)
            .ok_or(LinkError::NotACanFrame("frame too long"))?;
        if let Some(log) = &mut self.log {
            log.push(frame);
        }
        self.deliver(&frame);
        Ok(())
    }

    fn receive_until(&mut self, _deadline: Instant) -> Result<Option<Received>, LinkError> {
        Ok(self.to_host.pop_front())
    }

    fn format(&self) -> FrameFormat {
        self.format
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends `command` to `node`'s XCP command id; the frames the bus hands back.
    fn xcp(bus: &mut LoopbackBus, node: NodeId, command: &[u8]) -> Vec<BusFrame> {
        let frame = BusFrame::new_of(bus.format, FrameId::XcpCommand(node).raw(), command)
            .expect("a command fits a frame");
        bus.send(&frame).expect("the loopback takes every frame");
        std::iter::from_fn(|| bus.to_host.pop_front().map(|r| r.frame)).collect()
    }

    #[test]
    fn every_loopback_node_is_an_xcp_slave_of_its_frame_set() {
        for (format, max_packet) in [(FrameFormat::Classic, 8), (FrameFormat::Fd, 64)] {
            let period = ExchangePeriod::from_micros(1000).expect("1 ms");
            let mut bus = LoopbackBus::paper_nodes(&[NodeId::FRONT, NodeId::REAR], period, format)
                .expect("paper nodes");
            let answers = xcp(&mut bus, NodeId::REAR, &[0xFF, 0x00]);
            let ids: Vec<u16> = answers.iter().map(BusFrame::raw_id).collect();
            assert_eq!(
                ids,
                [FrameId::XcpResponse(NodeId::REAR).raw()],
                "{format:?}"
            );
            assert_eq!(answers[0].format(), format);
            assert_eq!(answers[0].bytes()[..4], [0xFF, 0x05, 0x80, max_packet]);
            // The front node was not addressed: still silent.
            assert!(xcp(&mut bus, NodeId::FRONT, &[0xFD]).is_empty());
        }
    }
}
