//! The Cortex-M4's System Control Space (0xE000E000, ARMv7-M ARM §B3): the NVIC (enable,
//! pending, active, 4-bit priorities as on the STM32F4) and the SCB registers the start-up code
//! uses (CPUID, VTOR, AIRCR with SYSRESETREQ, SCR, CCR, SHPR, CPACR, FPCCR). Exception entry and
//! return themselves are the CPU model's (`crate::exceptions`); this module decides which
//! interrupt is to be taken.

use super::{Access, Unmodelled};

/// IRQ lines of the STM32F405 (RM0090 Table 61: 82 maskable interrupts).
pub const IRQ_LINES: u32 = 82;
const WORDS: usize = 3;
/// Priority bits the STM32F4 implements (the upper nibble of each IPR byte).
const PRIORITY_MASK: u8 = 0xf0;

/// NVIC and SCB state.
#[derive(Clone, Debug)]
pub struct Scs {
    enabled: [u32; WORDS],
    pending: [u32; WORDS],
    active: [u32; WORDS],
    /// Lines masked by the emulator's test hook (`--mask-tim2-at-ms`), not by the firmware.
    hook_masked: [u32; WORDS],
    ipr: [u8; 96],
    vtor: u32,
    scr: u32,
    ccr: u32,
    shpr: [u8; 12],
    cpacr: u32,
    fpccr: u32,
    fpcar: u32,
    /// AIRCR.SYSRESETREQ was written: the machine resets.
    pub reset_requested: bool,
}

impl Default for Scs {
    fn default() -> Self {
        Self {
            enabled: [0; WORDS],
            pending: [0; WORDS],
            active: [0; WORDS],
            hook_masked: [0; WORDS],
            ipr: [0; 96],
            vtor: 0,
            scr: 0,
            ccr: 0x0000_0200,
            shpr: [0; 12],
            cpacr: 0,
            fpccr: 0xc000_0000,
            fpcar: 0,
            reset_requested: false,
        }
    }
}

fn bit(irq: u32) -> (usize, u32) {
    ((irq / 32) as usize, 1 << (irq % 32))
}

impl Scs {
    /// The vector table's base address.
    pub fn vtor(&self) -> u32 {
        self.vtor
    }

    /// Drives peripheral interrupt line `irq`: while it is asserted and the interrupt is not
    /// active, it is pending (level-sensitive, ARMv7-M §B3.4.1).
    pub fn set_line(&mut self, irq: u32, asserted: bool) {
        let (word, mask) = bit(irq);
        if asserted && self.active[word] & mask == 0 {
            self.pending[word] |= mask;
        }
    }

    /// Masks line `irq` for the dispatcher (test hook; invisible to the firmware).
    pub fn hook_mask(&mut self, irq: u32) {
        let (word, mask) = bit(irq);
        self.hook_masked[word] |= mask;
    }

    /// Priority of IRQ `irq` (lower is more urgent).
    pub fn priority(&self, irq: u32) -> u8 {
        self.ipr[irq as usize] & PRIORITY_MASK
    }

    /// The pending, enabled interrupt of highest priority (ties: lowest number), if its
    /// priority is above `execution_priority` (a value of 256 means thread mode, unmasked).
    pub fn next_to_take(&self, execution_priority: u16) -> Option<u32> {
        (0..IRQ_LINES)
            .filter(|&irq| {
                let (word, mask) = bit(irq);
                self.pending[word] & self.enabled[word] & !self.hook_masked[word] & mask != 0
            })
            .min_by_key(|&irq| (self.priority(irq), irq))
            .filter(|&irq| u16::from(self.priority(irq)) < execution_priority)
    }

    /// Any interrupt pending and enabled (taken or not yet).
    pub fn any_pending(&self) -> bool {
        (0..WORDS).any(|w| self.pending[w] & self.enabled[w] & !self.hook_masked[w] != 0)
    }

    /// Marks `irq` active and no longer pending (exception entry).
    pub fn activate(&mut self, irq: u32) {
        let (word, mask) = bit(irq);
        self.pending[word] &= !mask;
        self.active[word] |= mask;
    }

    /// Marks `irq` inactive (exception return).
    pub fn deactivate(&mut self, irq: u32) {
        let (word, mask) = bit(irq);
        self.active[word] &= !mask;
    }

    /// Reads the 32-bit register at `offset` from 0xE000E000.
    pub fn read(&self, offset: u32) -> Access<u32> {
        let word = |regs: &[u32; WORDS]| {
            regs.get(((offset & 0x7f) / 4) as usize)
                .copied()
                .unwrap_or(0)
        };
        Ok(match offset {
            0x004 => IRQ_LINES / 32, // ICTR: INTLINESNUM
            0x100..=0x17c => word(&self.enabled),
            0x180..=0x1fc => word(&self.enabled),
            0x200..=0x27c => word(&self.pending),
            0x280..=0x2fc => word(&self.pending),
            0x300..=0x37c => word(&self.active),
            0x400..=0x45c => {
                let at = (offset - 0x400) as usize;
                u32::from_le_bytes([
                    self.ipr[at],
                    self.ipr[at + 1],
                    self.ipr[at + 2],
                    self.ipr[at + 3],
                ])
            }
            0xd00 => 0x410f_c241, // CPUID: Cortex-M4 r0p1
            0xd08 => self.vtor,
            0xd0c => 0xfa05_0000, // AIRCR: PRIGROUP 0
            0xd10 => self.scr,
            0xd14 => self.ccr,
            0xd18..=0xd20 => {
                let at = (offset - 0xd18) as usize;
                u32::from_le_bytes([
                    self.shpr[at],
                    self.shpr[at + 1],
                    self.shpr[at + 2],
                    self.shpr[at + 3],
                ])
            }
            0xd88 => self.cpacr,
            0xf34 => self.fpccr,
            0xf38 => self.fpcar,
            _ => return Err(Unmodelled),
        })
    }

    /// Writes the 32-bit register at `offset` from 0xE000E000.
    pub fn write(&mut self, offset: u32, value: u32) -> Access<()> {
        let index = ((offset & 0x7f) / 4) as usize;
        let in_range = index < WORDS;
        match offset {
            0x100..=0x17c if in_range => self.enabled[index] |= value,
            0x180..=0x1fc if in_range => self.enabled[index] &= !value,
            0x200..=0x27c if in_range => self.pending[index] |= value,
            0x280..=0x2fc if in_range => self.pending[index] &= !value,
            0x100..=0x2fc => {} // lines past the 82 implemented: RAZ/WI
            0x400..=0x45c => {
                let at = (offset - 0x400) as usize;
                self.ipr[at..at + 4].copy_from_slice(&(value & 0xf0f0_f0f0).to_le_bytes());
            }
            0xd08 => self.vtor = value & 0xffff_fe00,
            0xd0c if value >> 16 == 0x05fa && value & 0x0700 == 0 => {
                self.reset_requested |= value & 4 != 0;
            }
            0xd10 => self.scr = value & 0x16,
            0xd14 => self.ccr = value & 0x31b | 0x200,
            0xd18..=0xd20 => {
                let at = (offset - 0xd18) as usize;
                self.shpr[at..at + 4].copy_from_slice(&(value & 0xf0f0_f0f0).to_le_bytes());
            }
            0xd88 => self.cpacr = value & 0x00f0_0000,
            0xf34 => self.fpccr = value & 0xc000_01fb,
            0xf38 => self.fpcar = value & !7,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn higher_priority_wins_and_must_beat_the_execution_priority() {
        let mut scs = Scs::default();
        scs.write(0x100, 1 << 20 | 1 << 28).unwrap();
        scs.write(0x414, 0x10).unwrap(); // IRQ 20 (byte 0 of IPR5)
        scs.write(0x41c, 0x20).unwrap(); // IRQ 28
        scs.set_line(28, true);
        scs.set_line(20, true);
        assert_eq!(scs.next_to_take(256), Some(20));
        assert_eq!(
            scs.next_to_take(0x10),
            None,
            "equal priority does not preempt"
        );
        scs.activate(20);
        assert_eq!(
            scs.next_to_take(0x10),
            None,
            "TIM2 (0x20) does not preempt CAN (0x10)"
        );
        assert_eq!(scs.next_to_take(256), Some(28));
        scs.set_line(20, true);
        assert_eq!(
            scs.next_to_take(256),
            Some(28),
            "an active line is not re-pended"
        );
    }

    #[test]
    fn disabled_or_hook_masked_lines_are_not_taken() {
        let mut scs = Scs::default();
        scs.set_line(28, true);
        assert_eq!(scs.next_to_take(256), None);
        scs.write(0x100, 1 << 28).unwrap();
        assert_eq!(scs.next_to_take(256), Some(28));
        scs.hook_mask(28);
        assert_eq!(scs.next_to_take(256), None);
    }
}
