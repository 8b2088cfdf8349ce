//! The emulator fits a small VM: creating the machine reserves tens of MiB, not Unicorn's
//! default 1 GiB translation buffer.

mod common;

use common::*;
use stm32f4_emu::events::Recorder;
use stm32f4_emu::machine::{Machine, Options};

fn virtual_memory_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = status
        .lines()
        .find(|l| l.starts_with("VmSize:"))
        .expect("VmSize");
    line.split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .expect("a number")
}

#[test]
fn a_machine_reserves_less_than_256_mib() {
    let image = stm32f4_emu::elf::load(&board_elf("node0-1M"), None).expect("ELF");
    let before = virtual_memory_kib();
    let options = Options {
        bus_bps: 1_000_000,
        mask_tim2_at: None,
        stop_after: None,
    };
    let machine = Machine::new(&image, options, Recorder::new(None, false, None)).expect("machine");
    let reserved_mib = virtual_memory_kib().saturating_sub(before) / 1024;
    eprintln!("a machine reserves {reserved_mib} MiB of virtual memory");
    assert!(reserved_mib < 256, "{reserved_mib} MiB");
    drop(machine);
}
