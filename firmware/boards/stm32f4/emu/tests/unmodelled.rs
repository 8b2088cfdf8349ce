//! No silent zeros: an access to an address or register the emulator does not model stops it
//! with one line naming the access, the address and the program counter.

use std::sync::atomic::AtomicBool;

use stm32f4_emu::bus::ScriptedBus;
use stm32f4_emu::clock;
use stm32f4_emu::elf::Image;
use stm32f4_emu::events::Recorder;
use stm32f4_emu::machine::{Machine, Options, Outcome};

/// A flash image: initial SP, reset vector to 0x08000008, then `code` (Thumb halfwords)
/// after `movw r0, #lo; movt r0, #hi` loading `address` into r0.
fn image(address: u32, code: &[u16]) -> Image {
    let (lo, hi) = (address & 0xffff, address >> 16);
    let mov = |op: u32, imm: u32| {
        // MOVW/MOVT (T3/T1): 11110 i 10 x1 00 imm4 | 0 imm3 Rd(r0) imm8
        let first = op | (imm >> 12) | ((imm >> 11) & 1) << 10;
        let second = ((imm >> 8) & 7) << 12 | (imm & 0xff);
        [first as u16, second as u16]
    };
    let mut halfwords: Vec<u16> = vec![0x1000, 0x2000, 0x0009, 0x0800]; // SP 0x20001000, reset 0x08000009
    halfwords.extend(mov(0xf240, lo));
    halfwords.extend(mov(0xf2c0, hi));
    halfwords.extend(code);
    halfwords.push(0xe7fe); // b .
    Image {
        segments: vec![(
            0x0800_0000,
            halfwords.iter().flat_map(|h| h.to_le_bytes()).collect(),
        )],
    }
}

fn run(image: &Image) -> Outcome {
    let options = Options {
        bus_bps: 1_000_000,
        mask_tim2_at: None,
        stop_after: Some(clock::from_ms(1)),
    };
    let mut machine =
        Machine::new(image, options, Recorder::new(None, false, None)).expect("machine");
    machine
        .run(&mut ScriptedBus::default(), &AtomicBool::new(false))
        .expect("run")
}

const LDR_R1_R0: u16 = 0x6801; // ldr r1, [r0]
const STR_R1_R0: u16 = 0x6001; // str r1, [r0]
const LDRH_R1_R0: u16 = 0x8801; // ldrh r1, [r0]

#[test]
fn a_read_of_an_unmodelled_peripheral_stops_with_one_line() {
    // I2C1 is not modelled.
    let outcome = run(&image(0x4000_5400, &[LDR_R1_R0]));
    assert_eq!(
        outcome,
        Outcome::Unmodelled("unmodelled: read 4 at 0x40005400 pc 0x08000010".into())
    );
}

#[test]
fn an_unmodelled_register_of_a_modelled_peripheral_stops_too() {
    // CAN1 at 0x40006400: offset 0x020 is reserved.
    let outcome = run(&image(0x4000_6420, &[LDRH_R1_R0]));
    assert_eq!(
        outcome,
        Outcome::Unmodelled("unmodelled: read 2 at 0x40006420 pc 0x08000010".into())
    );
}

#[test]
fn writes_to_flash_and_accesses_to_unmapped_memory_stop() {
    let flash_write = run(&image(0x0800_0100, &[STR_R1_R0]));
    assert!(
        matches!(&flash_write, Outcome::Unmodelled(l) if l.starts_with("unmodelled: write 4 at 0x08000100 pc 0x080000")),
        "{flash_write:?}"
    );
    let unmapped = run(&image(0x6000_0000, &[LDR_R1_R0]));
    assert!(
        matches!(&unmapped, Outcome::Unmodelled(l) if l.starts_with("unmodelled: read 4 at 0x60000000 pc 0x080000")),
        "{unmapped:?}"
    );
}

#[test]
fn modelled_registers_run_on() {
    // RCC CR (0x40023800) is modelled: the program reaches its loop and the time limit.
    assert_eq!(run(&image(0x4002_3800, &[LDR_R1_R0])), Outcome::Stopped);
}
