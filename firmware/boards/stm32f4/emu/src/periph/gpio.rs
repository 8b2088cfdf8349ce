//! A GPIO port (RM0090 §8.4): mode, output type, speed, pull, output data (with BSRR's atomic
//! set/reset) and alternate functions. The input data register reads the output levels (no
//! pins are driven from outside).

use super::{Access, Unmodelled};

/// One GPIO port.
#[derive(Clone, Debug)]
pub struct GpioPort {
    regs: [u32; 10],
}

const MODER: usize = 0;
const ODR: usize = 5;
const BSRR: usize = 6;

impl GpioPort {
    /// Port with its reset values: `port` 0 = A, 1 = B, others.
    pub fn new(port: usize) -> Self {
        let mut regs = [0; 10];
        match port {
            0 => {
                regs[MODER] = 0xa800_0000;
                regs[3] = 0x6400_0000;
            }
            1 => {
                regs[MODER] = 0x0000_0280;
                regs[2] = 0x0000_00c0;
                regs[3] = 0x0000_0100;
            }
            _ => {}
        }
        Self { regs }
    }

    /// Level of output pin `pin` when it is configured as an output, else None.
    pub fn output(&self, pin: u32) -> Option<bool> {
        let mode = (self.regs[MODER] >> (2 * pin)) & 3;
        (mode == 1).then_some(self.regs[ODR] & (1 << pin) != 0)
    }

    /// Reads the register at `offset`.
    pub fn read(&self, offset: u32) -> Access<u32> {
        let index = (offset / 4) as usize;
        match index {
            4 => Ok(self.regs[ODR] & 0xffff), // IDR
            BSRR => Ok(0),
            7 => Err(Unmodelled), // LCKR: the lock sequence is not modelled
            0..=9 => Ok(self.regs[index]),
            _ => Err(Unmodelled),
        }
    }

    /// Writes the register at `offset`.
    pub fn write(&mut self, offset: u32, value: u32) -> Access<()> {
        let index = (offset / 4) as usize;
        match index {
            4 => {} // IDR is read-only
            BSRR => {
                // Set has priority over reset for the same pin.
                self.regs[ODR] = (self.regs[ODR] & !(value >> 16)) | (value & 0xffff);
            }
            0..=6 | 8 | 9 => self.regs[index] = value,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }
}
