//! The STM32F405's memory-mapped peripherals at their addresses (RM0090 Table 1), with the
//! side effects that cross peripherals: the clock tree feeding the timers and the bxCAN, the
//! LED and valve outputs and bxCAN mode changes reported as events, transmit requests timed
//! for the exchange statistics, and the interrupt lines driven into the NVIC.

use crate::bxcan::{BxCan, ModeChange};
use crate::clock::Cycles;
use crate::events::{Event, Recorder};
use crate::periph::flash::Flash;
use crate::periph::gpio::GpioPort;
use crate::periph::iwdg::Iwdg;
use crate::periph::pwr::Pwr;
use crate::periph::rcc::Rcc;
use crate::periph::scs::Scs;
use crate::periph::timer::Timer;
use crate::periph::{Access, Unmodelled};

const TIM2: u32 = 0x4000_0000;
const TIM3: u32 = 0x4000_0400;
const IWDG: u32 = 0x4000_3000;
const CAN1: u32 = 0x4000_6400;
const PWR: u32 = 0x4000_7000;
const GPIOA: u32 = 0x4002_0000;
const GPIOC: u32 = 0x4002_0800;
const RCC: u32 = 0x4002_3800;
const FLASH: u32 = 0x4002_3c00;
/// The SCS's base (NVIC, SCB).
pub const SCS_BASE: u32 = 0xe000_e000;
/// TIM2's NVIC line.
pub const TIM2_IRQ: u32 = 28;
const TIM3_IRQ: u32 = 29;
/// The status LED: PC1.
const LED_PIN: u32 = 1;

/// All modelled peripherals, after reset.
#[derive(Clone, Debug)]
pub struct Peripherals {
    /// Reset and clock control.
    pub rcc: Rcc,
    flash: Flash,
    pwr: Pwr,
    gpio: [GpioPort; 3],
    tim2: Timer,
    tim3: Timer,
    /// Independent watchdog.
    pub iwdg: Iwdg,
    /// CAN1.
    pub can: BxCan,
    /// NVIC and SCB.
    pub scs: Scs,
    led: Option<bool>,
    duty: Option<f64>,
}

impl Peripherals {
    /// Peripherals after power-on, with `rcc` (power-on or watchdog reset flags) and the bxCAN
    /// on a bus of `bus_bps`.
    pub fn new(rcc: Rcc, bus_bps: u32) -> Self {
        let can = BxCan::new(rcc.apb1_hz(), bus_bps);
        Self {
            rcc,
            flash: Flash::default(),
            pwr: Pwr::default(),
            gpio: [GpioPort::new(0), GpioPort::new(1), GpioPort::new(2)],
            tim2: Timer::new(32),
            tim3: Timer::new(16),
            iwdg: Iwdg::default(),
            can,
            scs: Scs::default(),
            led: None,
            duty: None,
        }
    }

    /// Reads the 32-bit register at `address`.
    pub fn read(&mut self, address: u32, now: Cycles) -> Access<u32> {
        let offset = address & 0x3ff;
        match address & !0x3ff {
            TIM2 => self.tim2.read(offset, now),
            TIM3 => self.tim3.read(offset, now),
            IWDG => self.iwdg.read(offset),
            CAN1 => self.can.read(offset).map_err(|_| Unmodelled),
            PWR => self.pwr.read(offset),
            port @ GPIOA..=GPIOC => self.gpio[((port - GPIOA) / 0x400) as usize].read(offset),
            RCC => self.rcc.read(offset),
            FLASH => self.flash.read(offset),
            _ if address & !0xfff == SCS_BASE => self.scs.read(address & 0xfff),
            _ => Err(Unmodelled),
        }
    }

    /// Writes the 32-bit register at `address`, with its effects on the other peripherals.
    pub fn write(
        &mut self,
        address: u32,
        value: u32,
        now: Cycles,
        log: &mut Recorder,
    ) -> Access<()> {
        let offset = address & 0x3ff;
        match address & !0x3ff {
            TIM2 => self.tim2.write(offset, value, now)?,
            TIM3 => {
                self.tim3.write(offset, value, now)?;
                self.report_outputs(now, log);
            }
            IWDG => self.iwdg.write(offset, value, now)?,
            CAN1 => self.write_can(offset, value, now, log)?,
            PWR => self.pwr.write(offset, value)?,
            port @ GPIOA..=GPIOC => {
                self.gpio[((port - GPIOA) / 0x400) as usize].write(offset, value)?;
                self.report_outputs(now, log);
            }
            RCC => {
                self.rcc.write(offset, value)?;
                let timer_hz = self.rcc.apb1_timer_hz();
                self.tim2.set_clock_hz(timer_hz, now);
                self.tim3.set_clock_hz(timer_hz, now);
                self.can.set_apb1_hz(self.rcc.apb1_hz());
            }
            FLASH => self.flash.write(offset, value)?,
            _ if address & !0xfff == SCS_BASE => self.scs.write(address & 0xfff, value)?,
            _ => return Err(Unmodelled),
        }
        Ok(())
    }

    fn write_can(
        &mut self,
        offset: u32,
        value: u32,
        now: Cycles,
        log: &mut Recorder,
    ) -> Access<()> {
        let change = self.can.write(offset, value).map_err(|_| Unmodelled)?;
        match change {
            Some(ModeChange::Synchronised(bitrate)) => log.event(now, Event::CanSync(bitrate)),
            Some(ModeChange::NotSynchronising(m)) => eprintln!(
                "bxcan: BTR {:#010x} gives {} bit/s, bus runs at {} bit/s: not synchronising",
                m.btr, m.configured_bps, m.bus_bps
            ),
            None => {}
        }
        // A transmit request (TIxR with TXRQ) of a standard-id frame.
        if matches!(offset, 0x180 | 0x190 | 0x1a0) && value & 1 != 0 && value & 4 == 0 {
            log.transmit_requested(value >> 21, now);
        }
        Ok(())
    }

    /// Reports LED and valve-duty changes.
    fn report_outputs(&mut self, now: Cycles, log: &mut Recorder) {
        let led = self.gpio[2].output(LED_PIN);
        if led.is_some() && led != self.led {
            log.event(now, Event::Led(led == Some(true)));
        }
        self.led = led;
        let duty = self.tim3.ch1_duty();
        if duty.is_some() && duty != self.duty {
            log.event(now, Event::PwmDuty(duty.unwrap_or(0.0)));
        }
        self.duty = duty;
    }

    /// Brings the timers up to `now` and drives the interrupt lines into the NVIC.
    pub fn update_lines(&mut self, now: Cycles) {
        self.tim2.advance(now);
        self.tim3.advance(now);
        self.scs.set_line(TIM2_IRQ, self.tim2.irq_line());
        self.scs.set_line(TIM3_IRQ, self.tim3.irq_line());
        for (irq, level) in self.can.irq_lines() {
            self.scs.set_line(irq, level);
        }
    }

    /// The next cycle at which a peripheral changes by itself (a timer interrupt, the watchdog).
    pub fn next_event(&self) -> Option<Cycles> {
        [
            self.tim2.next_interrupt(),
            self.tim3.next_interrupt(),
            self.iwdg.expiry(),
        ]
        .into_iter()
        .flatten()
        .min()
    }
}
