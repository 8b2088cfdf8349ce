//! End-to-end protection in the manner of AUTOSAR E2E Profile 11 (the CAN form of Profile 1),
//! variant "DataID both": CRC-8 with the SAE J1850 polynomial 0x1D, over the Data ID (low
//! byte, then high byte, not transmitted) followed by payload bytes 1..8; the CRC goes in
//! byte 0, the alive counter (0..=14) in the low nibble of byte 1. Checked against the
//! profile's published example (Data ID 0x123, zero payload: CRC 0xCC at counter 0, 0x91 at
//! counter 1).
//!
//! Beyond the profile: the high nibble of byte 1 carries frame flags (still CRC-protected).

use crc::{Algorithm, Crc};

use crate::fd::any::FrameFormat;

/// The CRC as Profile 11 computes it: polynomial 0x1D, start 0x00, no final XOR (the net
/// effect of AUTOSAR's `Crc_CalculateCRC8` with start value 0x00).
pub const E2E_P11_CRC8: Algorithm<u8> = Algorithm {
    width: 8,
    poly: 0x1d,
    init: 0x00,
    refin: false,
    refout: false,
    xorout: 0x00,
    check: 0x37,
    residue: 0x00,
};

const CRC: Crc<u8> = Crc::<u8>::new(&E2E_P11_CRC8);

/// Largest alive-counter value; the counter wraps from 14 to 0 (15 is not used).
pub const COUNTER_MAX: u8 = 14;

/// A 4-bit alive counter, 0..=14.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AliveCounter(u8);

impl AliveCounter {
    /// A counter, if `value` is in range.
    pub fn new(value: u8) -> Option<Self> {
        (value <= COUNTER_MAX).then_some(Self(value))
    }

    /// The counter of the step with this index (step mod 15).
    pub fn for_step(step: u64) -> Self {
        Self((step % (u64::from(COUNTER_MAX) + 1)) as u8)
    }

    /// The value.
    pub fn value(self) -> u8 {
        self.0
    }

    /// The next counter, wrapping 14 -> 0.
    pub fn next(self) -> Self {
        Self(if self.0 >= COUNTER_MAX { 0 } else { self.0 + 1 })
    }

    /// How far `self` is ahead of `earlier` (mod 15), 0..=14.
    pub fn delta_from(self, earlier: Self) -> u8 {
        (self.0 + COUNTER_MAX + 1 - earlier.0) % (COUNTER_MAX + 1)
    }
}

impl From<AliveCounter> for u8 {
    fn from(counter: AliveCounter) -> Self {
        counter.value()
    }
}

/// CRC of a payload for a Data ID: over `[id_lo, id_hi, payload[1..]]`.
pub fn crc(data_id: u16, payload: &[u8]) -> u8 {
    let mut digest = CRC.digest();
    digest.update(&data_id.to_le_bytes());
    digest.update(payload.get(1..).unwrap_or(&[]));
    digest.finalize()
}

/// Writes counter and flags into byte 1 and the CRC into byte 0.
pub fn protect(data_id: u16, payload: &mut [u8], counter: AliveCounter, flags: u8) {
    if let Some(byte) = payload.get_mut(1) {
        *byte = (counter.value() & 0x0f) | (flags << 4);
    }
    let value = crc(data_id, payload);
    if let Some(byte) = payload.get_mut(0) {
        *byte = value;
    }
}

/// Why a payload failed its E2E check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eError {
    /// The CRC does not match the payload.
    CrcMismatch {
        /// The CRC computed over the payload.
        expected: u8,
        /// The CRC the payload carries.
        received: u8,
    },
    /// The CRC matches but the counter is 15, which the profile never sends.
    CounterOutOfRange,
}

/// Checks the CRC and reads counter and flags.
pub fn verify(data_id: u16, payload: &[u8]) -> Result<(AliveCounter, u8), E2eError> {
    let expected = crc(data_id, payload);
    let received = payload.first().copied().unwrap_or(!expected);
    if expected != received {
        return Err(E2eError::CrcMismatch { expected, received });
    }
    let byte = payload.get(1).copied().unwrap_or(0);
    let counter = AliveCounter::new(byte & 0x0f).ok_or(E2eError::CounterOutOfRange)?;
    Ok((counter, byte >> 4))
}

/// What the receiver concluded about one reception cycle (AUTOSAR's check states).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eCheck {
    /// The next counter: new data, nothing lost.
    Ok,
    /// New data, but `lost` frames were skipped (delta counter 2..=max_delta).
    OkSomeLost {
        /// Frames missing since the last good one.
        lost: u8,
    },
    /// The same counter as last time: a repeated (stale) frame.
    Repeated,
    /// Counter jumped by more than allowed: treat as a new sequence.
    WrongSequence,
    /// Nothing arrived in this cycle.
    NoNewData,
    /// The CRC or the counter range is wrong: the frame is corrupt (see [`verify`]).
    Error,
}

/// The receiving side's counter check for one Data ID, in either frame set: the classic set's
/// 4-bit alive counter (15 values, 0..=14) or the FD set's 8-bit counter (256 values). One
/// check for both, so that the check states mean the same on either bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct E2eReceiver {
    last: Option<u8>,
    max_delta: u8,
    /// How many values the counter takes before it wraps.
    counter_values: u16,
}

impl E2eReceiver {
    /// A receiver of the classic set's alive counter that accepts up to `max_delta - 1` lost
    /// frames between two good ones (`max_delta` is clamped to 1..=14).
    pub fn new(max_delta: u8) -> Self {
        Self::for_format(FrameFormat::Classic, max_delta)
    }

    /// A receiver of `format`'s counter that accepts up to `max_delta - 1` lost frames between
    /// two good ones (`max_delta` is clamped to 1..=14 on the classic set, 1..=254 on FD).
    pub fn for_format(format: FrameFormat, max_delta: u8) -> Self {
        let (counter_values, largest_delta) = match format {
            FrameFormat::Classic => (u16::from(COUNTER_MAX) + 1, COUNTER_MAX),
            FrameFormat::Fd => (256, 254),
        };
        Self {
            last: None,
            max_delta: max_delta.clamp(1, largest_delta),
            counter_values,
        }
    }

    /// Classifies a received frame's counter (after its CRC passed): an [`AliveCounter`] on
    /// the classic set, the raw 8-bit counter on the FD set.
    pub fn check(&mut self, counter: impl Into<u8>) -> E2eCheck {
        let counter = counter.into();
        let Some(last) = self.last else {
            self.last = Some(counter);
            return E2eCheck::Ok;
        };
        let values = self.counter_values;
        let ahead = (u16::from(counter) + values - u16::from(last) % values) % values;
        let delta = u8::try_from(ahead).unwrap_or(u8::MAX);
        let status = match delta {
            0 => return E2eCheck::Repeated,
            1 => E2eCheck::Ok,
            d if d <= self.max_delta => E2eCheck::OkSomeLost { lost: d - 1 },
            _ => E2eCheck::WrongSequence,
        };
        self.last = Some(counter);
        status
    }

    /// Forgets the last counter (after a failsafe, the next frame starts a new sequence).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_published_profile_11_examples() {
        // AUTOSAR E2E Profile 11, DataIDMode BOTH, Data ID 0x123, 8-byte zero payload.
        let mut payload = [0u8; 8];
        protect(0x123, &mut payload, AliveCounter(0), 0);
        assert_eq!(payload, [0xcc, 0, 0, 0, 0, 0, 0, 0]);
        protect(0x123, &mut payload, AliveCounter(1), 0);
        assert_eq!(payload, [0x91, 0x01, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn crc_algorithm_check_value() {
        assert_eq!(CRC.checksum(b"123456789"), 0x37);
    }

    #[test]
    fn verify_rejects_a_flipped_bit() {
        let mut payload = [0u8, 0, 1, 2, 3, 4, 5, 6];
        protect(0x101, &mut payload, AliveCounter(7), 0b0101);
        assert_eq!(verify(0x101, &payload), Ok((AliveCounter(7), 0b0101)));
        payload[4] ^= 0x10;
        assert!(verify(0x101, &payload).is_err());
    }

    #[test]
    fn same_payload_under_another_data_id_fails() {
        let mut payload = [0u8; 8];
        protect(0x100, &mut payload, AliveCounter(3), 0);
        assert!(verify(0x101, &payload).is_err());
    }

    #[test]
    fn receiver_tells_the_check_states_apart() {
        let mut rx = E2eReceiver::new(3);
        assert_eq!(rx.check(AliveCounter(13)), E2eCheck::Ok);
        assert_eq!(rx.check(AliveCounter(14)), E2eCheck::Ok);
        assert_eq!(rx.check(AliveCounter(0)), E2eCheck::Ok, "wraps 14 -> 0");
        assert_eq!(rx.check(AliveCounter(0)), E2eCheck::Repeated);
        assert_eq!(rx.check(AliveCounter(2)), E2eCheck::OkSomeLost { lost: 1 });
        assert_eq!(rx.check(AliveCounter(9)), E2eCheck::WrongSequence);
        assert_eq!(rx.check(AliveCounter(10)), E2eCheck::Ok, "resynchronised");
    }

    #[test]
    fn counter_follows_the_step_modulo_15() {
        assert_eq!(AliveCounter::for_step(0).value(), 0);
        assert_eq!(AliveCounter::for_step(14).value(), 14);
        assert_eq!(AliveCounter::for_step(15).value(), 0);
        assert_eq!(AliveCounter(14).next(), AliveCounter(0));
        assert_eq!(AliveCounter::new(15), None);
    }
}
