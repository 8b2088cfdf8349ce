//! Power controller (RM0090 §5.4): CR is read back (VOS, reset 0x4000 on the F405), CSR reports
//! the regulator's voltage scaling ready (VOSRDY).

use super::{Access, Unmodelled};

/// The power controller.
#[derive(Clone, Debug)]
pub struct Pwr {
    cr: u32,
}

impl Default for Pwr {
    fn default() -> Self {
        Self { cr: 0x0000_4000 }
    }
}

impl Pwr {
    /// Reads the register at `offset`.
    pub fn read(&self, offset: u32) -> Access<u32> {
        match offset {
            0x00 => Ok(self.cr),
            0x04 => Ok(1 << 14), // CSR: VOSRDY
            _ => Err(Unmodelled),
        }
    }

    /// Writes the register at `offset`.
    pub fn write(&mut self, offset: u32, value: u32) -> Access<()> {
        match offset {
            0x00 => self.cr = value & 0x0000_c3ff,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }
}
