//! Reset and clock control (RM0090 §7.3): oscillator and PLL enables with their ready flags
//! (HSIRDY, HSERDY, PLLRDY follow their enables at once), the clock switch (SWS follows SW),
//! the bus prescalers, peripheral enables and resets, and the reset flags in CSR. The clock
//! tree it implies (HSE 8 MHz crystal, HSI 16 MHz, LSI 32 kHz) gives the bus clocks the
//! timers and the bxCAN run on.

use super::{Access, Unmodelled};

/// The HSE crystal on the rig controller [Hz].
pub const HSE_HZ: u32 = 8_000_000;
/// The internal RC oscillator [Hz].
pub const HSI_HZ: u32 = 16_000_000;

const CR: usize = 0; // 0x00
const PLLCFGR: usize = 1; // 0x04
const CFGR: usize = 0x08 / 4;
const CSR: usize = 0x74 / 4;
/// CSR IWDGRSTF: the last reset came from the independent watchdog.
const CSR_IWDGRSTF: u32 = 1 << 29;
const CSR_RMVF: u32 = 1 << 24;

/// The RCC's registers.
#[derive(Clone, Debug)]
pub struct Rcc {
    regs: [u32; 0x88 / 4],
}

/// Offsets of the registers that read back as written (enables, resets, prescalers).
fn is_plain(index: usize) -> bool {
    matches!(index * 4, 0x0c | 0x10..=0x18 | 0x20 | 0x24 | 0x30..=0x38 | 0x40 | 0x44 | 0x50..=0x58 | 0x60 | 0x64 | 0x70 | 0x80 | 0x84)
}

impl Default for Rcc {
    fn default() -> Self {
        Self::after_reset(0x0e00_0000)
    }
}

impl Rcc {
    /// RCC after a reset whose CSR flags are `csr` (power-on: PORRSTF, PINRSTF, BORRSTF).
    fn after_reset(csr: u32) -> Self {
        let mut regs = [0; 0x88 / 4];
        regs[CR] = 0x0000_0083;
        regs[PLLCFGR] = 0x2400_3010;
        regs[0x30 / 4] = 0x0010_0000;
        regs[0x50 / 4] = 0x7e67_91ff;
        regs[0x54 / 4] = 0x0000_00f1;
        regs[0x60 / 4] = 0x36fe_c9ff;
        regs[0x64 / 4] = 0x0007_5f33;
        regs[CSR] = csr;
        regs[0x84 / 4] = 0x2000_3000;
        Self { regs }
    }

    /// The RCC after a reset by the independent watchdog: IWDGRSTF added to the flags.
    pub fn after_watchdog_reset(&self) -> Self {
        Self::after_reset(self.regs[CSR] & 0xff00_0000 | CSR_IWDGRSTF)
    }

    /// Reads the register at `offset`.
    pub fn read(&self, offset: u32) -> Access<u32> {
        let index = (offset / 4) as usize;
        let value = *self.regs.get(index).ok_or(Unmodelled)?;
        match index {
            // Ready flags follow their enables: HSI 0->1, HSE 16->17, PLL 24->25, PLLI2S 26->27.
            CR => Ok(value & !0x0a02_0002 | (value & 0x0501_0001) << 1),
            // SWS (3:2) follows SW (1:0).
            CFGR => Ok(value & !0xc | (value & 3) << 2),
            // LSIRDY follows LSION.
            CSR => Ok(value & !2 | (value & 1) << 1),
            PLLCFGR => Ok(value),
            _ if is_plain(index) => Ok(value),
            _ => Err(Unmodelled),
        }
    }

    /// Writes the register at `offset`.
    pub fn write(&mut self, offset: u32, value: u32) -> Access<()> {
        let index = (offset / 4) as usize;
        match index {
            CR | PLLCFGR | CFGR => self.regs[index] = value,
            CSR if value & CSR_RMVF != 0 => self.regs[CSR] = value & 1,
            CSR => self.regs[CSR] = self.regs[CSR] & 0xff00_0000 | value & 1,
            _ if is_plain(index) => self.regs[index] = value,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }

    /// The system clock [Hz]: HSI, HSE or the PLL's P output, as SW selects.
    pub fn sysclk_hz(&self) -> u32 {
        match self.regs[CFGR] & 3 {
            1 => HSE_HZ,
            2 => self.pll_p_hz(),
            _ => HSI_HZ,
        }
    }

    fn pll_p_hz(&self) -> u32 {
        let cfg = self.regs[PLLCFGR];
        let input = if cfg & (1 << 22) != 0 { HSE_HZ } else { HSI_HZ };
        let m = (cfg & 0x3f).max(2);
        let n = (cfg >> 6) & 0x1ff;
        let p = (((cfg >> 16) & 3) + 1) * 2;
        (u64::from(input) * u64::from(n) / u64::from(m) / u64::from(p)) as u32
    }

    /// AHB clock [Hz]: SYSCLK / HPRE.
    pub fn hclk_hz(&self) -> u32 {
        let hpre = (self.regs[CFGR] >> 4) & 0xf;
        let shift = match hpre {
            0..=7 => 0,
            8..=11 => hpre - 7,
            _ => hpre - 6, // 12 -> /64, ..., 15 -> /512 (there is no /32)
        };
        self.sysclk_hz() >> shift
    }

    fn apb1_divider(&self) -> u32 {
        let ppre1 = (self.regs[CFGR] >> 10) & 7;
        if ppre1 < 4 {
            1
        } else {
            1 << (ppre1 - 3)
        }
    }

    /// APB1 peripheral clock [Hz] (the bxCAN's).
    pub fn apb1_hz(&self) -> u32 {
        self.hclk_hz() / self.apb1_divider()
    }

    /// Clock of the timers on APB1 (TIM2, TIM3) [Hz]: PCLK1, doubled when APB1 is divided.
    pub fn apb1_timer_hz(&self) -> u32 {
        let factor = if self.apb1_divider() == 1 { 1 } else { 2 };
        self.apb1_hz() * factor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boards_clock_tree_gives_168_42_and_84_mhz() {
        let mut rcc = Rcc::default();
        // PLLM 4, PLLN 168, PLLP /2, HSE source; HPRE /1, PPRE1 /4, PPRE2 /2; SW = PLL.
        rcc.write(0x04, 4 | 168 << 6 | 1 << 22).unwrap();
        rcc.write(0x08, 5 << 10 | 4 << 13 | 2).unwrap();
        assert_eq!(rcc.sysclk_hz(), 168_000_000);
        assert_eq!(rcc.apb1_hz(), 42_000_000);
        assert_eq!(rcc.apb1_timer_hz(), 84_000_000);
        assert_eq!(rcc.read(0x08).unwrap() & 0xf, 0b1010, "SWS follows SW");
    }

    #[test]
    fn ready_flags_follow_enables() {
        let mut rcc = Rcc::default();
        assert_eq!(rcc.read(0x00).unwrap() & 0x0202_0000, 0);
        rcc.write(0x00, 0x0101_0081).unwrap();
        assert_eq!(rcc.read(0x00).unwrap() & 0x0202_0002, 0x0202_0002);
    }

    #[test]
    fn watchdog_reset_sets_iwdgrstf() {
        let rcc = Rcc::default().after_watchdog_reset();
        assert_ne!(rcc.read(0x74).unwrap() & CSR_IWDGRSTF, 0);
    }
}
