//! End-to-end protection of the FD frames in the manner of AUTOSAR E2E Profile 5: a CRC-16
//! (CRC-16/CCITT-FALSE: polynomial 0x1021, start 0xFFFF, no reflection, no final XOR; check
//! value 0x29B1 for "123456789") in bytes 0-1 (low byte first), an 8-bit counter (0-255,
//! wrapping 255 -> 0) in byte 2. The CRC covers the payload from byte 2 to its end, then the
//! 16-bit Data ID (low byte, then high byte; not transmitted). The Data ID is the frame id,
//! as in the classic set, so a frame received on another id fails its CRC.
//!
//! Checked against the check value and against Profile 5's examples for Data ID 0x1234 with a
//! zero payload (8 bytes, header at offset 0: CRC 0xCA1C; 16 bytes, header at byte 8: CRC
//! 0x9128), as the tests of a public Rust implementation of the profile reproduce them (the
//! AUTOSAR document itself could not be read here).

use crc::{Crc, CRC_16_IBM_3740};

/// CRC-16/CCITT-FALSE (in the `crc` crate's catalogue as CRC-16/IBM-3740).
const CRC: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);

/// Bytes of the E2E header: CRC (2) and counter (1).
pub const HEADER_LEN: usize = 3;

/// The Profile 5 CRC of a payload whose header starts at byte `offset`: over the bytes before
/// the header, the bytes after the CRC, then the Data ID (low byte, high byte).
pub fn crc_at(data_id: u16, payload: &[u8], offset: usize) -> u16 {
    let mut digest = CRC.digest();
    digest.update(payload.get(..offset).unwrap_or(&[]));
    digest.update(payload.get(offset.saturating_add(2)..).unwrap_or(&[]));
    digest.update(&data_id.to_le_bytes());
    digest.finalize()
}

/// The CRC of one of our payloads (header at byte 0).
pub fn crc(data_id: u16, payload: &[u8]) -> u16 {
    crc_at(data_id, payload, 0)
}

/// Writes the counter into byte 2 and the CRC into bytes 0-1 (header at byte 0).
pub fn protect(data_id: u16, payload: &mut [u8], counter: u8) {
    if let Some(byte) = payload.get_mut(2) {
        *byte = counter;
    }
    let [lo, hi] = crc(data_id, payload).to_le_bytes();
    if let Some(byte) = payload.get_mut(0) {
        *byte = lo;
    }
    if let Some(byte) = payload.get_mut(1) {
        *byte = hi;
    }
}

/// The CRC did not match: what was computed and what the payload carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CrcMismatch {
    /// The CRC computed over the payload.
    pub expected: u16,
    /// The CRC the payload carries.
    pub received: u16,
}

/// Checks the CRC (header at byte 0) and returns the counter.
pub fn verify(data_id: u16, payload: &[u8]) -> Result<u8, CrcMismatch> {
    let expected = crc(data_id, payload);
    let received = match (payload.first(), payload.get(1)) {
        (Some(&lo), Some(&hi)) => u16::from_le_bytes([lo, hi]),
        _ => !expected,
    };
    if expected != received {
        return Err(CrcMismatch { expected, received });
    }
    Ok(payload.get(2).copied().unwrap_or(0))
}

/// The counter of the exchange step with this index (step mod 256).
pub fn counter_for_step(step: u64) -> u8 {
    (step % 256) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::e2e::{E2eCheck, E2eReceiver};
    use crate::fd::any::FrameFormat;

    #[test]
    fn the_crc_is_crc16_ccitt_false() {
        assert_eq!(CRC.checksum(b"123456789"), 0x29b1);
    }

    #[test]
    fn crc_matches_the_profile_5_examples() {
        // Data ID 0x1234, 8 zero bytes, header at offset 0, counter 0: CRC 0xCA1C.
        let mut payload = [0u8; 8];
        protect(0x1234, &mut payload, 0);
        assert_eq!(payload, [0x1c, 0xca, 0, 0, 0, 0, 0, 0]);
        assert_eq!(verify(0x1234, &payload), Ok(0));
        // 16 zero bytes, header at byte 8: CRC 0x9128.
        assert_eq!(crc_at(0x1234, &[0u8; 16], 8), 0x9128);
    }

    #[test]
    fn every_single_bit_flip_is_detected() {
        let mut payload = [0u8; 24];
        for (i, byte) in payload.iter_mut().enumerate().skip(3) {
            *byte = (i as u8).wrapping_mul(37);
        }
        protect(0x181, &mut payload, 200);
        assert_eq!(verify(0x181, &payload), Ok(200));
        for bit in 0..payload.len() * 8 {
            let mut flipped = payload;
            flipped[bit / 8] ^= 1 << (bit % 8);
            assert!(verify(0x181, &flipped).is_err(), "bit {bit}");
        }
    }

    #[test]
    fn another_data_id_fails() {
        let mut payload = [0u8; 12];
        protect(0x100, &mut payload, 5);
        assert!(verify(0x101, &payload).is_err());
        assert!(verify(0x100, &payload[..2]).is_err());
    }

    #[test]
    fn receiver_tells_the_check_states_apart_over_8_bits() {
        let mut rx = E2eReceiver::for_format(FrameFormat::Fd, 3);
        assert_eq!(rx.check(254), E2eCheck::Ok);
        assert_eq!(rx.check(255), E2eCheck::Ok);
        assert_eq!(rx.check(0), E2eCheck::Ok, "wraps 255 -> 0");
        assert_eq!(rx.check(0), E2eCheck::Repeated);
        assert_eq!(rx.check(2), E2eCheck::OkSomeLost { lost: 1 });
        assert_eq!(rx.check(9), E2eCheck::WrongSequence);
        assert_eq!(rx.check(10), E2eCheck::Ok, "resynchronised");
        rx.reset();
        assert_eq!(rx.check(77), E2eCheck::Ok);
        assert_eq!(counter_for_step(256 + 7), 7);
    }
}
