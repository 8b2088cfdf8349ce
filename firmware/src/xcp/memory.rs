//! Memory access through the map: the node behind a trait, bytes in and out.

use damper_protocol::frame::param::{ParamId, RejectReason};

use super::map::{Measurement, Word, IDENTIFICATION_BASE, IDENTIFICATION_END, WORD_BYTES};
use super::packet::XcpError;

/// The node's values as the XCP engine sees them, one 4-byte word each (f32 bits, or u32
/// for counts).
pub trait XcpMemory {
    /// The parameter's value in force, as `ParamRequest` get reads it.
    fn read_parameter(&self, param: ParamId) -> u32;
    /// A measurement's current value.
    fn read_measurement(&self, measurement: Measurement) -> u32;
    /// Sets a parameter through the node's gate (the one `ParamRequest` set goes through).
    fn write_parameter(&mut self, param: ParamId, raw: u32) -> Result<(), RejectReason>;
}

/// The XCP error of a value the gate refuses.
pub fn refused(reason: RejectReason) -> XcpError {
    match reason {
        RejectReason::ReadOnly => XcpError::WriteProtected,
        RejectReason::NotFinite | RejectReason::OutOfRange => XcpError::OutOfRange,
        RejectReason::UnknownParameter | RejectReason::UnknownCommand => XcpError::AccessDenied,
    }
}

/// Reads `out.len()` bytes from `address` (the identification string or the map). Each word
/// is read from `memory` once however many of its bytes are read (a measurement may cost an
/// evaluation of the force law).
pub fn read(
    memory: &impl XcpMemory,
    identification: &[u8],
    address: u32,
    out: &mut [u8],
) -> Result<(), XcpError> {
    let mut last_word = None;
    for (i, slot) in out.iter_mut().enumerate() {
        let at = u32::try_from(i)
            .ok()
            .and_then(|i| address.checked_add(i))
            .ok_or(XcpError::AccessDenied)?;
        *slot = read_byte(memory, identification, at, &mut last_word)?;
    }
    Ok(())
}

/// The byte at `address`; `last_word` holds the word read last, with its value.
fn read_byte(
    memory: &impl XcpMemory,
    identification: &[u8],
    address: u32,
    last_word: &mut Option<(Word, u32)>,
) -> Result<u8, XcpError> {
    if let Some(offset) = address.checked_sub(IDENTIFICATION_BASE) {
        if let Some(b) = usize::try_from(offset)
            .ok()
            .and_then(|o| identification.get(o))
        {
            return Ok(*b);
        }
    }
    let (word, offset) = Word::at(address).ok_or(XcpError::AccessDenied)?;
    let raw = match *last_word {
        Some((last, raw)) if last == word => raw,
        _ => {
            let raw = match word {
                Word::Parameter(param) => memory.read_parameter(param),
                Word::Measurement(m) => memory.read_measurement(m),
            };
            *last_word = Some((word, raw));
            raw
        }
    };
    let bytes = raw.to_le_bytes();
    usize::try_from(offset)
        .ok()
        .and_then(|o| bytes.get(o).copied())
        .ok_or(XcpError::AccessDenied)
}

/// Writes `bytes` at `address`: whole parameter words only, each through the gate in turn.
/// The whole range is checked before anything is written; a refused value stops the write
/// there (the words before it stay written).
pub fn write(memory: &mut impl XcpMemory, address: u32, bytes: &[u8]) -> Result<(), XcpError> {
    let mut words = bytes.chunks(WORD_BYTES as usize);
    let mut at = address;
    for chunk in words.clone() {
        parameter_word(at, chunk.len())?;
        at = at.checked_add(WORD_BYTES).ok_or(XcpError::AccessDenied)?;
    }
    at = address;
    for chunk in words.by_ref() {
        let param = parameter_word(at, chunk.len())?;
        let raw = <[u8; 4]>::try_from(chunk).map_err(|_| XcpError::AccessDenied)?;
        memory
            .write_parameter(param, u32::from_le_bytes(raw))
            .map_err(refused)?;
        at = at.wrapping_add(WORD_BYTES);
    }
    Ok(())
}

/// The parameter whose whole word `len` bytes at `address` are.
fn parameter_word(address: u32, len: usize) -> Result<ParamId, XcpError> {
    match Word::at(address) {
        Some((Word::Parameter(param), 0)) if len == WORD_BYTES as usize => Ok(param),
        Some((Word::Measurement(_), _)) => Err(XcpError::WriteProtected),
        _ if (IDENTIFICATION_BASE..IDENTIFICATION_END).contains(&address) => {
            Err(XcpError::WriteProtected)
        }
        _ => Err(XcpError::AccessDenied),
    }
}
