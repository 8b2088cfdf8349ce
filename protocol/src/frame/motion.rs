//! Motion (0x100 + node, host -> node): the strut's relative velocity and displacement at the
//! exchange instant.
//!
//! | byte | content |
//! | --- | --- |
//! | 0 | E2E CRC-8 |
//! | 1 | bits 0-3 alive counter; bit 4 a value saturated; bit 5 a value was NaN (sent as 0) |
//! | 2-4 | dZ, i24, 1e-5 m/s per count (+-83.9 m/s) |
//! | 5-7 | Z, i24, 1e-6 m per count (+-8.39 m) |

use super::{flag, open, seal, FrameError};
use crate::e2e::AliveCounter;
use crate::id::{FrameId, NodeId};
use crate::scaling::{read_i24, write_i24, Quantised, SignedField};

/// dZ on the wire.
pub const RELATIVE_VELOCITY: SignedField = SignedField {
    bits: 24,
    scale: 1.0e-5,
};
/// Z on the wire.
pub const RELATIVE_DISPLACEMENT: SignedField = SignedField {
    bits: 24,
    scale: 1.0e-6,
};
/// Flag: a value was clamped to its field's range.
pub const FLAG_SATURATED: u8 = 0b0001;
/// Flag: a value was NaN and was sent as 0; the receiver must not use the frame's values.
pub const FLAG_INVALID: u8 = 0b0010;

/// A Motion frame's content.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Alive counter (the exchange step mod 15).
    pub counter: AliveCounter,
    /// Relative velocity dZ [m/s].
    pub relative_velocity_m_s: f32,
    /// Relative displacement Z [m].
    pub relative_displacement_m: f32,
    /// A value was clamped on the way (set by [`Motion::emit`], read by [`Motion::parse`]).
    pub saturated: bool,
    /// A value was NaN; dZ and Z are 0 and must not be used.
    pub invalid: bool,
}

impl Motion {
    /// A Motion with the given values; the flags are set by encoding.
    pub fn new(
        counter: AliveCounter,
        relative_velocity_m_s: f32,
        relative_displacement_m: f32,
    ) -> Self {
        Self {
            counter,
            relative_velocity_m_s,
            relative_displacement_m,
            saturated: false,
            invalid: false,
        }
    }

    /// The payload for `node`, and the values as the receiver will read them.
    pub fn emit(&self, node: NodeId) -> ([u8; 8], Self) {
        let (dz, q1) = RELATIVE_VELOCITY.encode(self.relative_velocity_m_s);
        let (z, q2) = RELATIVE_DISPLACEMENT.encode(self.relative_displacement_m);
        let quality = q1.worst(q2);
        let invalid = quality == Quantised::Invalid || self.invalid;
        let saturated = quality == Quantised::Saturated || self.saturated;
        let (dz, z) = if invalid { (0, 0) } else { (dz, z) };
        let mut bytes = [0u8; 8];
        write_i24(&mut bytes, 2, dz);
        write_i24(&mut bytes, 5, z);
        let flags = flag(saturated, FLAG_SATURATED) | flag(invalid, FLAG_INVALID);
        let bytes = seal(FrameId::Motion(node), bytes, self.counter, flags);
        (
            bytes,
            Self {
                counter: self.counter,
                relative_velocity_m_s: RELATIVE_VELOCITY.decode(dz),
                relative_displacement_m: RELATIVE_DISPLACEMENT.decode(z),
                saturated,
                invalid,
            },
        )
    }

    /// Reads a payload received for `node`.
    pub fn parse(node: NodeId, payload: &[u8]) -> Result<Self, FrameError> {
        let (bytes, counter, flags) = open(FrameId::Motion(node), payload)?;
        Ok(Self {
            counter,
            relative_velocity_m_s: RELATIVE_VELOCITY.decode(read_i24(&bytes, 2)),
            relative_displacement_m: RELATIVE_DISPLACEMENT.decode(read_i24(&bytes, 5)),
            saturated: flags & FLAG_SATURATED != 0,
            invalid: flags & FLAG_INVALID != 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // dZ = 0.5 m/s = 50000 counts = 0x00C350; Z = -0.01 m = -10000 counts = 0xFFD8F0.
    const FRAME: [u8; 8] = [0x7f, 0x03, 0x50, 0xc3, 0x00, 0xf0, 0xd8, 0xff];

    fn counter(value: u8) -> AliveCounter {
        AliveCounter::new(value).unwrap()
    }

    #[test]
    fn deconstruct() {
        let motion = Motion::parse(NodeId::FRONT, &FRAME).unwrap();
        assert_eq!(motion.counter, counter(3));
        assert!((motion.relative_velocity_m_s - 0.5).abs() < 1e-6);
        assert!((motion.relative_displacement_m + 0.01).abs() < 1e-7);
        assert!(!motion.saturated && !motion.invalid);
    }

    #[test]
    fn construct() {
        let (bytes, _) = Motion::new(counter(3), 0.5, -0.01).emit(NodeId::FRONT);
        assert_eq!(bytes, FRAME);
    }

    #[test]
    fn rejects_another_nodes_frame() {
        assert!(matches!(
            Motion::parse(NodeId::REAR, &FRAME),
            Err(FrameError::E2e { id: 0x101, .. })
        ));
    }

    #[test]
    fn rejects_a_short_frame() {
        assert_eq!(
            Motion::parse(NodeId::FRONT, &FRAME[..7]),
            Err(FrameError::WrongLength { id: 0x100, len: 7 })
        );
    }

    #[test]
    fn saturates_and_flags_out_of_range_values() {
        let (bytes, sent) = Motion::new(counter(0), 100.0, 0.0).emit(NodeId::FRONT);
        assert!(sent.saturated);
        let received = Motion::parse(NodeId::FRONT, &bytes).unwrap();
        assert!(received.saturated);
        assert!((received.relative_velocity_m_s - 83.886_07).abs() < 1e-3);
    }

    #[test]
    fn nan_is_sent_as_invalid_zero() {
        let (bytes, _) = Motion::new(counter(0), f32::NAN, 0.2).emit(NodeId::FRONT);
        let received = Motion::parse(NodeId::FRONT, &bytes).unwrap();
        assert!(received.invalid);
        assert_eq!(received.relative_velocity_m_s, 0.0);
        assert_eq!(received.relative_displacement_m, 0.0);
    }
}
