//! Independent watchdog (RM0090 §19): key register (0x5555 unlocks PR/RLR, 0xAAAA reloads,
//! 0xCCCC starts; once started it cannot be stopped), prescaler 4..256 and 12-bit reload on
//! the 32 kHz LSI. When the down-counter reaches zero the MCU resets.

use super::{Access, Unmodelled};
use crate::clock::{Cycles, CPU_HZ};

/// The LSI clock the watchdog counts [Hz] (RM0090's typical value).
pub const LSI_HZ: u64 = 32_000;

/// The independent watchdog.
#[derive(Clone, Debug)]
pub struct Iwdg {
    unlocked: bool,
    pr: u32,
    rlr: u32,
    /// Cycle of the last reload, once started.
    reloaded_at: Option<Cycles>,
}

impl Default for Iwdg {
    fn default() -> Self {
        Self {
            unlocked: false,
            pr: 0,
            rlr: 0xfff,
            reloaded_at: None,
        }
    }
}

impl Iwdg {
    /// Time from a reload to the reset [CPU cycles]: (RLR + 1) x (4 << PR) LSI periods.
    pub fn timeout_cycles(&self) -> Cycles {
        let divider = 4u64 << self.pr.min(6);
        (u64::from(self.rlr) + 1) * divider * CPU_HZ / LSI_HZ
    }

    /// Cycle at which the MCU resets unless the watchdog is reloaded first.
    pub fn expiry(&self) -> Option<Cycles> {
        self.reloaded_at.map(|at| at + self.timeout_cycles())
    }

    /// Reads the register at `offset`.
    pub fn read(&self, offset: u32) -> Access<u32> {
        match offset {
            0x04 => Ok(self.pr),
            0x08 => Ok(self.rlr),
            0x0c => Ok(0), // SR: PVU/RVU clear: updates take effect at once
            _ => Err(Unmodelled),
        }
    }

    /// Writes the register at `offset` at cycle `now`.
    pub fn write(&mut self, offset: u32, value: u32, now: Cycles) -> Access<()> {
        match offset {
            0x00 => {
                let key = value & 0xffff;
                self.unlocked = key == 0x5555;
                if key == 0xaaaa && self.reloaded_at.is_some() || key == 0xcccc {
                    self.reloaded_at = Some(now);
                }
            }
            0x04 if self.unlocked => self.pr = value & 7,
            0x08 if self.unlocked => self.rlr = value & 0xfff,
            0x04 | 0x08 => {} // write-protected
            _ => return Err(Unmodelled),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expires_rlr_plus_one_prescaled_lsi_periods_after_the_last_reload() {
        let mut iwdg = Iwdg::default();
        iwdg.write(0x04, 1, 0).unwrap();
        assert_eq!(iwdg.read(0x04), Ok(0), "locked without 0x5555");
        iwdg.write(0x00, 0x5555, 0).unwrap();
        iwdg.write(0x04, 1, 0).unwrap(); // /8
        iwdg.write(0x08, 79, 0).unwrap(); // 80 x 8 / 32 kHz = 20 ms
        assert_eq!(iwdg.expiry(), None, "not started");
        iwdg.write(0x00, 0xcccc, 1000).unwrap();
        assert_eq!(iwdg.expiry(), Some(1000 + 3_360_000));
        iwdg.write(0x00, 0xaaaa, 5000).unwrap();
        assert_eq!(iwdg.expiry(), Some(5000 + 3_360_000));
    }
}
