//! Board binary for an STM32F405 test-rig controller (8 MHz HSE, 168 MHz core): the damper
//! node runtime of `damper-firmware` wired to real peripherals, and nothing else.
//!
//! | peripheral | use |
//! | --- | --- |
//! | CAN1, PB8 = RX, PB9 = TX | the bus, to a transceiver; filters pass only this node's Motion, parameter and XCP command ids |
//! | TIM3 CH1, PA6, 20 kHz | valve actuator PWM, duty = valve opening (100 % in init/failsafe) |
//! | PC1 | status LED, on while running |
//! | TIM2 update interrupt | the 1 kHz tick: watchdog of Motion frames, heartbeat, feeds the IWDG |
//! | CAN1_RX0 interrupt | answers each Motion frame as it arrives |
//! | CAN1_TX interrupt | a mailbox completed: frames waiting in the transmit queue go |
//! | IWDG | resets the MCU if the tick stops for 20 ms |
//!
//! Interrupt priorities: CAN1_RX0 and CAN1_TX 0x10 (higher), TIM2 0x20. All take the node inside a
//! critical section, so they never interleave; a frame is answered within one ISR.
#![no_std]
#![no_main]

mod config;
mod tx_queue;

use core::cell::RefCell;

use bxcan::filter::ListEntry16;
use bxcan::{Fifo, Interrupt as CanInterrupt, StandardId};
use cortex_m::interrupt::Mutex;
use cortex_m_rt::entry;
use damper_firmware::node::{Node, NodeConfig};
use damper_protocol::FrameId;
use stm32f4xx_hal::gpio::{Output, PushPull, PC1};
use stm32f4xx_hal::pac::{self, interrupt, Interrupt, CAN1, TIM2, TIM3};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config as ClockConfig;
use stm32f4xx_hal::timer::{CounterHz, Event, PwmChannel};
use stm32f4xx_hal::watchdog::IndependentWatchdog;

type Bus = tx_queue::QueuedCan<stm32f4xx_hal::can::Can<CAN1>>;
type Valve = PwmChannel<TIM3, 0>;
type StatusLed = PC1<Output<PushPull>>;
type BoardNode = Node<Bus, Valve, StatusLed>;

static NODE: Mutex<RefCell<Option<BoardNode>>> = Mutex::new(RefCell::new(None));
type Tick = (CounterHz<TIM2>, IndependentWatchdog);

static TICK: Mutex<RefCell<Option<Tick>>> = Mutex::new(RefCell::new(None));

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // No code path of the node panics (clippy denies it in damper-firmware); should one be
    // reached anyway, stop here: the IWDG resets the MCU into init, valve fully open.
    loop {
        cortex_m::asm::nop();
    }
}

/// State-change log over RTT (`--features rtt-log`; read with `probe-rs attach` or
/// `cargo embed`). Compiled out otherwise.
macro_rules! log {
    ($($arg:tt)*) => {
        #[cfg(feature = "rtt-log")]
        rtt_target::rprintln!($($arg)*);
    };
}

#[entry]
fn main() -> ! {
    #[cfg(feature = "rtt-log")]
    rtt_target::rtt_init_print!();
    let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        halt()
    };
    let mut rcc = dp.RCC.freeze(
        ClockConfig::hse(8.MHz())
            .sysclk(168.MHz())
            .pclk1(42.MHz())
            .pclk2(84.MHz()),
    );

    let gpioa = dp.GPIOA.split(&mut rcc);
    let gpiob = dp.GPIOB.split(&mut rcc);
    let gpioc = dp.GPIOC.split(&mut rcc);

    let mut can = bxcan::Can::builder(dp.CAN1.can((gpiob.pb9, gpiob.pb8), &mut rcc))
        .set_bit_timing(config::CAN_BTR)
        .leave_disabled();
    {
        let node = config::NODE_ID;
        let accept = |id: FrameId| StandardId::new(id.raw()).map(ListEntry16::data_frames_with_id);
        if let (Some(motion), Some(param), Some(xcp)) = (
            accept(FrameId::Motion(node)),
            accept(FrameId::ParamRequest(node)),
            accept(FrameId::XcpCommand(node)),
        ) {
            // Bank 0 in 16-bit list mode holds four ids; the fourth repeats the Motion's.
            #[cfg(not(feature = "fault-foreign-filter"))]
            let last = motion;
            #[cfg(feature = "fault-foreign-filter")]
            let last = accept(FrameId::Motion(config::OTHER_NODE_ID)).unwrap_or(motion);
            can.modify_filters()
                .enable_bank(0, Fifo::Fifo0, [motion, param, xcp, last]);
        }
    }
    can.enable_interrupt(CanInterrupt::Fifo0MessagePending);
    can.enable_interrupt(CanInterrupt::TransmitMailboxEmpty);
    if can.enable_non_blocking().is_err() {
        // Not yet synchronised to the bus: it completes in hardware once it is.
    }

    let (_, (valve, ..)) = dp.TIM3.pwm_hz(20.kHz(), &mut rcc);
    let mut valve = valve.with(gpioa.pa6);
    valve.enable();
    let status_led = gpioc.pc1.into_push_pull_output();

    let mut node_config = NodeConfig::paper(config::NODE_ID);
    node_config.exchange_period_us = config::PERIOD_US;
    let Ok(mut node) = Node::new(
        node_config,
        tx_queue::QueuedCan::new(can),
        valve,
        status_led,
    ) else {
        halt()
    };
    if node.start().is_err() {
        halt()
    }
    log!(
        "damper node {} up, CAN BTR {:#010x}",
        config::NODE_ID.value(),
        config::CAN_BTR
    );

    let mut tick = dp.TIM2.counter_hz(&mut rcc);
    if tick.start((1_000_000 / config::PERIOD_US).Hz()).is_err() {
        halt()
    }
    tick.listen(Event::Update);
    let mut watchdog = IndependentWatchdog::new(dp.IWDG);
    watchdog.start(config::WATCHDOG_MS.millis());

    cortex_m::interrupt::free(|cs| {
        NODE.borrow(cs).replace(Some(node));
        TICK.borrow(cs).replace(Some((tick, watchdog)));
    });
    set_priorities(&mut cp.NVIC);
    loop {
        cortex_m::asm::wfi();
    }
}

#[allow(unsafe_code)]
fn set_priorities(nvic: &mut cortex_m::peripheral::NVIC) {
    // SAFETY: called once before unmasking, with no critical section depending on priority.
    unsafe {
        nvic.set_priority(Interrupt::CAN1_RX0, 0x10);
        nvic.set_priority(Interrupt::CAN1_TX, 0x10);
        nvic.set_priority(Interrupt::TIM2, 0x20);
        cortex_m::peripheral::NVIC::unmask(Interrupt::CAN1_RX0);
        cortex_m::peripheral::NVIC::unmask(Interrupt::CAN1_TX);
        cortex_m::peripheral::NVIC::unmask(Interrupt::TIM2);
    }
}

fn halt() -> ! {
    // Initialisation failed: stop before the watchdog and the interrupts are started. The
    // valve pin stays in its reset state (input, high impedance); the valve driver must read
    // that as "open" (see the README's flashing section).
    loop {
        cortex_m::asm::nop();
    }
}

#[interrupt]
fn CAN1_RX0() {
    #[cfg(not(feature = "fault-no-fifo-release"))]
    cortex_m::interrupt::free(|cs| {
        // try_borrow_mut: the critical section makes a second borrow impossible, and unlike
        // borrow_mut it has no panicking path.
        if let Ok(mut node) = NODE.borrow(cs).try_borrow_mut() {
            if let Some(node) = node.as_mut() {
                // Errors (a full transmit mailbox, an overrun) are counted by the node.
                let _ = node.poll();
            }
        }
    });
}

#[interrupt]
fn CAN1_TX() {
    // A mailbox completed: frames that waited for one go now.
    cortex_m::interrupt::free(|cs| {
        if let Ok(mut node) = NODE.borrow(cs).try_borrow_mut() {
            if let Some(node) = node.as_mut() {
                node.bus().flush();
            }
        }
    });
}

#[interrupt]
fn TIM2() {
    cortex_m::interrupt::free(|cs| {
        if let Ok(mut tick) = TICK.borrow(cs).try_borrow_mut() {
            if let Some((timer, watchdog)) = tick.as_mut() {
                timer.clear_all_flags();
                watchdog.feed();
            }
        }
        if let Ok(mut node) = NODE.borrow(cs).try_borrow_mut() {
            if let Some(node) = node.as_mut() {
                let before = node.state();
                let _ = node.tick();
                if node.state() != before {
                    log!(
                        "node state {:?} -> {:?}, counters {:?}",
                        before,
                        node.state(),
                        node.counters()
                    );
                }
            }
        }
    });
}
