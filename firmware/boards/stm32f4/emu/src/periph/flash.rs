//! FLASH interface registers (RM0090 §3.9): ACR (latency, caches) is read back as written; the
//! programming registers are not modelled (the board never programs its flash).

use super::{Access, Unmodelled};

/// The flash interface.
#[derive(Clone, Debug, Default)]
pub struct Flash {
    acr: u32,
}

impl Flash {
    /// Reads the register at `offset`.
    pub fn read(&self, offset: u32) -> Access<u32> {
        match offset {
            0x00 => Ok(self.acr),
            0x0c => Ok(0),           // SR: never busy
            0x10 => Ok(0x8000_0000), // CR: locked
            _ => Err(Unmodelled),
        }
    }

    /// Writes the register at `offset`.
    pub fn write(&mut self, offset: u32, value: u32) -> Access<()> {
        match offset {
            // ACR: LATENCY 2:0, PRFTEN 8, ICEN 9, DCEN 10 (ICRST/DCRST self-clear).
            0x00 => self.acr = value & 0x0707,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }
}
