//! A general-purpose timer (TIM2 or TIM3, RM0090 §18): up-counting with the prescaler and
//! auto-reload buffered until the update event (ARR only with ARPE), the update event by
//! overflow or by EGR.UG (URS honoured), the update interrupt flag and enable, and output
//! compare channel 1 in PWM mode 1/2 (duty = CCR1 / (ARR + 1)). Time is the CPU's cycle
//! count at [`CPU_HZ`](crate::clock::CPU_HZ); the timer's clock comes from the RCC model.
//!
//! Not modelled (refused as unmodelled when enabled): slave mode, DMA requests, the one-pulse
//! mode, down/centre counting, input capture.

use super::{Access, Unmodelled};
use crate::clock::{Cycles, CPU_HZ};

const CR1_CEN: u32 = 1 << 0;
const CR1_URS: u32 = 1 << 2;
const CR1_OPM: u32 = 1 << 3;
const CR1_DIR_CMS: u32 = 0x70;
const CR1_ARPE: u32 = 1 << 7;
const SR_UIF: u32 = 1 << 0;
const DIER_UIE: u32 = 1 << 0;

/// One general-purpose timer.
#[derive(Clone, Debug)]
pub struct Timer {
    counter_max: u32,
    clock_hz: u32,
    cr1: u32,
    cr2: u32,
    dier: u32,
    sr: u32,
    ccmr: [u32; 2],
    ccer: u32,
    psc: u32,
    psc_active: u32,
    arr: u32,
    arr_active: u32,
    ccr: [u32; 4],
    /// Cycle at which the counter was last 0 (running) ...
    origin: Cycles,
    /// ... or the count it holds while stopped.
    stopped_count: u64,
}

impl Timer {
    /// A timer with a counter of `bits` (32 for TIM2, 16 for TIM3), after reset.
    pub fn new(bits: u32) -> Self {
        let counter_max = if bits == 32 { u32::MAX } else { 0xffff };
        Self {
            counter_max,
            clock_hz: crate::periph::rcc::HSI_HZ,
            cr1: 0,
            cr2: 0,
            dier: 0,
            sr: 0,
            ccmr: [0; 2],
            ccer: 0,
            psc: 0,
            psc_active: 0,
            arr: counter_max,
            arr_active: counter_max,
            ccr: [0; 4],
            origin: 0,
            stopped_count: 0,
        }
    }

    /// Sets the timer's input clock [Hz] (APB1 timer clock from the RCC).
    pub fn set_clock_hz(&mut self, clock_hz: u32, now: Cycles) {
        if clock_hz != self.clock_hz {
            let count = self.count(now);
            self.clock_hz = clock_hz.max(1);
            self.set_count(count, now);
        }
    }

    fn running(&self) -> bool {
        self.cr1 & CR1_CEN != 0
    }

    /// CPU cycles per counter step (prescaled timer clock), as a fraction.
    fn cycles_per_count(&self) -> (u128, u128) {
        (
            u128::from(self.psc_active + 1) * u128::from(CPU_HZ),
            u128::from(self.clock_hz),
        )
    }

    fn period_cycles(&self) -> Cycles {
        let (num, den) = self.cycles_per_count();
        ((u128::from(self.arr_active) + 1) * num / den).max(1) as Cycles
    }

    fn count(&self, now: Cycles) -> u64 {
        if !self.running() {
            return self.stopped_count;
        }
        let (num, den) = self.cycles_per_count();
        (u128::from(now.saturating_sub(self.origin)) * den / num) as u64
    }

    fn set_count(&mut self, count: u64, now: Cycles) {
        self.stopped_count = count;
        let (num, den) = self.cycles_per_count();
        self.origin = now.saturating_sub((u128::from(count) * num / den) as Cycles);
    }

    fn update_event(&mut self, set_flag: bool) {
        self.psc_active = self.psc;
        if self.cr1 & CR1_ARPE != 0 {
            self.arr_active = self.arr;
        }
        if set_flag {
            self.sr |= SR_UIF;
        }
    }

    /// Brings the counter up to `now`: each overflow is an update event (one flag for many).
    pub fn advance(&mut self, now: Cycles) {
        if !self.running() {
            return;
        }
        let period = self.period_cycles();
        if now >= self.origin + period {
            let periods = (now - self.origin) / period;
            self.origin += periods * period;
            self.update_event(true);
        }
    }

    /// Cycle of the next update interrupt, when it is enabled and the counter runs.
    pub fn next_interrupt(&self) -> Option<Cycles> {
        (self.running() && self.dier & DIER_UIE != 0).then(|| self.origin + self.period_cycles())
    }

    /// The timer's interrupt line: a flag set with its enable (UIF/UIE, CCxIF/CCxIE).
    pub fn irq_line(&self) -> bool {
        self.sr & self.dier & 0x1f != 0
    }

    /// Duty of channel 1 (0..1) when it drives its pin in PWM mode with the counter running.
    pub fn ch1_duty(&self) -> Option<f64> {
        let mode = (self.ccmr[0] >> 4) & 7;
        if !self.running() || self.ccer & 1 == 0 || !(6..=7).contains(&mode) {
            return None;
        }
        let period = f64::from(self.arr) + 1.0;
        let high = f64::from(self.ccr[0]).min(period) / period;
        Some(if mode == 6 { high } else { 1.0 - high })
    }

    /// Reads the register at `offset` at cycle `now`.
    pub fn read(&mut self, offset: u32, now: Cycles) -> Access<u32> {
        self.advance(now);
        Ok(match offset {
            0x00 => self.cr1,
            0x04 => self.cr2,
            0x08 => 0, // SMCR: slave mode disabled
            0x0c => self.dier,
            0x10 => self.sr,
            0x14 => 0, // EGR reads as 0
            0x18 | 0x1c => self.ccmr[((offset - 0x18) / 4) as usize],
            0x20 => self.ccer,
            0x24 => (self.count(now) % (u64::from(self.arr_active) + 1)) as u32,
            0x28 => self.psc,
            0x2c => self.arr,
            0x34..=0x40 => self.ccr[((offset - 0x34) / 4) as usize],
            _ => return Err(Unmodelled),
        })
    }

    /// Writes the register at `offset` at cycle `now`.
    pub fn write(&mut self, offset: u32, value: u32, now: Cycles) -> Access<()> {
        self.advance(now);
        match offset {
            0x00 if value & (CR1_OPM | CR1_DIR_CMS) != 0 => return Err(Unmodelled),
            0x00 => self.write_cr1(value & 0x3ff, now),
            0x04 if value == 0 => self.cr2 = 0,
            0x08 if value == 0 => {}
            0x0c if value & 0x5f00 != 0 => return Err(Unmodelled), // DMA requests
            0x0c => self.dier = value & 0x5f,
            0x10 => self.sr &= value, // rc_w0
            0x14 => self.write_egr(value, now),
            0x18 | 0x1c if value & 0x0303 != 0 => return Err(Unmodelled), // input capture
            0x18 | 0x1c => self.ccmr[((offset - 0x18) / 4) as usize] = value,
            0x20 => self.ccer = value & 0xbbbb,
            0x24 => self.set_count(u64::from(value), now),
            0x28 => self.psc = value & 0xffff,
            0x2c => {
                self.arr = value & self.counter_max;
                if self.cr1 & CR1_ARPE == 0 {
                    self.arr_active = self.arr;
                }
            }
            0x34..=0x40 => self.ccr[((offset - 0x34) / 4) as usize] = value & self.counter_max,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }

    fn write_cr1(&mut self, value: u32, now: Cycles) {
        let count = self.count(now);
        self.cr1 = value;
        self.set_count(count, now);
    }

    fn write_egr(&mut self, value: u32, now: Cycles) {
        if value & 1 != 0 {
            // UG: reinitialise the counter and load the buffered registers.
            self.update_event(self.cr1 & CR1_URS == 0);
            self.arr_active = self.arr;
            self.set_count(0, now);
        }
        self.sr |= value & 0x1e; // CCxG: capture/compare event flags
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_interrupt_every_psc_times_arr_ticks_of_84_mhz() {
        let mut tim = Timer::new(32);
        tim.set_clock_hz(84_000_000, 0);
        tim.write(0x28, 0, 0).unwrap();
        tim.write(0x2c, 83_999, 0).unwrap(); // 1 kHz
        tim.write(0x14, 1, 0).unwrap();
        tim.write(0x10, 0, 0).unwrap();
        tim.write(0x0c, DIER_UIE, 0).unwrap();
        tim.write(0x00, CR1_CEN, 0).unwrap();
        assert_eq!(tim.next_interrupt(), Some(168_000));
        tim.advance(167_999);
        assert!(!tim.irq_line());
        tim.advance(168_000);
        assert!(tim.irq_line());
        tim.write(0x10, !SR_UIF, 168_010).unwrap();
        assert!(!tim.irq_line());
        assert_eq!(tim.next_interrupt(), Some(336_000));
        assert_eq!(tim.read(0x24, 168_000 + 84).unwrap(), 42);
    }

    #[test]
    fn pwm1_duty_is_ccr1_over_arr_plus_one() {
        let mut tim = Timer::new(16);
        tim.write(0x2c, 4199, 0).unwrap();
        tim.write(0x34, 1050, 0).unwrap();
        tim.write(0x18, 6 << 4 | 1 << 3, 0).unwrap();
        assert_eq!(tim.ch1_duty(), None, "counter stopped, channel off");
        tim.write(0x20, 1, 0).unwrap();
        tim.write(0x00, CR1_CEN, 0).unwrap();
        assert_eq!(tim.ch1_duty(), Some(0.25));
        tim.write(0x34, 5000, 0).unwrap();
        assert_eq!(tim.ch1_duty(), Some(1.0), "CCR1 > ARR: always high");
    }
}
