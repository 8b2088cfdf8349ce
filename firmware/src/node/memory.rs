//! The node's values apart from its peripherals and its XCP slave: a split borrow of the
//! node ([`NodeMemory`]) that the parameter gate works on and that the XCP slave reads and
//! calibrates as its memory (parameters through the gate, measurements from the core's
//! state). One view, so that a `ParamRequest` and an XCP DOWNLOAD reach the same code.

use damper_protocol::frame::heartbeat::NodeState;
use damper_protocol::frame::param::{ParamId, ParamValue, RejectReason};
use damper_protocol::E2eReceiver;

use super::{params, NodeConfig, NodeCounters, FAILSAFE_VALVE_OPENING};
use crate::config::{ConfigError, StrutConfig};
use crate::integrator::DamperCore;
use crate::strut::StrutOutput;
use crate::xcp::map::Measurement;
use crate::xcp::XcpMemory;

/// The node's configuration, core, sequence check, state and counters, borrowed together.
#[derive(Debug)]
pub(super) struct NodeMemory<'a> {
    pub(super) config: &'a mut NodeConfig,
    pub(super) core: &'a mut DamperCore,
    pub(super) motion_check: &'a mut E2eReceiver,
    pub(super) state: NodeState,
    pub(super) counters: &'a mut NodeCounters,
}

impl NodeMemory<'_> {
    /// Replaces the strut configuration (at a step boundary: between two frames).
    pub(super) fn reconfigure(&mut self, strut: StrutConfig) -> Result<(), ConfigError> {
        self.core.reconfigure(&strut)?;
        self.config.strut = strut;
        Ok(())
    }

    /// The valve opening the actuator holds: the failsafe opening outside `Run`.
    fn held_opening(&self) -> (f32, bool) {
        if self.state == NodeState::Run {
            (self.core.valve().opening(), self.core.valve().is_open())
        } else {
            (FAILSAFE_VALVE_OPENING, true)
        }
    }

    /// The strut's output at the core's state and the held valve opening: the output of the
    /// last exchange, as its Force frame reported it, until the state or the configuration
    /// changes.
    fn present_output(&self) -> StrutOutput {
        let (opening, open) = self.held_opening();
        self.core.strut().evaluate(
            self.core.relative_displacement_m(),
            self.core.relative_velocity_m_s(),
            opening,
            open,
        )
    }
}

fn raw(value: ParamValue) -> u32 {
    match value {
        ParamValue::Float(v) => v.to_bits(),
        ParamValue::Count(n) => n,
    }
}

impl XcpMemory for NodeMemory<'_> {
    fn read_parameter(&self, param: ParamId) -> u32 {
        raw(params::read(self, param))
    }

    fn read_measurement(&self, measurement: Measurement) -> u32 {
        let c = &self.counters;
        let value = |v: f32| v.to_bits();
        match measurement {
            Measurement::RelativeVelocityMPerS => value(self.core.relative_velocity_m_s()),
            Measurement::RelativeDisplacementM => value(self.core.relative_displacement_m()),
            Measurement::ForceN => value(self.present_output().force_n),
            Measurement::SlopeNSPerM => value(self.present_output().slope_n_s_per_m),
            Measurement::GasForceN => value(self.present_output().gas_force_n),
            Measurement::ValveOpening => value(self.held_opening().0),
            Measurement::State => u32::from(self.state.code()),
            Measurement::Answered => c.answered,
            Measurement::Corrupt => c.corrupt,
            Measurement::Lost => c.lost,
            Measurement::Repeated => c.repeated,
            Measurement::WrongSequence => c.wrong_sequence,
            Measurement::InvalidSamples => c.invalid_samples,
            Measurement::WatchdogTrips => c.watchdog_trips,
            Measurement::RejectedParams => c.rejected_params,
            Measurement::TransmitDropped => c.transmit_dropped,
        }
    }

    fn write_parameter(&mut self, param: ParamId, raw: u32) -> Result<(), RejectReason> {
        let value = if param.is_count() {
            ParamValue::Count(raw)
        } else {
            ParamValue::Float(f32::from_bits(raw))
        };
        let result = params::set(self, param, value);
        if result.is_err() {
            self.counters.rejected_params = self.counters.rejected_params.saturating_add(1);
        }
        result
    }
}
