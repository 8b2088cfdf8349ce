//! Force (0x180 + node, node -> host): the strut force at the exchange instant, its slope and
//! the node's state. The alive counter echoes the Motion frame it answers.
//!
//! | byte | content |
//! | --- | --- |
//! | 0 | E2E CRC-8 |
//! | 1 | bits 0-3 counter (echo); bit 4 relief open; bit 5 failsafe; bit 6 fault; bit 7 saturated |
//! | 2-4 | F_D, i24, 0.01 N per count (+-83.9 kN) |
//! | 5-6 | slope dF_D/d(dZ), u16, 2 N s/m per count (0..131 kN s/m) |
//! | 7 | gas-column part F_a of F_D, i8, 1 N per count (+-127 N) |
//!
//! "fault" means the force is not to be trusted: the strut bottomed out, or the node had no
//! valid Motion for this step and extrapolated.

use super::{flag, open, seal, FrameError};
use crate::e2e::AliveCounter;
use crate::id::{FrameId, NodeId};
use crate::scaling::{read_i24, write_i24, Quantised, SignedField, UnsignedField};

/// F_D on the wire.
pub const FORCE: SignedField = SignedField {
    bits: 24,
    scale: 0.01,
};
/// Slope on the wire.
pub const SLOPE: UnsignedField = UnsignedField {
    bits: 16,
    scale: 2.0,
};
/// Gas force on the wire.
pub const GAS_FORCE: SignedField = SignedField {
    bits: 8,
    scale: 1.0,
};
/// Flag: the relief valve is open.
pub const FLAG_RELIEF_OPEN: u8 = 0b0001;
/// Flag: the node is in failsafe (its valve is in the failsafe state).
pub const FLAG_FAILSAFE: u8 = 0b0010;
/// Flag: the force is not trustworthy (bottomed out, or no valid Motion this step).
pub const FLAG_FAULT: u8 = 0b0100;
/// Flag: a value was clamped to its field's range.
pub const FLAG_SATURATED: u8 = 0b1000;

/// A Force frame's content.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Force {
    /// Echo of the Motion frame's counter.
    pub counter: AliveCounter,
    /// Strut force F_D [N].
    pub force_n: f32,
    /// dF_D/d(dZ) [N s/m].
    pub slope_n_s_per_m: f32,
    /// Gas-column part of F_D [N].
    pub gas_force_n: f32,
    /// Relief valve open.
    pub relief_open: bool,
    /// Node in failsafe.
    pub failsafe: bool,
    /// Force not trustworthy.
    pub fault: bool,
    /// A value was clamped on the way (set by [`Force::emit`]).
    pub saturated: bool,
}

impl Force {
    /// The payload for `node`, and the values as the receiver will read them.
    pub fn emit(&self, node: NodeId) -> ([u8; 8], Self) {
        let (force, q1) = FORCE.encode(self.force_n);
        let (slope, q2) = SLOPE.encode(self.slope_n_s_per_m);
        let (gas, q3) = GAS_FORCE.encode(self.gas_force_n);
        let quality = q1.worst(q2).worst(q3);
        let saturated = self.saturated || quality != Quantised::Exact;
        let mut bytes = [0u8; 8];
        write_i24(&mut bytes, 2, force);
        super::write_bytes(&mut bytes, 5, &(slope as u16).to_le_bytes());
        super::write_bytes(&mut bytes, 7, &[(gas as i8) as u8]);
        let flags = flag(self.relief_open, FLAG_RELIEF_OPEN)
            | flag(self.failsafe, FLAG_FAILSAFE)
            | flag(self.fault || quality == Quantised::Invalid, FLAG_FAULT)
            | flag(saturated, FLAG_SATURATED);
        let bytes = seal(FrameId::Force(node), bytes, self.counter, flags);
        let received = Self::from_fields(self.counter, &bytes, flags);
        (bytes, received)
    }

    /// Reads a payload received from `node`.
    pub fn parse(node: NodeId, payload: &[u8]) -> Result<Self, FrameError> {
        let (bytes, counter, flags) = open(FrameId::Force(node), payload)?;
        Ok(Self::from_fields(counter, &bytes, flags))
    }

    fn from_fields(counter: AliveCounter, bytes: &[u8; 8], flags: u8) -> Self {
        Self {
            counter,
            force_n: FORCE.decode(read_i24(bytes, 2)),
            slope_n_s_per_m: SLOPE.decode(u32::from(super::read_u16(bytes, 5))),
            gas_force_n: GAS_FORCE.decode(i32::from(bytes.get(7).copied().unwrap_or(0) as i8)),
            relief_open: flags & FLAG_RELIEF_OPEN != 0,
            failsafe: flags & FLAG_FAILSAFE != 0,
            fault: flags & FLAG_FAULT != 0,
            saturated: flags & FLAG_SATURATED != 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Node 1, counter 3, relief open; F = 1226.40 N = 122640 counts = 0x01DF10; slope 0;
    // gas -5 N. CRC computed independently over [0x81, 0x01, bytes 1..8].
    const FRAME: [u8; 8] = [0x83, 0x13, 0x10, 0xdf, 0x01, 0x00, 0x00, 0xfb];

    fn force() -> Force {
        Force {
            counter: AliveCounter::new(3).unwrap(),
            force_n: 1226.4,
            slope_n_s_per_m: 0.0,
            gas_force_n: -5.0,
            relief_open: true,
            failsafe: false,
            fault: false,
            saturated: false,
        }
    }

    #[test]
    fn deconstruct() {
        let parsed = Force::parse(NodeId::REAR, &FRAME).unwrap();
        assert!((parsed.force_n - 1226.4).abs() < 1e-3);
        assert_eq!(parsed.gas_force_n, -5.0);
        assert!(parsed.relief_open && !parsed.failsafe && !parsed.fault && !parsed.saturated);
        assert_eq!(parsed.counter.value(), 3);
    }

    #[test]
    fn construct() {
        assert_eq!(force().emit(NodeId::REAR).0, FRAME);
    }

    #[test]
    fn slope_rounds_to_two_newton_seconds_per_metre() {
        let (bytes, sent) = Force {
            slope_n_s_per_m: 18594.9,
            ..force()
        }
        .emit(NodeId::REAR);
        assert_eq!(sent.slope_n_s_per_m, 18594.0);
        assert_eq!(Force::parse(NodeId::REAR, &bytes).unwrap(), sent);
    }

    #[test]
    fn oversized_gas_force_saturates_and_flags() {
        let (_, sent) = Force {
            gas_force_n: -400.0,
            ..force()
        }
        .emit(NodeId::REAR);
        assert_eq!(sent.gas_force_n, -128.0);
        assert!(sent.saturated);
    }
}
