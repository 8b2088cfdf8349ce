//! The `node` study: set, read and watch the parameters and status of a running node over
//! SocketCAN (live tuning while another client runs the closed loop).

use std::io::Write;
use std::time::{Duration, Instant};

use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::param::{ParamId, ParamValue};
use damper_protocol::{FrameId, NodeId};

use super::StudyError;
use crate::coupling::bus::param_client::ParamClient;
use crate::coupling::bus::socket::SocketTransport;
use crate::coupling::bus::Transport;

/// Which node, on which bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeTarget {
    /// SocketCAN interface.
    pub interface: String,
    /// The node.
    pub node: NodeId,
    /// How long to wait for an acknowledge or a heartbeat.
    pub timeout: Duration,
}

impl NodeTarget {
    fn connect(&self) -> Result<(SocketTransport, ParamClient), StudyError> {
        let transport = SocketTransport::open(&self.interface, None)?;
        Ok((transport, ParamClient::new(self.timeout)))
    }
}

/// Sets each of `changes` in turn (applied at the node's next step boundary), printing the
/// value read back, then the node's force cap.
pub fn set_parameters(
    target: &NodeTarget,
    changes: &[(ParamId, ParamValue)],
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let (mut transport, mut client) = target.connect()?;
    let node = target.node;
    for &(param, value) in changes {
        let ack = client.set(&mut transport, node, param, value)?;
        let value = show(ack.value);
        writeln!(
            out,
            "node {}: {param:?} = {value} (read back)",
            node.value()
        )?;
    }
    let cap = client.get(&mut transport, node, ParamId::ForceCapN)?;
    writeln!(out, "node {}: ForceCapN = {}", node.value(), show(cap))?;
    Ok(())
}

/// Prints every parameter of the node.
pub fn print_parameters(target: &NodeTarget, out: &mut impl Write) -> Result<(), StudyError> {
    let (mut transport, mut client) = target.connect()?;
    let node = target.node;
    for param in ParamId::ALL.into_iter().filter(|p| *p != ParamId::Resync) {
        let value = client.get(&mut transport, node, param)?;
        writeln!(out, "node {}: {param:?} = {}", node.value(), show(value))?;
    }
    Ok(())
}

/// Waits for the node's next heartbeat and prints its state and fault counters.
pub fn print_status(target: &NodeTarget, out: &mut impl Write) -> Result<(), StudyError> {
    let (mut transport, _) = target.connect()?;
    let node = target.node;
    let deadline = Instant::now() + target.timeout;
    while let Some(received) = transport.receive_until(deadline)? {
        if received.frame.raw_id() == FrameId::Heartbeat(node).raw() {
            let beat = Heartbeat::parse(node, received.frame.bytes())?;
            writeln!(
                out,
                "node {}: state {:?}, faults {:?}",
                node.value(),
                beat.state,
                beat.faults
            )?;
            return Ok(());
        }
    }
    Err(StudyError::NoHeartbeat {
        node: node.value(),
        timeout_ms: target.timeout.as_millis(),
    })
}

fn show(value: ParamValue) -> String {
    match value {
        ParamValue::Float(v) => format!("{v}"),
        ParamValue::Count(n) => format!("{n}"),
    }
}
