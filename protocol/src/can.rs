//! The classic CAN frame: a data frame with an 11-bit identifier and up to 8 data bytes,
//! implementing [`embedded_can::Frame`]. It is one of the two frame types of the bus, beside
//! the FD frame ([`crate::fd::frame::CanFdFrame`]); [`crate::fd::any::AnyFrame`] holds either,
//! and is what the host's transports, the loopback's node ports and `damper-node` carry. The
//! firmware's classic test buses and the fuzz tests carry this one; a board carries its
//! driver's frame.

use embedded_can::{Frame, Id, StandardId};

use crate::frame::PAYLOAD_LEN;
use crate::id::FrameId;

/// Largest 11-bit identifier.
const MAX_STANDARD_ID: u16 = 0x7ff;

/// A classic CAN data frame: 11-bit id, up to 8 data bytes (no remote frames, no extended ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    id: u16,
    len: u8,
    data: [u8; PAYLOAD_LEN],
}

impl CanFrame {
    /// A frame with an 11-bit id and up to 8 bytes; `None` otherwise.
    pub fn new_standard(id: u16, data: &[u8]) -> Option<Self> {
        if id > MAX_STANDARD_ID || data.len() > PAYLOAD_LEN {
            return None;
        }
        let mut bytes = [0u8; PAYLOAD_LEN];
        for (slot, byte) in bytes.iter_mut().zip(data) {
            *slot = *byte;
        }
        Some(Self {
            id,
            len: data.len() as u8,
            data: bytes,
        })
    }

    /// The frame of a protocol message: its identifier and its 8-byte payload. Cannot fail:
    /// every [`FrameId`] is an 11-bit identifier.
    pub fn of(id: FrameId, payload: &[u8; PAYLOAD_LEN]) -> Self {
        Self {
            id: id.raw(),
            len: PAYLOAD_LEN as u8,
            data: *payload,
        }
    }

    /// The 11-bit identifier.
    pub fn raw_id(&self) -> u16 {
        self.id
    }

    /// The data bytes.
    pub fn bytes(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&[])
    }
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(sid) => Self::new_standard(sid.as_raw(), data),
            Id::Extended(_) => None,
        }
    }

    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> Id {
        // The constructors admit 11-bit ids only: the fallback is never taken.
        Id::Standard(StandardId::new(self.id).unwrap_or(StandardId::ZERO))
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    fn data(&self) -> &[u8] {
        self.bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::id::NodeId;

    #[test]
    fn a_protocol_frame_carries_its_id_and_all_eight_bytes() {
        let frame = CanFrame::of(FrameId::Force(NodeId::REAR), &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(frame.id(), Id::Standard(StandardId::new(0x181).unwrap()));
        assert_eq!(frame.dlc(), 8);
        assert_eq!(frame.data(), &[1, 2, 3, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn a_short_frame_keeps_its_length() {
        let frame = CanFrame::new_standard(0x600, &[9, 9, 9]).unwrap();
        assert_eq!((frame.raw_id(), frame.bytes()), (0x600, &[9u8, 9, 9][..]));
    }

    #[test]
    fn ids_above_11_bits_and_payloads_above_8_bytes_are_refused() {
        assert_eq!(CanFrame::new_standard(0x800, &[]), None);
        assert_eq!(CanFrame::new_standard(0x100, &[0; 9]), None);
        let extended = embedded_can::ExtendedId::new(0x100).unwrap();
        assert_eq!(<CanFrame as Frame>::new(extended, &[0; 8]), None);
    }
}
