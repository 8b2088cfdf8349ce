//! The frames, one module each: a typed message on one side, the 8-byte payload on the other.

pub mod force;
pub mod heartbeat;
pub mod motion;
pub mod param;

use core::fmt;

use crate::e2e::{self, AliveCounter, E2eError};
use crate::id::FrameId;

/// Every frame of the protocol has 8 data bytes.
pub const PAYLOAD_LEN: usize = 8;

/// Why a payload could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The payload is not 8 bytes long.
    WrongLength {
        /// Frame identifier.
        id: u16,
        /// Length received.
        len: usize,
    },
    /// The E2E check failed.
    E2e {
        /// Frame identifier.
        id: u16,
        /// What failed.
        error: E2eError,
    },
    /// A field holds a value the protocol does not define.
    BadField {
        /// Frame identifier.
        id: u16,
        /// Which field.
        field: &'static str,
        /// The raw value.
        raw: u32,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::WrongLength { id, len } => {
                write!(
                    f,
                    "frame 0x{id:03X}: {len} data bytes, expected {PAYLOAD_LEN}"
                )
            }
            Self::E2e {
                id,
                error: E2eError::CrcMismatch { expected, received },
            } => write!(
                f,
                "frame 0x{id:03X}: CRC mismatch, expected 0x{expected:02X} got 0x{received:02X}"
            ),
            Self::E2e {
                id,
                error: E2eError::CounterOutOfRange,
            } => write!(f, "frame 0x{id:03X}: alive counter 15 is out of range"),
            Self::BadField { id, field, raw } => {
                write!(f, "frame 0x{id:03X}: {field} = {raw} is not defined")
            }
        }
    }
}

impl core::error::Error for FrameError {}

/// Checks length and E2E protection; returns the payload, its counter and its flags.
pub(crate) fn open(id: FrameId, payload: &[u8]) -> Result<([u8; 8], AliveCounter, u8), FrameError> {
    let raw_id = id.raw();
    let bytes: [u8; PAYLOAD_LEN] = payload.try_into().map_err(|_| FrameError::WrongLength {
        id: raw_id,
        len: payload.len(),
    })?;
    let (counter, flags) =
        e2e::verify(raw_id, &bytes).map_err(|error| FrameError::E2e { id: raw_id, error })?;
    Ok((bytes, counter, flags))
}

/// Adds E2E protection to a payload whose bytes 2..8 are filled in.
pub(crate) fn seal(id: FrameId, mut bytes: [u8; 8], counter: AliveCounter, flags: u8) -> [u8; 8] {
    e2e::protect(id.raw(), &mut bytes, counter, flags & 0x0f);
    bytes
}

/// `mask` if `set`, else 0: one flag bit.
pub(crate) fn flag(set: bool, mask: u8) -> u8 {
    if set {
        mask
    } else {
        0
    }
}

/// Reads a little-endian u16 at `offset`.
pub(crate) fn read_u16(bytes: &[u8; 8], offset: usize) -> u16 {
    let b = |i: usize| bytes.get(offset + i).copied().unwrap_or(0);
    u16::from_le_bytes([b(0), b(1)])
}

/// Reads a little-endian u32 at `offset`.
pub(crate) fn read_u32(bytes: &[u8; 8], offset: usize) -> u32 {
    let b = |i: usize| bytes.get(offset + i).copied().unwrap_or(0);
    u32::from_le_bytes([b(0), b(1), b(2), b(3)])
}

/// Writes bytes at `offset`, ignoring any that would fall outside the payload.
pub(crate) fn write_bytes(bytes: &mut [u8; 8], offset: usize, value: &[u8]) {
    for (i, byte) in value.iter().enumerate() {
        if let Some(slot) = bytes.get_mut(offset + i) {
            *slot = *byte;
        }
    }
}
