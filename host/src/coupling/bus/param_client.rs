//! Talking to nodes outside the exchange: parameter set/get with acknowledge, the check at
//! connect that a node steps at the host's exchange period, and the configuration a
//! closed-loop run puts on each node before it starts.

use std::time::{Duration, Instant};

use damper_firmware::{DamperMode, StrutConfig};
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, FrameId, NodeId};

use super::exchange_period::ExchangePeriod;
use super::{BusFrame, Transport};
use crate::coupling::LinkError;

/// A parameter request that did not go through.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The node refused the value.
    #[error("node {node}: {} rejected: {}", param.label(), reason.describe())]
    Rejected {
        /// Node id.
        node: u8,
        /// Parameter.
        param: ParamId,
        /// Why.
        reason: RejectReason,
    },
    /// No acknowledge arrived in time.
    #[error("node {node}: no acknowledge for {} within {timeout_ms} ms (is damper-node running?)", param.label())]
    NoAck {
        /// Node id.
        node: u8,
        /// Parameter.
        param: ParamId,
        /// How long we waited.
        timeout_ms: u128,
    },
    /// The node integrates with another step than the host's exchange period.
    #[error(
        "{node} integrates with a {node_period_us} us step; the host exchanges every \
         {host_period_us} us: restart the node with --period-us {host_period_us}"
    )]
    PeriodMismatch {
        /// The node.
        node: NodeId,
        /// The node's exchange period [us].
        node_period_us: u32,
        /// The host's exchange period [us], rounded to the microsecond.
        host_period_us: u32,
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
        let frame = BusFrame::of(FrameId::ParamRequest(node), &request.emit(node));
        transport.send(&frame)?;
        let deadline = Instant::now() + self.timeout;
        let ack_id = FrameId::ParamAck(node).raw();
        while let Some(received) = transport.receive_until(deadline)? {
            if received.frame.raw_id() == ack_id {
                if let Ok(ack) = ParamAck::parse(node, received.frame.bytes()) {
                    // Another client's acknowledge may carry the same sequence number.
                    if ack.sequence == self.sequence && ack.param_code == param.code() {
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
        self.get_passing_others(transport, node, param, &mut |_| {})
    }

    /// Reads a parameter; an error if the node refuses (e.g. does not know it). Frames other
    /// than the awaited acknowledge are passed to `other`.
    pub fn get_passing_others(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        param: ParamId,
        other: &mut dyn FnMut(&BusFrame),
    ) -> Result<ParamValue, ParamError> {
        let ack = self.request(
            transport,
            node,
            Command::Get,
            param,
            ParamValue::Count(0),
            other,
        )?;
        match ack.result {
            Ok(()) => Ok(ack.value),
            Err(reason) => Err(ParamError::Rejected {
                node: node.value(),
                param,
                reason,
            }),
        }
    }

    /// Checks at connect that `node` steps at the host's `exchange_period`: its integrator
    /// step is its own (set when it starts, `damper-node --period-us`), and a node that
    /// integrates over another step than the host exchanges at computes wrong forces. Both
    /// are whole microseconds ([`ExchangePeriod`]), so equal means equal.
    pub fn check_exchange_period(
        &mut self,
        transport: &mut impl Transport,
        node: NodeId,
        exchange_period: ExchangePeriod,
    ) -> Result<(), ParamError> {
        let host_period_us = exchange_period.micros();
        let node_period_us = match self.get(transport, node, ParamId::ExchangePeriodUs)? {
            ParamValue::Count(us) => us,
            ParamValue::Float(us) => us as u32,
        };
        if node_period_us == host_period_us {
            Ok(())
        } else {
            Err(ParamError::PeriodMismatch {
                node,
                node_period_us,
                host_period_us,
            })
        }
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
        self.set(transport, node, ParamId::Mode, strut.mode.to_value())?;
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

#[cfg(test)]
mod tests {
    use damper_firmware::node::NodeConfig;

    use super::*;
    use crate::coupling::bus::loopback::LoopbackBus;
    use crate::coupling::bus::FrameFormat;

    fn micros(us: u32) -> ExchangePeriod {
        ExchangePeriod::from_micros(us).unwrap()
    }

    fn client() -> ParamClient {
        ParamClient::new(Duration::from_millis(100))
    }

    #[test]
    fn a_node_at_the_hosts_period_passes_the_check() {
        let mut bus = LoopbackBus::paper_nodes(&[NodeId::FRONT], micros(500), FrameFormat::Classic)
            .expect("paper node");
        let period = micros(500);
        assert!(client()
            .check_exchange_period(&mut bus, NodeId::FRONT, period)
            .is_ok());
    }

    #[test]
    fn a_node_at_another_period_is_named_with_the_fix() {
        let rear = NodeConfig {
            exchange_period_us: 2000,
            ..NodeConfig::paper(NodeId::REAR)
        };
        let mut bus = LoopbackBus::new(&[NodeConfig::paper(NodeId::FRONT), rear]).expect("nodes");
        let period = micros(1000);
        let mut client = client();
        assert!(client
            .check_exchange_period(&mut bus, NodeId::FRONT, period)
            .is_ok());
        let error = client
            .check_exchange_period(&mut bus, NodeId::REAR, period)
            .expect_err("2 ms node, 1 ms host");
        assert_eq!(
            error.to_string(),
            "node 1 (rear) integrates with a 2000 us step; the host exchanges every 1000 us: \
             restart the node with --period-us 1000"
        );
    }

    #[test]
    fn configure_strut_sends_the_mode_the_node_then_runs() {
        let mut bus =
            LoopbackBus::paper_nodes(&[NodeId::FRONT], micros(1000), FrameFormat::Classic)
                .expect("paper node");
        let mut client = client();
        let strut = StrutConfig::constant_orifice();
        client
            .configure_strut(&mut bus, NodeId::FRONT, &strut)
            .expect("accepted");
        assert_eq!(
            bus.nodes()[0].config().strut.mode,
            DamperMode::ConstantOrifice
        );
        let mode = client
            .get(&mut bus, NodeId::FRONT, ParamId::Mode)
            .expect("read back");
        assert_eq!(
            DamperMode::from_value(mode),
            Some(DamperMode::ConstantOrifice)
        );
    }
}
