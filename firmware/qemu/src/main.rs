//! The firmware's behaviour checks (`damper_firmware::selftest`) and its cycle budget on an
//! emulated Cortex-M4 with FPU (QEMU mps2-an386), reported over semihosting.
//!
//! Output: one `selftest <name> <digest> ok|FAILED` line per check (compared with the host's
//! by `firmware/qemu/run`), the instruction counts, and a closing `N passed, M failed` line;
//! the exit code is non-zero if a check failed.
//!
//! Instruction counts: QEMU runs with `-icount shift=0` (every instruction advances virtual
//! time by 1 ns) and SysTick counts virtual core-clock ticks; a loop of known length calibrates
//! instructions per tick, so the figures are exact to the calibration's rounding and the same
//! on every run.
#![no_std]
#![no_main]

use core::arch::asm;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use damper_firmware::selftest::{motion_test_frame, test_node, CHECKS};
use damper_firmware::{DamperCore, MotionSample, StrutConfig};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    hprintln!("panic");
    debug::exit(debug::EXIT_FAILURE);
    halt()
}

fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

const EXCHANGES: u32 = 1500;

const STACK_PAINT: u32 = 0x5afe_c0de;

extern "C" {
    static mut __sheap: u32;
    static _stack_start: u32;
}

/// Fills the free RAM between the statics and the current stack pointer with a pattern.
#[allow(unsafe_code)]
fn paint_stack() {
    // SAFETY: writes only words between the end of the statics (__sheap) and 256 bytes below
    // the current stack pointer, memory that nothing uses yet.
    unsafe {
        let mut word = core::ptr::addr_of_mut!(__sheap);
        let limit = (cortex_m::register::msp::read() - 256) as *mut u32;
        while word < limit {
            word.write_volatile(STACK_PAINT);
            word = word.add(1);
        }
    }
}

/// Deepest stack use since [`paint_stack`] [bytes].
#[allow(unsafe_code)]
fn stack_high_water_bytes() -> u32 {
    // SAFETY: reads the painted region word by word; it lies inside RAM.
    unsafe {
        let mut word = core::ptr::addr_of_mut!(__sheap) as *const u32;
        let top = core::ptr::addr_of!(_stack_start) as u32;
        while word.read_volatile() == STACK_PAINT {
            word = word.add(1);
        }
        top - word as u32
    }
}

fn ticks_elapsed(start: u32, end: u32) -> u32 {
    // SysTick counts down, 24 bits.
    start.wrapping_sub(end) & 0x00ff_ffff
}

/// Instructions per SysTick tick, from a loop of exactly 2 instructions per iteration.
fn instructions_per_tick(syst: &SYST) -> f32 {
    let iterations: u32 = 200_000;
    let start = SYST::get_current();
    // SAFETY: a register-only countdown loop: `subs` and `bne`, 2 instructions per turn.
    #[allow(unsafe_code)]
    unsafe {
        asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) iterations => _, options(nomem, nostack));
    }
    let end = SYST::get_current();
    let _ = syst;
    (2 * iterations) as f32 / ticks_elapsed(start, end) as f32
}

#[entry]
fn main() -> ! {
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        debug::exit(debug::EXIT_FAILURE);
        halt()
    };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00ff_ffff);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    paint_stack();
    let (mut passed, mut failed) = (0u32, 0u32);
    for (name, check) in CHECKS {
        let outcome = check();
        let verdict = if outcome.passed { "ok" } else { "FAILED" };
        hprintln!("selftest {} {:08x} {}", name, outcome.digest, verdict);
        if outcome.passed {
            passed += 1;
        } else {
            failed += 1;
        }
    }

    let per_tick = instructions_per_tick(&cp.SYST);
    hprintln!(
        "cycles: calibration {:.2} instructions per SysTick tick",
        per_tick
    );

    // One exchange: decode Motion, E2E check, integrate, force and slope, encode Force.
    let frames: [_; 15] = core::array::from_fn(|i| {
        let dz = (i as f32 - 7.0) * 0.15;
        motion_test_frame(i as u64, dz, 0.001 * i as f32)
    });
    if let Some(mut node) = test_node() {
        let start = SYST::get_current();
        for k in 0..EXCHANGES {
            let _ = node.handle_frame(&frames[(k % 15) as usize]);
        }
        let ticks = ticks_elapsed(start, SYST::get_current());
        let per_exchange = ticks as f32 * per_tick / EXCHANGES as f32;
        hprintln!("cycles: exchange {:.0} instructions", per_exchange);
        for rate in [1_000.0f32, 5_000.0, 10_000.0] {
            hprintln!(
                "cycles: share of a 168 MHz core at {:.0} kHz: {:.3} %",
                rate / 1000.0,
                per_exchange * rate / 168.0e6 * 100.0
            );
        }
    }
    if let Ok(mut core) = DamperCore::new(&StrutConfig::sequential(6.04524e5), 1e-3) {
        let start = SYST::get_current();
        for k in 0..EXCHANGES {
            let dz = (k % 15) as f32 * 0.1 - 0.7;
            let _ = core.step(Some(MotionSample {
                relative_velocity_m_s: dz,
                relative_displacement_m: Some(0.001),
            }));
        }
        let ticks = ticks_elapsed(start, SYST::get_current());
        hprintln!(
            "cycles: damper step {:.0} instructions",
            ticks as f32 * per_tick / EXCHANGES as f32
        );
    }
    hprintln!(
        "stack: deepest use {} bytes (checks, node exchanges, core steps)",
        stack_high_water_bytes()
    );
    hprintln!("{} passed, {} failed", passed, failed);
    debug::exit(if failed == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    halt()
}
