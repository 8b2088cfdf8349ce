//! The exception model on a hand-assembled program: preemption by priority, tail-chaining,
//! the stack realignment (xPSR bit 9) and the restored thread context.

use std::sync::atomic::AtomicBool;

use stm32f4_emu::bus::ScriptedBus;
use stm32f4_emu::clock;
use stm32f4_emu::elf::Image;
use stm32f4_emu::events::Recorder;
use stm32f4_emu::machine::{Machine, Options, Outcome};

/// MOVW (0xf240) or MOVT (0xf2c0) of `imm` into register `rd` (Thumb-2 T3/T1).
fn mov(op: u16, rd: u16, imm: u16) -> [u16; 2] {
    [
        op | ((imm >> 11) & 1) << 10 | imm >> 12,
        ((imm >> 8) & 7) << 12 | rd << 8 | (imm & 0xff),
    ]
}

fn load32(rd: u16, value: u32) -> Vec<u16> {
    [
        mov(0xf240, rd, value as u16),
        mov(0xf2c0, rd, (value >> 16) as u16),
    ]
    .concat()
}

/// Appends `value` to the log at 0x20000000 (count, then entries): uses r1-r3.
fn log(value: u16) -> Vec<u16> {
    let mut code = load32(2, 0x2000_0000);
    // ldr r3,[r2]; adds r3,#1; str r3,[r2]; movs r1,#value; str.w r1,[r2,r3,lsl #2]
    code.extend([0x6813, 0x3301, 0x6013, 0x2100 | value, 0xf842, 0x1023]);
    code
}

const BX_LR: u16 = 0x4770;
const NVIC_ISER0: u32 = 0xe000_e100;
const NVIC_ISPR0: u32 = 0xe000_e200;
const NVIC_IPR0: u32 = 0xe000_e400;

fn program() -> Image {
    let mut flash = vec![0u16; 0x400];
    let mut put =
        |at: usize, code: &[u16]| flash[at / 2..at / 2 + code.len()].copy_from_slice(code);
    // Vectors: SP 0x20001004 (not 8-byte aligned), reset, IRQ0..2 (exceptions 16..18).
    put(0, &[0x1004, 0x2000, 0x0101, 0x0800]);
    put(0x40, &[0x0201, 0x0800, 0x0301, 0x0800, 0x0381, 0x0800]);
    let mut reset = load32(0, NVIC_ISER0);
    reset.extend([0x2107, 0x6001]); // movs r1,#7; str r1,[r0]: enable IRQ0-2
    reset.extend(load32(0, NVIC_IPR0));
    reset.extend(load32(1, 0x0030_1020)); // IRQ0 0x20, IRQ1 0x10, IRQ2 0x30
    reset.push(0x6001);
    reset.extend(load32(5, 0x2000_0100));
    reset.extend(mov(0xf240, 6, 0x1234)); // r6: a thread register the handlers never touch
    reset.extend(load32(0, NVIC_ISPR0));
    reset.extend([0x2101, 0x6001]); // pend IRQ0
    reset.extend([0x466c, 0x602c, 0x6068, 0x60ae]); // mov r4,sp; str r4,[r5]; str r0,[r5,#4]; str r6,[r5,#8]
    reset.extend([0xbf30, 0xe7fd]); // wfi; b wfi
    put(0x100, &reset);
    // IRQ0: log 0, pend IRQ1, branch (IRQ1 preempts at the end of the translated block, here
    // the branch: the emulator's granularity), log 2.
    let mut irq0 = log(0);
    irq0.extend(load32(0, NVIC_ISPR0));
    irq0.extend([0x2102, 0x6001, 0xe7ff]); // movs r1,#2; str r1,[r0]; b.n next
    irq0.extend(log(2));
    irq0.push(BX_LR);
    put(0x200, &irq0);
    // IRQ1: log 1, pend IRQ2 (lower than IRQ0: it waits, then chains after IRQ0).
    let mut irq1 = log(1);
    irq1.extend(load32(0, NVIC_ISPR0));
    irq1.extend([0x2104, 0x6001, BX_LR]);
    put(0x300, &irq1);
    put(0x380, &[log(3), vec![BX_LR]].concat());
    Image {
        segments: vec![(
            0x0800_0000,
            flash.iter().flat_map(|h| h.to_le_bytes()).collect(),
        )],
    }
}

fn word(bytes: &[u8], index: usize) -> u32 {
    u32::from_le_bytes(bytes[4 * index..4 * index + 4].try_into().unwrap_or([0; 4]))
}

#[test]
fn interrupts_nest_by_priority_tail_chain_and_restore_the_thread() {
    let options = Options {
        bus_bps: 1_000_000,
        mask_tim2_at: None,
        stop_after: Some(clock::from_ms(1)),
    };
    let mut machine =
        Machine::new(&program(), options, Recorder::new(None, false, None)).expect("machine");
    let outcome = machine
        .run(&mut ScriptedBus::default(), &AtomicBool::new(false))
        .expect("run");
    assert_eq!(outcome, Outcome::Stopped);
    let log = machine.memory(0x2000_0000, 20).expect("RAM");
    // IRQ0 (0x20); IRQ1 (0x10) preempts it; IRQ0 ends; IRQ2 (0x30) chained after it.
    assert_eq!(
        (1..=4).map(|i| word(&log, i)).collect::<Vec<_>>(),
        [0, 1, 2, 3],
        "count {}",
        word(&log, 0)
    );
    let thread = machine.memory(0x2000_0100, 12).expect("RAM");
    assert_eq!(
        word(&thread, 0),
        0x2000_1004,
        "SP back to its unaligned value (xPSR bit 9)"
    );
    assert_eq!(word(&thread, 1), NVIC_ISPR0, "r0 restored from the frame");
    assert_eq!(word(&thread, 2), 0x1234, "r6 untouched");
}
