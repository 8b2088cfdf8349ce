//! Parameter request (0x600 + node, host -> node) and acknowledge (0x580 + node,
//! node -> host): set or read one node parameter, sequenced. A change takes effect at the
//! node's next step boundary; the acknowledge reads back the value in force, or says why the
//! request was rejected.
//!
//! Request:
//!
//! | byte | content |
//! | --- | --- |
//! | 0 | E2E CRC-8 |
//! | 1 | bits 0-3 alive counter; bits 4-7 command (1 = set, 2 = get) |
//! | 2 | parameter ([`ParamId`]) |
//! | 3-6 | value: IEEE-754 f32, or u32 for counts |
//! | 7 | sequence number, echoed by the acknowledge |
//!
//! Acknowledge: the same layout, with bits 4-7 of byte 1 the result (0 = accepted, else a
//! [`RejectReason`]) and bytes 3-6 the value in force after the request.

use core::fmt;

use super::{open, read_u32, seal, write_bytes, FrameError};
use crate::e2e::AliveCounter;
use crate::id::{FrameId, NodeId};

/// A code on the wire that the protocol does not define.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UndefinedCode {
    /// What the code stands for ("parameter", "damper mode").
    pub field: &'static str,
    /// The code received.
    pub code: u8,
}

impl fmt::Display for UndefinedCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} code {} is not defined", self.field, self.code)
    }
}

impl core::error::Error for UndefinedCode {}

/// A node parameter. The codes are the `Parameter` value table of `protocol/damper.dbc`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamId {
    /// Damper mode, a [`DamperMode`] code as an f32 (0.0 = constant orifice, 1.0 = sequential).
    Mode,
    /// Relief (cracking) pressure (P12)_0 [Pa] (f32). Reading it back gives the pressure in
    /// force, however it was set (directly or through the tuning factor).
    ReliefPressurePa,
    /// Tuning factor tf: sets the relief pressure from the node's spring stiffness (f32).
    TuningFactor,
    /// Relief-valve time constant [s], 0 = ideal (f32).
    ValveTimeConstantS,
    /// Reseat pressure as a fraction of the cracking pressure, (0, 1] (f32).
    ValveReseatRatio,
    /// Spring stiffness of this node's axle [N/m], used by the tuning factor (f32).
    SpringStiffnessNPerM,
    /// Periods without a valid Motion frame before failsafe (u32).
    WatchdogPeriods,
    /// Largest orifice force the relief valve allows, alpha (P12)_0 [N] (f32, read only).
    ForceCapN,
    /// Steps the node has taken (u32, read only).
    StepCount,
    /// Write-only command (u32, value ignored): start a new Motion sequence, so that the next
    /// Motion frame is accepted whatever its counter. Sent by the host before each run.
    Resync,
    /// The node's exchange period [us]: its integrator step and its tick (u32, read only; set
    /// when the node starts). The host checks it against its own exchange period.
    ExchangePeriodUs,
}

impl ParamId {
    /// Every parameter.
    pub const ALL: [Self; 11] = [
        Self::Mode,
        Self::ReliefPressurePa,
        Self::TuningFactor,
        Self::ValveTimeConstantS,
        Self::ValveReseatRatio,
        Self::SpringStiffnessNPerM,
        Self::WatchdogPeriods,
        Self::ForceCapN,
        Self::StepCount,
        Self::Resync,
        Self::ExchangePeriodUs,
    ];

    /// The code on the wire.
    pub const fn code(self) -> u8 {
        match self {
            Self::Mode => 1,
            Self::ReliefPressurePa => 2,
            Self::TuningFactor => 3,
            Self::ValveTimeConstantS => 4,
            Self::ValveReseatRatio => 5,
            Self::SpringStiffnessNPerM => 6,
            Self::WatchdogPeriods => 7,
            Self::ForceCapN => 8,
            Self::StepCount => 9,
            Self::Resync => 10,
            Self::ExchangePeriodUs => 11,
        }
    }

    /// How messages name it for a user, with its unit: `relief pressure [Pa]`.
    pub const fn label(self) -> &'static str {
        match self {
            Self::Mode => "mode",
            Self::ReliefPressurePa => "relief pressure [Pa]",
            Self::TuningFactor => "tuning factor",
            Self::ValveTimeConstantS => "valve time constant [s]",
            Self::ValveReseatRatio => "reseat ratio",
            Self::SpringStiffnessNPerM => "spring stiffness [N/m]",
            Self::WatchdogPeriods => "watchdog periods",
            Self::ForceCapN => "force cap [N]",
            Self::StepCount => "step count",
            Self::Resync => "resync",
            Self::ExchangePeriodUs => "exchange period [us]",
        }
    }

    /// The parameter of a code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.code() == code)
    }

    /// Whether the value is a u32 count rather than an f32.
    pub fn is_count(self) -> bool {
        matches!(
            self,
            Self::WatchdogPeriods | Self::StepCount | Self::Resync | Self::ExchangePeriodUs
        )
    }

    /// Whether the node refuses to set it.
    pub fn is_read_only(self) -> bool {
        matches!(
            self,
            Self::ForceCapN | Self::StepCount | Self::ExchangePeriodUs
        )
    }
}

impl TryFrom<u8> for ParamId {
    type Error = UndefinedCode;

    fn try_from(code: u8) -> Result<Self, UndefinedCode> {
        Self::from_code(code).ok_or(UndefinedCode {
            field: "parameter",
            code,
        })
    }
}

/// Which force law a strut follows: the value of [`ParamId::Mode`]. The codes are the `Mode`
/// value table of `protocol/damper.dbc`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DamperMode {
    /// Constant-orifice quadratic damper: F_d = alpha P12, no relief valve (code 0).
    ConstantOrifice,
    /// Sequential damper: pressure-relief valves cap |P12| at the relief pressure (code 1).
    #[default]
    Sequential,
}

impl DamperMode {
    /// Both modes.
    pub const ALL: [Self; 2] = [Self::ConstantOrifice, Self::Sequential];

    /// The code on the wire.
    pub const fn code(self) -> u8 {
        match self {
            Self::ConstantOrifice => 0,
            Self::Sequential => 1,
        }
    }

    /// The mode of a code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.code() == code)
    }

    /// The value of [`ParamId::Mode`] that selects this mode.
    pub fn to_value(self) -> ParamValue {
        ParamValue::Float(f32::from(self.code()))
    }

    /// The mode a [`ParamId::Mode`] value selects: exactly a defined code (as an f32, or as a
    /// count), nothing else.
    pub fn from_value(value: ParamValue) -> Option<Self> {
        let code = match value {
            // `as` saturates (NaN to 0): only a value that is exactly an integer survives the
            // round trip.
            ParamValue::Float(v) => Some(v as u8).filter(|c| f32::from(*c) == v)?,
            ParamValue::Count(n) => u8::try_from(n).ok()?,
        };
        Self::from_code(code)
    }
}

impl TryFrom<u8> for DamperMode {
    type Error = UndefinedCode;

    fn try_from(code: u8) -> Result<Self, UndefinedCode> {
        Self::from_code(code).ok_or(UndefinedCode {
            field: "damper mode",
            code,
        })
    }
}

/// A parameter value: an f32 or a count, as the parameter defines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// A physical value.
    Float(f32),
    /// A count.
    Count(u32),
}

impl ParamValue {
    fn to_raw(self) -> u32 {
        match self {
            Self::Float(v) => v.to_bits(),
            Self::Count(n) => n,
        }
    }

    fn from_raw(param: ParamId, raw: u32) -> Self {
        if param.is_count() {
            Self::Count(raw)
        } else {
            Self::Float(f32::from_bits(raw))
        }
    }

    /// The value as an f32 (counts converted).
    pub fn as_f32(self) -> f32 {
        match self {
            Self::Float(v) => v,
            Self::Count(n) => n as f32,
        }
    }
}

/// What a request asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Change the parameter (at the next step boundary).
    Set,
    /// Read it back.
    Get,
}

/// Why a node refused a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// The parameter code is not defined.
    UnknownParameter,
    /// The value is NaN or infinite.
    NotFinite,
    /// The value is outside the parameter's range.
    OutOfRange,
    /// The parameter cannot be set.
    ReadOnly,
    /// The command nibble is not defined.
    UnknownCommand,
}

impl RejectReason {
    /// The code on the wire (1..).
    pub fn code(self) -> u8 {
        match self {
            Self::UnknownParameter => 1,
            Self::NotFinite => 2,
            Self::OutOfRange => 3,
            Self::ReadOnly => 4,
            Self::UnknownCommand => 5,
        }
    }

    /// The reason of a code.
    pub fn from_code(code: u8) -> Option<Self> {
        [
            Self::UnknownParameter,
            Self::NotFinite,
            Self::OutOfRange,
            Self::ReadOnly,
            Self::UnknownCommand,
        ]
        .into_iter()
        .find(|r| r.code() == code)
    }

    /// A short description.
    pub fn describe(self) -> &'static str {
        match self {
            Self::UnknownParameter => "unknown parameter",
            Self::NotFinite => "value is not finite",
            Self::OutOfRange => "value out of range",
            Self::ReadOnly => "parameter is read-only",
            Self::UnknownCommand => "unknown command",
        }
    }
}

/// A parameter request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamRequest {
    /// Alive counter.
    pub counter: AliveCounter,
    /// Set or get.
    pub command: Command,
    /// Which parameter.
    pub param: ParamId,
    /// The new value (ignored by get).
    pub value: ParamValue,
    /// Sequence number the acknowledge echoes.
    pub sequence: u8,
}

/// What a node received on its parameter id: a request, or one it cannot read (with the
/// sequence number and the reason, so that it can reject it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParsedRequest {
    /// A well-formed request.
    Request(ParamRequest),
    /// E2E passed but a field is undefined.
    Undefined {
        /// Alive counter.
        counter: AliveCounter,
        /// The parameter code as sent.
        param_code: u8,
        /// Sequence number.
        sequence: u8,
        /// Why it cannot be served.
        reason: RejectReason,
    },
}

impl ParamRequest {
    /// The payload for `node`.
    pub fn emit(&self, node: NodeId) -> [u8; 8] {
        let command = match self.command {
            Command::Set => 1,
            Command::Get => 2,
        };
        let mut bytes = [0u8; 8];
        write_bytes(&mut bytes, 2, &[self.param.code()]);
        write_bytes(&mut bytes, 3, &self.value.to_raw().to_le_bytes());
        write_bytes(&mut bytes, 7, &[self.sequence]);
        seal(FrameId::ParamRequest(node), bytes, self.counter, command)
    }

    /// Reads a payload received by `node`.
    pub fn parse(node: NodeId, payload: &[u8]) -> Result<ParsedRequest, FrameError> {
        let (bytes, counter, flags) = open(FrameId::ParamRequest(node), payload)?;
        let param_code = bytes.get(2).copied().unwrap_or(0);
        let sequence = bytes.get(7).copied().unwrap_or(0);
        let undefined = |reason| ParsedRequest::Undefined {
            counter,
            param_code,
            sequence,
            reason,
        };
        let command = match flags {
            1 => Command::Set,
            2 => Command::Get,
            _ => return Ok(undefined(RejectReason::UnknownCommand)),
        };
        let Some(param) = ParamId::from_code(param_code) else {
            return Ok(undefined(RejectReason::UnknownParameter));
        };
        Ok(ParsedRequest::Request(Self {
            counter,
            command,
            param,
            value: ParamValue::from_raw(param, read_u32(&bytes, 3)),
            sequence,
        }))
    }
}

/// A parameter acknowledge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamAck {
    /// Alive counter.
    pub counter: AliveCounter,
    /// Accepted, or why not.
    pub result: Result<(), RejectReason>,
    /// The parameter code the request named.
    pub param_code: u8,
    /// The value in force after the request (raw bits for an unknown parameter).
    pub value: ParamValue,
    /// Echo of the request's sequence number.
    pub sequence: u8,
}

impl ParamAck {
    /// The parameter, if the code is defined.
    pub fn param(&self) -> Option<ParamId> {
        ParamId::from_code(self.param_code)
    }

    /// The payload for `node`.
    pub fn emit(&self, node: NodeId) -> [u8; 8] {
        let result = match self.result {
            Ok(()) => 0,
            Err(reason) => reason.code(),
        };
        let mut bytes = [0u8; 8];
        write_bytes(&mut bytes, 2, &[self.param_code]);
        write_bytes(&mut bytes, 3, &self.value.to_raw().to_le_bytes());
        write_bytes(&mut bytes, 7, &[self.sequence]);
        seal(FrameId::ParamAck(node), bytes, self.counter, result)
    }

    /// Reads a payload received from `node`.
    pub fn parse(node: NodeId, payload: &[u8]) -> Result<Self, FrameError> {
        let id = FrameId::ParamAck(node);
        let (bytes, counter, flags) = open(id, payload)?;
        let result = match flags {
            0 => Ok(()),
            code => Err(RejectReason::from_code(code).ok_or(FrameError::BadField {
                id: id.raw(),
                field: "result",
                raw: u32::from(code),
            })?),
        };
        let param_code = bytes.get(2).copied().unwrap_or(0);
        let raw = read_u32(&bytes, 3);
        let value = match ParamId::from_code(param_code) {
            Some(param) => ParamValue::from_raw(param, raw),
            None => ParamValue::Count(raw),
        };
        Ok(Self {
            counter,
            result,
            param_code,
            value,
            sequence: bytes.get(7).copied().unwrap_or(0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Node 0, counter 2, set tuning factor (3) to 1.2 (0x3F99999A), sequence 7.
    const SET_TF: [u8; 8] = [0x03, 0x12, 0x03, 0x9a, 0x99, 0x99, 0x3f, 0x07];

    fn request() -> ParamRequest {
        ParamRequest {
            counter: AliveCounter::new(2).unwrap(),
            command: Command::Set,
            param: ParamId::TuningFactor,
            value: ParamValue::Float(1.2),
            sequence: 7,
        }
    }

    #[test]
    fn deconstruct() {
        assert_eq!(
            ParamRequest::parse(NodeId::FRONT, &SET_TF),
            Ok(ParsedRequest::Request(request()))
        );
    }

    #[test]
    fn construct() {
        assert_eq!(request().emit(NodeId::FRONT), SET_TF);
    }

    #[test]
    fn unknown_parameter_is_reported_with_its_sequence() {
        let mut bytes = [0u8; 8];
        bytes[2] = 0x42;
        bytes[7] = 9;
        let bytes = seal(
            FrameId::ParamRequest(NodeId::FRONT),
            bytes,
            AliveCounter::default(),
            1,
        );
        assert!(matches!(
            ParamRequest::parse(NodeId::FRONT, &bytes),
            Ok(ParsedRequest::Undefined {
                param_code: 0x42,
                sequence: 9,
                reason: RejectReason::UnknownParameter,
                ..
            })
        ));
    }

    #[test]
    fn ack_round_trips_with_a_rejection() {
        let ack = ParamAck {
            counter: AliveCounter::new(4).unwrap(),
            result: Err(RejectReason::OutOfRange),
            param_code: ParamId::ValveReseatRatio.code(),
            value: ParamValue::Float(1.0),
            sequence: 200,
        };
        let parsed = ParamAck::parse(NodeId::REAR, &ack.emit(NodeId::REAR)).unwrap();
        assert_eq!(parsed, ack);
        assert_eq!(parsed.param(), Some(ParamId::ValveReseatRatio));
    }

    #[test]
    fn every_code_maps_back_to_its_parameter_and_no_other() {
        for param in ParamId::ALL {
            assert_eq!(ParamId::try_from(param.code()), Ok(param));
        }
        assert_eq!(
            ParamId::try_from(0),
            Err(UndefinedCode {
                field: "parameter",
                code: 0
            })
        );
        assert!(ParamId::try_from(12).is_err());
    }

    #[test]
    fn mode_values_are_exact_codes() {
        for mode in DamperMode::ALL {
            assert_eq!(DamperMode::try_from(mode.code()), Ok(mode));
            assert_eq!(DamperMode::from_value(mode.to_value()), Some(mode));
        }
        assert_eq!(
            DamperMode::from_value(ParamValue::Float(1.0)),
            Some(DamperMode::Sequential)
        );
        assert_eq!(DamperMode::from_value(ParamValue::Float(0.5)), None);
        assert_eq!(DamperMode::from_value(ParamValue::Float(f32::NAN)), None);
        assert_eq!(DamperMode::from_value(ParamValue::Count(2)), None);
        assert!(DamperMode::try_from(2).is_err());
    }

    #[test]
    fn counts_travel_as_integers() {
        let ack = ParamAck {
            counter: AliveCounter::default(),
            result: Ok(()),
            param_code: ParamId::StepCount.code(),
            value: ParamValue::Count(100_000),
            sequence: 1,
        };
        let parsed = ParamAck::parse(NodeId::FRONT, &ack.emit(NodeId::FRONT)).unwrap();
        assert_eq!(parsed.value, ParamValue::Count(100_000));
    }
}
