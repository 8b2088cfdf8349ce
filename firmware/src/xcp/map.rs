//! The node's XCP memory map: where each characteristic and measurement lives.
//!
//! Every address is derived from a table, never written twice:
//! - the parameter block at [`PARAMETER_BASE`] holds one 4-byte word per entry of
//!   [`ParamId::ALL`] (the protocol's one parameter table), in its order: an IEEE-754 f32, or a
//!   u32 for counts, little-endian (XCP's Intel byte order);
//! - the measurement block at [`MEASUREMENT_BASE`] holds one word per entry of
//!   [`Measurement::ALL`];
//! - the identification block at [`IDENTIFICATION_BASE`] holds the A2L's name that GET_ID
//!   announces.
//!
//! The A2L (`damper-host a2l`) is generated from the same tables.

use damper_protocol::frame::param::ParamId;

/// Bytes per characteristic or measurement word.
pub const WORD_BYTES: u32 = 4;
/// Address of the first parameter word.
pub const PARAMETER_BASE: u32 = 0x0001_0000;
/// Address of the first measurement word.
pub const MEASUREMENT_BASE: u32 = 0x0002_0000;
/// Address of the identification string (GET_ID).
pub const IDENTIFICATION_BASE: u32 = 0x0003_0000;
/// End (exclusive) of the identification block: read only, like the measurements.
pub const IDENTIFICATION_END: u32 = 0x0003_0100;

/// A node value that calibration tools can record (read only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Measurement {
    /// Relative velocity dZ of the last exchange [m/s].
    RelativeVelocityMPerS,
    /// Relative displacement Z of the last exchange [m].
    RelativeDisplacementM,
    /// Damper force of the last exchange [N].
    ForceN,
    /// Local slope dF/d(dZ) of the last exchange [N s/m].
    SlopeNSPerM,
    /// Gas-column force of the last exchange [N].
    GasForceN,
    /// Relief-valve opening, 0 (closed) to 1 (open).
    ValveOpening,
    /// Node state code (0 = Init, 1 = Run, 2 = Failsafe).
    State,
    /// Motion frames answered.
    Answered,
    /// Motion frames that failed E2E.
    Corrupt,
    /// Motion frames lost (counter gaps).
    Lost,
    /// Motion frames repeated.
    Repeated,
    /// Wrong-sequence events.
    WrongSequence,
    /// Motion frames flagged invalid.
    InvalidSamples,
    /// Entries into failsafe.
    WatchdogTrips,
    /// Parameter requests and XCP calibration writes refused.
    RejectedParams,
    /// Frames the controller had no room for.
    TransmitDropped,
}

impl Measurement {
    /// Every measurement, in address order.
    pub const ALL: [Self; 16] = [
        Self::RelativeVelocityMPerS,
        Self::RelativeDisplacementM,
        Self::ForceN,
        Self::SlopeNSPerM,
        Self::GasForceN,
        Self::ValveOpening,
        Self::State,
        Self::Answered,
        Self::Corrupt,
        Self::Lost,
        Self::Repeated,
        Self::WrongSequence,
        Self::InvalidSamples,
        Self::WatchdogTrips,
        Self::RejectedParams,
        Self::TransmitDropped,
    ];

    /// Whether the value is a u32 count rather than an f32.
    pub fn is_count(self) -> bool {
        !matches!(
            self,
            Self::RelativeVelocityMPerS
                | Self::RelativeDisplacementM
                | Self::ForceN
                | Self::SlopeNSPerM
                | Self::GasForceN
                | Self::ValveOpening
        )
    }

    /// The A2L name.
    pub fn name(self) -> &'static str {
        match self {
            Self::RelativeVelocityMPerS => "dZ",
            Self::RelativeDisplacementM => "Z",
            Self::ForceN => "force",
            Self::SlopeNSPerM => "slope",
            Self::GasForceN => "gas_force",
            Self::ValveOpening => "valve_opening",
            Self::State => "state",
            Self::Answered => "answered",
            Self::Corrupt => "corrupt",
            Self::Lost => "lost",
            Self::Repeated => "repeated",
            Self::WrongSequence => "wrong_sequence",
            Self::InvalidSamples => "invalid_samples",
            Self::WatchdogTrips => "watchdog_trips",
            Self::RejectedParams => "rejected_params",
            Self::TransmitDropped => "transmit_dropped",
        }
    }

    /// The physical unit ("" for counts and ratios).
    pub fn unit(self) -> &'static str {
        match self {
            Self::RelativeVelocityMPerS => "m/s",
            Self::RelativeDisplacementM => "m",
            Self::ForceN | Self::GasForceN => "N",
            Self::SlopeNSPerM => "N s/m",
            _ => "",
        }
    }

    /// Its address.
    pub fn address(self) -> u32 {
        MEASUREMENT_BASE + WORD_BYTES * index_of(&Self::ALL, self)
    }
}

/// The address of a parameter's word.
pub fn parameter_address(param: ParamId) -> u32 {
    PARAMETER_BASE + WORD_BYTES * index_of(&ParamId::ALL, param)
}

fn index_of<T: PartialEq, const N: usize>(table: &[T; N], item: T) -> u32 {
    let index = table.iter().position(|t| *t == item).unwrap_or(0);
    u32::try_from(index).unwrap_or(0)
}

/// The A2L name of a parameter.
pub fn parameter_name(param: ParamId) -> &'static str {
    match param {
        ParamId::Mode => "mode",
        ParamId::ReliefPressurePa => "relief_pressure",
        ParamId::TuningFactor => "tuning_factor",
        ParamId::ValveTimeConstantS => "valve_time_constant",
        ParamId::ValveReseatRatio => "valve_reseat_ratio",
        ParamId::SpringStiffnessNPerM => "spring_stiffness",
        ParamId::WatchdogPeriods => "watchdog_periods",
        ParamId::ForceCapN => "force_cap",
        ParamId::StepCount => "step_count",
        ParamId::Resync => "resync",
        ParamId::ExchangePeriodUs => "exchange_period",
    }
}

/// The physical unit of a parameter ("" for counts, codes and ratios).
pub fn parameter_unit(param: ParamId) -> &'static str {
    match param {
        ParamId::ReliefPressurePa => "Pa",
        ParamId::ValveTimeConstantS => "s",
        ParamId::SpringStiffnessNPerM => "N/m",
        ParamId::ForceCapN => "N",
        ParamId::ExchangePeriodUs => "us",
        ParamId::Mode
        | ParamId::TuningFactor
        | ParamId::ValveReseatRatio
        | ParamId::WatchdogPeriods
        | ParamId::StepCount
        | ParamId::Resync => "",
    }
}

/// What a word of the map holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Word {
    /// A parameter of the protocol's table.
    Parameter(ParamId),
    /// A measurement.
    Measurement(Measurement),
}

impl Word {
    /// The word at `address` (aligned or not) and the byte offset of `address` in it.
    pub fn at(address: u32) -> Option<(Self, u32)> {
        let offset = address % WORD_BYTES;
        let word = |base: u32| address.checked_sub(base).map(|d| d / WORD_BYTES);
        if let Some(param) =
            word(PARAMETER_BASE).and_then(|i| ParamId::ALL.get(usize::try_from(i).ok()?).copied())
        {
            return Some((Self::Parameter(param), offset));
        }
        word(MEASUREMENT_BASE)
            .and_then(|i| Measurement::ALL.get(usize::try_from(i).ok()?).copied())
            .map(|m| (Self::Measurement(m), offset))
    }
}

/// The A2L's name for `node`: the project announces it with GET_ID, and `damper-host a2l`
/// writes it as the A2L's PROJECT name.
pub fn a2l_name(node: damper_protocol::NodeId) -> &'static str {
    match node.value() {
        0 => "DamperNodeFront",
        1 => "DamperNodeRear",
        _ => "DamperNode",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_maps_back_to_its_address() {
        for param in ParamId::ALL {
            assert_eq!(
                Word::at(parameter_address(param)),
                Some((Word::Parameter(param), 0))
            );
            assert_eq!(
                Word::at(parameter_address(param) + 3),
                Some((Word::Parameter(param), 3))
            );
        }
        for m in Measurement::ALL {
            assert_eq!(Word::at(m.address()), Some((Word::Measurement(m), 0)));
        }
        assert_eq!(parameter_address(ParamId::Mode), PARAMETER_BASE);
        assert_eq!(parameter_address(ParamId::ReliefPressurePa), 0x0001_0004);
        assert_eq!(Measurement::ForceN.address(), 0x0002_0008);
    }

    #[test]
    fn addresses_outside_the_blocks_are_unmapped() {
        assert_eq!(Word::at(PARAMETER_BASE - 1), None);
        assert_eq!(Word::at(PARAMETER_BASE + 4 * 11), None);
        assert_eq!(Word::at(MEASUREMENT_BASE + 4 * 16), None);
        assert_eq!(Word::at(0), None);
        assert_eq!(Word::at(u32::MAX), None);
    }
}
