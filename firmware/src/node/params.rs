//! Serving parameter requests: validate, apply between two steps, read back.

use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::AliveCounter;

use super::memory::NodeMemory;
use crate::config::{DamperMode, StrutConfig};

/// Longest valve time constant accepted [s].
pub const MAX_VALVE_TIME_CONSTANT_S: f32 = 10.0;
/// Longest watchdog accepted [periods].
pub const MAX_WATCHDOG_PERIODS: u32 = 60_000;

/// Serves a request; the acknowledge's counter is filled in by the caller.
pub(super) fn serve(node: &mut NodeMemory<'_>, request: &ParamRequest) -> ParamAck {
    let result = match request.command {
        Command::Get => Ok(()),
        Command::Set => set(node, request.param, request.value),
    };
    ParamAck {
        counter: AliveCounter::default(),
        result,
        param_code: request.param.code(),
        value: read(node, request.param),
        sequence: request.sequence,
    }
}

/// The acknowledge of a request that named an undefined parameter or command.
pub(super) fn reject_undefined(param_code: u8, sequence: u8, reason: RejectReason) -> ParamAck {
    ParamAck {
        counter: AliveCounter::default(),
        result: Err(reason),
        param_code,
        value: ParamValue::Count(0),
        sequence,
    }
}

/// The values the gate accepts for a settable parameter, inclusive (counts compared as
/// f32). The one place the node's limits are written: the gate checks them and the A2L
/// states them. A value within them can still be refused where it depends on the rest of
/// the configuration (a tuning factor whose pressure the strut cannot take), and the mode
/// must be exactly one of its codes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamLimits {
    /// Smallest accepted value.
    pub lower: f32,
    /// Largest accepted value.
    pub upper: f32,
}

impl ParamLimits {
    /// Whether `value` is within the limits.
    pub fn contains(&self, value: f32) -> bool {
        (self.lower..=self.upper).contains(&value)
    }
}

/// The smallest f32 above 0: "positive" as inclusive limits.
const SMALLEST_POSITIVE: f32 = f32::from_bits(1);

/// The limits of `param`; `None` if it cannot be set (read only) or carries no value
/// (the resync command).
pub fn limits(param: ParamId) -> Option<ParamLimits> {
    let (lower, upper) = match param {
        ParamId::Mode => (0.0, 1.0),
        ParamId::ReliefPressurePa | ParamId::TuningFactor | ParamId::SpringStiffnessNPerM => {
            (SMALLEST_POSITIVE, f32::MAX)
        }
        ParamId::ValveTimeConstantS => (0.0, MAX_VALVE_TIME_CONSTANT_S),
        ParamId::ValveReseatRatio => (SMALLEST_POSITIVE, 1.0),
        ParamId::WatchdogPeriods => (1.0, MAX_WATCHDOG_PERIODS as f32),
        ParamId::ForceCapN | ParamId::StepCount | ParamId::Resync | ParamId::ExchangePeriodUs => {
            return None
        }
    };
    Some(ParamLimits { lower, upper })
}

fn finite(value: ParamValue) -> Result<f32, RejectReason> {
    match value {
        ParamValue::Float(v) if v.is_finite() => Ok(v),
        ParamValue::Float(_) => Err(RejectReason::NotFinite),
        ParamValue::Count(n) => Ok(n as f32),
    }
}

/// The gate: validates `value` for `param` and applies it, or says why not. `ParamRequest`
/// set and XCP calibration writes both come through here.
pub(super) fn set(
    node: &mut NodeMemory<'_>,
    param: ParamId,
    value: ParamValue,
) -> Result<(), RejectReason> {
    if param.is_read_only() {
        return Err(RejectReason::ReadOnly);
    }
    let v = finite(value)?;
    if limits(param).is_some_and(|l| !l.contains(v)) {
        return Err(RejectReason::OutOfRange);
    }
    let mut strut: StrutConfig = node.config.strut;
    match param {
        ParamId::Mode => {
            strut.mode = DamperMode::from_value(value).ok_or(RejectReason::OutOfRange)?;
        }
        ParamId::ReliefPressurePa => strut.relief_pressure_pa = v,
        ParamId::TuningFactor => strut.relief_pressure_pa = node.config.relief_pressure_pa(v),
        ParamId::ValveTimeConstantS => strut.valve.time_constant_s = v,
        ParamId::ValveReseatRatio => strut.valve.reseat_ratio = v,
        ParamId::SpringStiffnessNPerM => {
            node.config.spring_stiffness_n_per_m = v;
            return Ok(());
        }
        ParamId::WatchdogPeriods => {
            let ParamValue::Count(periods) = value else {
                return Err(RejectReason::OutOfRange);
            };
            node.config.watchdog_periods = periods;
            return Ok(());
        }
        ParamId::Resync => {
            node.motion_check.reset();
            return Ok(());
        }
        ParamId::ForceCapN | ParamId::StepCount | ParamId::ExchangePeriodUs => {
            return Err(RejectReason::ReadOnly)
        }
    }
    node.reconfigure(strut)
        .map_err(|_| RejectReason::OutOfRange)
}

/// The value of `param` in force, as the acknowledge reads it back.
pub(super) fn read(node: &NodeMemory<'_>, param: ParamId) -> ParamValue {
    let config = &*node.config;
    let strut = &config.strut;
    match param {
        ParamId::Mode => strut.mode.to_value(),
        ParamId::ReliefPressurePa => ParamValue::Float(strut.relief_pressure_pa),
        ParamId::TuningFactor => {
            ParamValue::Float(strut.relief_pressure_pa / config.relief_pressure_pa(1.0))
        }
        ParamId::ValveTimeConstantS => ParamValue::Float(strut.valve.time_constant_s),
        ParamId::ValveReseatRatio => ParamValue::Float(strut.valve.reseat_ratio),
        ParamId::SpringStiffnessNPerM => ParamValue::Float(config.spring_stiffness_n_per_m),
        ParamId::WatchdogPeriods => ParamValue::Count(config.watchdog_periods),
        ParamId::ForceCapN => ParamValue::Float(node.core.strut().force_cap_n()),
        ParamId::StepCount => ParamValue::Count(node.core.steps()),
        ParamId::Resync => ParamValue::Count(0),
        ParamId::ExchangePeriodUs => ParamValue::Count(config.exchange_period_us),
    }
}
