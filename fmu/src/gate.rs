//! The node's own parameter gate, reached as a node is: every setting of an FMU instance is
//! sent to a `damper_firmware` node as the `ParamRequest` the host would send over the bus, and
//! the node's acknowledge says whether it took it (with the node's reason if not) and reads the
//! value in force back. No second copy of the node's limits or of its tf-to-pressure rule.
//!
//! The node lives on an in-memory port that keeps the one frame it answers with. Its damper
//! core is not the one the FMU steps (that one is called directly, without the frames'
//! quantisation): the gate only decides the strut configuration the FMU's core runs.

use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::{ConfigError, StrutConfig};
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, CanFrame, FrameId};
use embedded_can::Frame;

/// The node's bus port: it keeps the last frame the node transmitted (its acknowledge) and
/// never has a frame to receive.
#[derive(Debug, Default)]
struct AckSlot {
    last: Option<CanFrame>,
}

impl embedded_can::nb::Can for AckSlot {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        self.last = Some(*frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        Err(nb::Error::WouldBlock)
    }
}

/// Why the gate refused a configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// The node refused a parameter request with this reason.
    Parameter {
        /// The parameter refused.
        param: ParamId,
        /// The value sent.
        value: ParamValue,
        /// The node's reason.
        reason: RejectReason,
    },
    /// The node could not be built with this configuration (geometry or step).
    Config(ConfigError),
    /// The node did not acknowledge a request (not expected: the port always takes the frame).
    NoAcknowledge(ParamId),
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Parameter {
                param,
                value,
                reason,
            } => {
                let shown = match value {
                    ParamValue::Float(v) => format!("{v:e}"),
                    ParamValue::Count(n) => n.to_string(),
                };
                write!(
                    f,
                    "the node refused {} = {shown}: {}",
                    damper_firmware::xcp::map::parameter_name(*param),
                    reason.describe()
                )
            }
            Self::Config(err) => write!(f, "the node refused its configuration: {err}"),
            Self::NoAcknowledge(param) => write!(
                f,
                "the node did not acknowledge {}",
                damper_firmware::xcp::map::parameter_name(*param)
            ),
        }
    }
}

/// A node that serves parameter requests.
#[derive(Debug)]
pub struct Gate {
    node: Node<AckSlot, RecordingValve, RecordingPin>,
    counter: AliveCounter,
    sequence: u8,
}

impl Gate {
    /// A node of `config` (its strut, spring, design point and step), or why it cannot be
    /// built.
    pub fn new(config: NodeConfig) -> Result<Self, Refusal> {
        let node = Node::new(
            config,
            AckSlot::default(),
            RecordingValve::default(),
            RecordingPin::default(),
        )
        .map_err(Refusal::Config)?;
        Ok(Self {
            node,
            counter: AliveCounter::default(),
            sequence: 0,
        })
    }

    /// Sets `param` to `value` through the node's gate; the value in force after it.
    pub fn set(&mut self, param: ParamId, value: ParamValue) -> Result<ParamValue, Refusal> {
        let ack = self.request(Command::Set, param, value)?;
        ack.result.map_err(|reason| Refusal::Parameter {
            param,
            value,
            reason,
        })?;
        Ok(ack.value)
    }

    /// The value of `param` in force, as the node reads it back.
    pub fn get(&mut self, param: ParamId) -> Result<ParamValue, Refusal> {
        let ack = self.request(Command::Get, param, ParamValue::Count(0))?;
        Ok(ack.value)
    }

    /// The strut configuration in force.
    pub fn strut(&self) -> StrutConfig {
        self.node.config().strut
    }

    /// The node's configuration in force.
    pub fn config(&self) -> &NodeConfig {
        self.node.config()
    }

    fn request(
        &mut self,
        command: Command,
        param: ParamId,
        value: ParamValue,
    ) -> Result<ParamAck, Refusal> {
        let node_id = self.node.config().node;
        let request = ParamRequest {
            counter: self.counter,
            command,
            param,
            value,
            sequence: self.sequence,
        };
        self.counter = self.counter.next();
        self.sequence = self.sequence.wrapping_add(1);
        let frame = CanFrame::of(FrameId::ParamRequest(node_id), &request.emit(node_id));
        self.node.bus().last = None;
        self.node
            .handle_frame(&frame)
            .map_err(|_| Refusal::NoAcknowledge(param))?;
        let ack = self
            .node
            .bus()
            .last
            .take()
            .and_then(|frame| ParamAck::parse(node_id, frame.data()).ok())
            .ok_or(Refusal::NoAcknowledge(param))?;
        if ack.sequence != request.sequence || ack.param_code != param.code() {
            return Err(Refusal::NoAcknowledge(param));
        }
        Ok(ack)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use damper_protocol::NodeId;

    fn front() -> Gate {
        let Ok(gate) = Gate::new(NodeConfig::paper(NodeId::FRONT)) else {
            unreachable!("the paper's node is valid")
        };
        gate
    }

    #[test]
    fn a_tuning_factor_becomes_the_nodes_pressure() {
        let mut gate = front();
        assert_eq!(
            gate.set(ParamId::TuningFactor, ParamValue::Float(2.0)),
            Ok(ParamValue::Float(2.0))
        );
        let expected = gate.config().relief_pressure_pa(2.0);
        assert_eq!(gate.strut().relief_pressure_pa, expected);
    }

    #[test]
    fn a_negative_pressure_is_refused_with_the_nodes_reason_and_changes_nothing() {
        let mut gate = front();
        let before = gate.strut();
        let refusal = gate.set(ParamId::ReliefPressurePa, ParamValue::Float(-1.0));
        assert_eq!(
            refusal,
            Err(Refusal::Parameter {
                param: ParamId::ReliefPressurePa,
                value: ParamValue::Float(-1.0),
                reason: RejectReason::OutOfRange
            })
        );
        assert_eq!(gate.strut(), before);
        let Err(refusal) = refusal else {
            unreachable!()
        };
        assert_eq!(
            refusal.to_string(),
            "the node refused relief_pressure = -1e0: value out of range"
        );
    }
}
