//! A classic CAN data frame with an 11-bit identifier, as the host handles it.

use embedded_can::{Frame, Id, StandardId};

/// A classic CAN data frame: 11-bit id, up to 8 data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFrame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

impl BusFrame {
    /// A frame with an 11-bit id and up to 8 bytes; `None` otherwise.
    pub fn new_standard(id: u16, data: &[u8]) -> Option<Self> {
        if id > 0x7ff || data.len() > 8 {
            return None;
        }
        let mut bytes = [0u8; 8];
        bytes[..data.len()].copy_from_slice(data);
        Some(Self {
            id,
            len: data.len() as u8,
            data: bytes,
        })
    }

    /// The 11-bit identifier.
    pub fn raw_id(&self) -> u16 {
        self.id
    }

    /// The data bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

impl Frame for BusFrame {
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
        Id::Standard(StandardId::new(self.id).unwrap_or(StandardId::ZERO))
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    fn data(&self) -> &[u8] {
        self.bytes()
    }
}
