//! What the node's integration tests share: a classic bus that records what the node sends and
//! hands it queued frames, the paper's front node on it, and a port of either frame format
//! that can refuse the frames of one id.

#![allow(dead_code)] // each test binary uses a part of these helpers

use std::collections::VecDeque;

use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_protocol::fd::any::{AnyFrame, FrameFormat};
use damper_protocol::{CanFrame, NodeId};

/// A classic bus: `rx` is what the node will receive, `tx` what it sent.
#[derive(Debug, Default)]
pub struct RecordingBus {
    pub rx: VecDeque<CanFrame>,
    pub tx: Vec<CanFrame>,
}

impl embedded_can::nb::Can for RecordingBus {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        self.tx.push(*frame);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

/// The paper's front node on a [`RecordingBus`], started.
pub fn front_node() -> Node<RecordingBus, RecordingValve, RecordingPin> {
    let mut node = Node::new(
        NodeConfig::paper(NodeId::FRONT),
        RecordingBus::default(),
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .unwrap();
    node.start().unwrap();
    node
}

/// A port of an FD-capable controller: keeps what the node sends; a frame on `refused_id`
/// finds the controller full (WouldBlock) and is not kept.
#[derive(Debug, Default)]
pub struct AnyPort {
    pub tx: Vec<AnyFrame>,
    pub refused_id: Option<u16>,
}

impl embedded_can::nb::Can for AnyPort {
    type Frame = AnyFrame;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, frame: &AnyFrame) -> nb::Result<Option<AnyFrame>, Self::Error> {
        if self.refused_id == Some(frame.raw_id()) {
            return Err(nb::Error::WouldBlock);
        }
        self.tx.push(*frame);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<AnyFrame, Self::Error> {
        Err(nb::Error::WouldBlock)
    }
}

/// The paper's front node speaking `format` on an [`AnyPort`], started.
pub fn front_node_on(format: FrameFormat) -> Node<AnyPort, RecordingValve, RecordingPin> {
    let config = NodeConfig {
        format,
        ..NodeConfig::paper(NodeId::FRONT)
    };
    let mut node = Node::new(
        config,
        AnyPort::default(),
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .unwrap();
    node.start().unwrap();
    node
}
