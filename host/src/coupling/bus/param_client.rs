//! Talking to nodes outside the exchange: parameter set/get with acknowledge, and the
//! configuration a closed-loop run puts on each node before it starts.

use std::time::{Duration, Instant};

use damper_firmware::{DamperMode, StrutConfig};
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, FrameId, NodeId};

use super::{BusFrame, Transport};
use crate::coupling::LinkError;

/// A parameter request that did not go through.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The node refused the value.
    #[error("node {node}: {param:?} rejected: {}", reason.describe())]
    Rejected {
        /// Node id.
        node: u8,
        /// Parameter.
        param: ParamId,
        /// Why.
        reason: RejectReason,
    },
    /// No acknowledge arrived in time.
    #[error("node {node}: no acknowledge for {param:?} within {timeout_ms} ms (is damper-node running?)")]
    NoAck {
        /// Node id.
        node: u8,
        /// Parameter.
        param: ParamId,
        /// How long we waited.
        timeout_ms: u128,
    },
    /// The bus failed.
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// Sends parameter requests and waits for their acknowledges, numbering them.
#[derive(Debug, Clone)]
pub struct ParamClient {
    counter: AliveCounter,
    sequence: u8,
    timeout: Duration,
}

impl ParamClient {
    /// A client that waits up to `timeout` for each acknowledge.
    pub fn new(timeout: Duration) -> Self {
        Self {
            counter: AliveCounter::default(),
            sequence: 0,
            timeout,
        }
    }

    /// Sends one request and returns the node's acknowledge (accepted or not). Frames other
    /// than the awaited acknowledge are passed to `other`.
    pub fn request(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        command: Command,
        param: ParamId,
        value: ParamValue,
        other: &mut dyn FnMut(&BusFrame),
    ) -> Result<ParamAck, ParamError> {
        self.sequence = self.sequence.wrapping_add(1);
        let request = ParamRequest {
            counter: self.counter,
            command,
            param,
            value,
            sequence: self.sequence,
        };
        self.counter = self.counter.next();
        let frame = BusFrame::new_standard(FrameId::ParamRequest(node).raw(), &request.emit(node))
            .ok_or_else(|| LinkError::Transport("parameter frame does not fit".into()))?;
        transport.send(&frame)?;
        let deadline = Instant::now() + self.timeout;
        let ack_id = FrameId::ParamAck(node).raw();
        while let Some(received) = transport.receive_until(deadline)? {
            if received.frame.raw_id() == ack_id {
                if let Ok(ack) = ParamAck::parse(node, received.frame.bytes()) {
                    if ack.sequence == self.sequence {
                        return Ok(ack);
                    }
                }
            }
            other(&received.frame);
        }
        Err(ParamError::NoAck {
            node: node.value(),
            param,
            timeout_ms: self.timeout.as_millis(),
        })
    }

    /// Sets a parameter; an error if the node rejects it.
    pub fn set(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        param: ParamId,
        value: ParamValue,
    ) -> Result<ParamAck, ParamError> {
        let ack = self.request(transport, node, Command::Set, param, value, &mut |_| {})?;
        match ack.result {
            Ok(()) => Ok(ack),
            Err(reason) => Err(ParamError::Rejected {
                node: node.value(),
                param,
                reason,
            }),
        }
    }

    /// Reads a parameter.
    pub fn get(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        param: ParamId,
    ) -> Result<ParamValue, ParamError> {
        let ack = self.request(
            transport,
            node,
            Command::Get,
            param,
            ParamValue::Count(0),
            &mut |_| {},
        )?;
        Ok(ack.value)
    }

    /// Tells a node that a new Motion sequence starts (before each run).
    pub fn resync(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
    ) -> Result<(), ParamError> {
        self.set(transport, node, ParamId::Resync, ParamValue::Count(0))
            .map(|_| ())
    }

    /// Puts a strut configuration on a node: mode, relief pressure, valve dynamics.
    pub fn configure_strut(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        strut: &StrutConfig,
    ) -> Result<(), ParamError> {
        let mode = match strut.mode {
            DamperMode::ConstantOrifice => 0.0,
            DamperMode::Sequential => 1.0,
        };
        self.set(transport, node, ParamId::Mode, ParamValue::Float(mode))?;
        if strut.mode == DamperMode::Sequential {
            let relief = ParamValue::Float(strut.relief_pressure_pa);
            self.set(transport, node, ParamId::ReliefPressurePa, relief)?;
        }
        let tau = ParamValue::Float(strut.valve.time_constant_s);
        self.set(transport, node, ParamId::ValveTimeConstantS, tau)?;
        let reseat = ParamValue::Float(strut.valve.reseat_ratio);
        self.set(transport, node, ParamId::ValveReseatRatio, reseat)?;
        Ok(())
    }
}
