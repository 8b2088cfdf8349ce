//! The `node` study: set, read and watch the parameters and status of a running node over
//! SocketCAN (live tuning while another client runs the closed loop).

use std::io::Write;
use std::time::{Duration, Instant};

use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::param::{DamperMode, ParamId, ParamValue};
use damper_protocol::{FrameId, NodeId};

use super::StudyError;
use crate::config::{Config, DamperKind, ReliefSetting};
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

/// What `node set` changes on a node; `None` leaves a parameter as it is.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NodeChanges {
    /// Damper mode.
    pub mode: Option<DamperKind>,
    /// Tuning factor tf: the host turns it into the node's relief pressure.
    pub tuning_factor: Option<f64>,
    /// Relief pressure (P12)_0 [Pa].
    pub relief_pressure_pa: Option<f64>,
    /// Relief-valve time constant [s].
    pub valve_time_constant_s: Option<f64>,
    /// Reseat pressure as a fraction of the cracking pressure.
    pub valve_reseat_ratio: Option<f64>,
}

/// One parameter `node set` writes, and what it was derived from (for the printout).
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSetting {
    /// The parameter.
    pub param: ParamId,
    /// Its new value.
    pub value: ParamValue,
    /// The request it came from, if the host derived it (`tf = 1.2`).
    pub derived_from: Option<String>,
}

impl NodeChanges {
    /// The parameters to write to `node`, in the order mode, relief pressure, valve tau,
    /// reseat. A tuning factor becomes the relief pressure [`Config::relief_pressure_pa`]
    /// derives for the node's axle spring from `config` (its `relief.design_*` keys
    /// included): the host's one derivation, not the node's own (which knows only the
    /// paper's design point). Refused if that pressure is not a finite f32.
    pub fn settings(&self, config: &Config, node: NodeId) -> Result<Vec<NodeSetting>, String> {
        let float = |value: f64| ParamValue::Float(value as f32);
        let plain = |param, value: Option<f64>| {
            value.map(|v| NodeSetting {
                param,
                value: float(v),
                derived_from: None,
            })
        };
        let derived = match self.tuning_factor {
            Some(tf) => {
                let pa = config
                    .with_relief(ReliefSetting::TuningFactor(tf))
                    .relief_pressure_pa(config.axle_spring_n_per_m(node));
                if !(pa as f32).is_finite() || pa <= 0.0 {
                    return Err(format!(
                        "--tf {tf}: gives a relief pressure of {pa:e} Pa, outside the node's f32"
                    ));
                }
                Some(NodeSetting {
                    param: ParamId::ReliefPressurePa,
                    value: float(pa),
                    derived_from: Some(ReliefSetting::TuningFactor(tf).describe()),
                })
            }
            None => None,
        };
        let mode = self.mode.map(|kind| f64::from(kind.mode().code()));
        Ok([
            plain(ParamId::Mode, mode),
            derived,
            plain(ParamId::ReliefPressurePa, self.relief_pressure_pa),
            plain(ParamId::ValveTimeConstantS, self.valve_time_constant_s),
            plain(ParamId::ValveReseatRatio, self.valve_reseat_ratio),
        ]
        .into_iter()
        .flatten()
        .collect())
    }
}

/// Writes each of `settings` in turn (applied at the node's next step boundary), printing the
/// value read back, then the node's force cap.
pub fn set_parameters(
    target: &NodeTarget,
    settings: &[NodeSetting],
    out: &mut impl Write,
) -> Result<(), StudyError> {
    let (mut transport, mut client) = target.connect()?;
    set_parameters_over(&mut transport, &mut client, target.node, settings, out)
}

/// [`set_parameters`] over any transport (a loopback bus in the tests).
pub fn set_parameters_over(
    transport: &mut impl Transport,
    client: &mut ParamClient,
    node: NodeId,
    settings: &[NodeSetting],
    out: &mut impl Write,
) -> Result<(), StudyError> {
    for setting in settings {
        let param = setting.param;
        let ack = client.set(transport, node, param, setting.value)?;
        let value = show(param, ack.value);
        let from = match &setting.derived_from {
            Some(request) => format!(", from {request}"),
            None => String::new(),
        };
        writeln!(
            out,
            "node {}: {} = {value} (read back{from})",
            node.value(),
            param.label()
        )?;
    }
    let cap = client.get(transport, node, ParamId::ForceCapN)?;
    writeln!(
        out,
        "node {}: {} = {}",
        node.value(),
        ParamId::ForceCapN.label(),
        show(ParamId::ForceCapN, cap)
    )?;
    Ok(())
}

/// Prints every parameter of the node.
pub fn print_parameters(target: &NodeTarget, out: &mut impl Write) -> Result<(), StudyError> {
    let (mut transport, mut client) = target.connect()?;
    let node = target.node;
    for param in ParamId::ALL.into_iter().filter(|p| *p != ParamId::Resync) {
        let value = client.get(&mut transport, node, param)?;
        writeln!(
            out,
            "node {}: {} = {}",
            node.value(),
            param.label(),
            show(param, value)
        )?;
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
            let f = beat.faults;
            writeln!(
                out,
                "node {}: state {}; faults: corrupt {}, lost {}, repeated {}, wrong sequence {}, \
                 watchdog trips {}, rejected parameters {}",
                node.value(),
                beat.state.name(),
                f.corrupt,
                f.lost,
                f.repeated,
                f.wrong_sequence,
                f.watchdog_trips,
                f.rejected_params
            )?;
            return Ok(());
        }
    }
    Err(StudyError::NoHeartbeat {
        node: node.value(),
        timeout_ms: target.timeout.as_millis(),
    })
}

/// A parameter's value as a user reads it: the mode by name, numbers as they are.
fn show(param: ParamId, value: ParamValue) -> String {
    match (param, DamperMode::from_value(value), value) {
        (ParamId::Mode, Some(DamperMode::ConstantOrifice), _) => "constant".into(),
        (ParamId::Mode, Some(DamperMode::Sequential), _) => "sequential".into(),
        (_, _, ParamValue::Float(v)) => format!("{v}"),
        (_, _, ParamValue::Count(n)) => format!("{n}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parameter_is_shown_as_a_user_reads_it() {
        assert_eq!(show(ParamId::Mode, ParamValue::Float(1.0)), "sequential");
        assert_eq!(show(ParamId::Mode, ParamValue::Float(0.0)), "constant");
        assert_eq!(show(ParamId::Mode, ParamValue::Float(0.5)), "0.5");
        assert_eq!(
            show(ParamId::ReliefPressurePa, ParamValue::Float(6e5)),
            "600000"
        );
        assert_eq!(show(ParamId::StepCount, ParamValue::Count(7)), "7");
        assert_eq!(ParamId::ReliefPressurePa.label(), "relief pressure [Pa]");
    }
}
