//! The firmware's behaviour checks (`damper_selftest`) and its cycle budget on an
//! emulated Cortex-M4 with FPU (QEMU mps2-an386), reported over semihosting.
//!
//! Output: one `selftest <name> <digest> ok|FAILED` line per check (compared with the host's
//! by `firmware/qemu/run`), the instruction counts, one `bound <name> <measured> <limit> ok|FAILED`
//! line per enforced bound (instructions per node exchange, every benchmark frame answered,
//! deepest stack use), and a closing `N passed, M failed` line; the exit code is non-zero if a
//! check failed or a bound was not met.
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
use damper_firmware::node::FrameOutcome;
use damper_firmware::{DamperCore, MotionSample, StrutConfig};
use damper_protocol::frame::force::Force;
use damper_protocol::{AliveCounter, FrameId, NodeId};
use damper_selftest::{motion_test_frame, test_node, CHECKS};
use embedded_can::{Frame, Id};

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

/// Budget of one node exchange (decode Motion, E2E check, integrate, force and slope, encode
/// Force) [instructions]: the README's target.
const EXCHANGE_BUDGET_INSTRUCTIONS: u32 = 1500;

/// Deepest stack use allowed [bytes]: with the board's statics (288 B) RAM in use stays
/// under 4 KiB.
const STACK_BOUND_BYTES: u32 = 3584;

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

/// What the benchmark loop gave.
struct ExchangeRun {
    /// SysTick ticks the loop took.
    ticks: u32,
    /// Motions the handler's outcome says were answered.
    outcomes_answered: u32,
    /// Frames the mock port transmitted (it counts them itself).
    transmitted: u32,
    /// The node's own count of answers.
    counted: u32,
    /// Whether the last frame on the bus is the Force echoing the last Motion's counter.
    last_is_the_answer: bool,
}

/// Runs the benchmark's Motions through a node. Never inlined: its node and frames live on
/// the stack only while it runs, not under the printing of the results.
#[inline(never)]
fn run_exchanges() -> Option<ExchangeRun> {
    let frames: [_; 15] = core::array::from_fn(|i| {
        let dz = (i as f32 - 7.0) * 0.15;
        motion_test_frame(i as u64, dz, 0.001 * i as f32)
    });
    let mut node = test_node()?;
    let mut outcomes_answered = 0u32;
    let start = SYST::get_current();
    for k in 0..EXCHANGES {
        // Tallying the outcome is part of the measured loop: the count errs high, not low.
        let outcome = node.handle_frame(&frames[(k % 15) as usize]);
        outcomes_answered += u32::from(matches!(outcome, Ok(FrameOutcome::Answered(_))));
    }
    let ticks = ticks_elapsed(start, SYST::get_current());
    let last_is_the_answer = node.bus().last.is_some_and(|frame| {
        let force_id = FrameId::Force(NodeId::FRONT).raw();
        matches!(frame.id(), Id::Standard(id) if id.as_raw() == force_id)
            && Force::parse(NodeId::FRONT, frame.data()).is_ok_and(|force| {
                force.counter == AliveCounter::for_step(u64::from((EXCHANGES - 1) % 15))
            })
    });
    Some(ExchangeRun {
        ticks,
        outcomes_answered,
        transmitted: node.bus().sent,
        counted: node.counters().answered,
        last_is_the_answer,
    })
}

/// Measures one node exchange (decode Motion, E2E check, integrate, force and slope, encode
/// Force) over the benchmark's Motions and checks that every one was answered (by the
/// handler's outcomes, the mock port's count and the node's counter, the last frame the last
/// Motion's Force); the bounds not met.
fn benchmark_exchanges(per_tick: f32) -> u32 {
    let mut over = 0u32;
    if let Some(run) = run_exchanges() {
        let ExchangeRun {
            ticks,
            outcomes_answered,
            transmitted,
            counted,
            last_is_the_answer,
        } = run;
        let per_exchange = ticks as f32 * per_tick / EXCHANGES as f32;
        hprintln!("cycles: exchange {:.0} instructions", per_exchange);
        for rate in [1_000.0f32, 5_000.0, 10_000.0] {
            hprintln!(
                "cycles: share of a 168 MHz core at {:.0} kHz: {:.3} %",
                rate / 1000.0,
                per_exchange * rate / 168.0e6 * 100.0
            );
        }
        let instructions = (per_exchange + 0.5) as u32;
        if !bound(
            "exchange_instructions",
            instructions,
            EXCHANGE_BUDGET_INSTRUCTIONS,
            instructions <= EXCHANGE_BUDGET_INSTRUCTIONS,
            "instructions",
        ) {
            over += 1;
        }
        hprintln!(
            "exchanges answered: {} by outcome, {} frames transmitted, {} by the node's counter; \
             last frame the Force of the last Motion: {}",
            outcomes_answered,
            transmitted,
            counted,
            last_is_the_answer
        );
        let answered = outcomes_answered.min(transmitted).min(counted);
        if !bound(
            "exchanges_answered",
            answered,
            EXCHANGES,
            outcomes_answered == EXCHANGES
                && transmitted == EXCHANGES
                && counted == EXCHANGES
                && last_is_the_answer,
            "Motion frames answered",
        ) {
            over += 1;
        }
    } else {
        hprintln!("bound exchange_instructions FAILED: the benchmark node did not start");
        over += 1;
    }
    over
}

/// Prints a bound's verdict; true if `measured` is within it.
fn bound(name: &str, measured: u32, limit: u32, within: bool, unit: &str) -> bool {
    if within {
        hprintln!("bound {} {} {} ok", name, measured, limit);
    } else {
        hprintln!(
            "bound {} {} {} FAILED: measured {} {}, the bound is {} {}",
            name,
            measured,
            limit,
            measured,
            unit,
            limit,
            unit
        );
    }
    within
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

    // Bounds not met (a missing measurement counts as one).
    let mut over = benchmark_exchanges(per_tick);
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
    let stack = stack_high_water_bytes();
    hprintln!(
        "stack: deepest use {} bytes (checks, node exchanges, core steps)",
        stack
    );
    if !bound(
        "stack_bytes",
        stack,
        STACK_BOUND_BYTES,
        stack <= STACK_BOUND_BYTES,
        "bytes",
    ) {
        over += 1;
    }
    hprintln!(
        "{} passed, {} failed, {} bounds not met",
        passed,
        failed,
        over
    );
    debug::exit(if failed == 0 && over == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    halt()
}
