//! What the node's integration tests share: a classic bus that records what the node sends and
//! hands it queued frames, and the paper's front node on it.

use std::collections::VecDeque;

use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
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
