//! Shared by the emulator's tests: the board ELFs, the host's recorded traffic, and a run of
//! the emulated board on a scripted in-memory bus.

#![allow(dead_code)] // each test binary uses a part of these helpers

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use stm32f4_emu::bus::ScriptedBus;
use stm32f4_emu::bxcan::Frame;
use stm32f4_emu::clock::{self, Cycles};
use stm32f4_emu::elf;
use stm32f4_emu::events::{Event, Recorder};
use stm32f4_emu::machine::{Machine, Options, Outcome};

/// The crate's directory.
pub fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The board ELF of `variant` (node0-1M, node1-1M, node0-500k, fault-...), built by
/// `./build-board-elfs`.
pub fn board_elf(variant: &str) -> String {
    let path = crate_dir()
        .join("target/board-elfs")
        .join(format!("{variant}.elf"));
    assert!(
        path.exists(),
        "{} missing: run ./build-board-elfs first",
        path.display()
    );
    path.to_string_lossy().into_owned()
}

/// A frame of a candump-format line `(t) iface ID#HEX`.
pub fn parse_candump(line: &str) -> Option<Frame> {
    let field = line.split_whitespace().nth(2)?;
    let (id, data) = field.split_once('#')?;
    let id = u16::from_str_radix(id, 16).ok()?;
    let bytes: Option<Vec<u8>> = (0..data.len() / 2)
        .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16).ok())
        .collect();
    Some(Frame::standard(id, &bytes?))
}

/// The frames of the host's `traffic.log` for a 1 s lockstep loopback run of the half-round
/// (sequential damper), in order.
pub fn loopback_traffic() -> Vec<Frame> {
    let root = crate_dir().join("../../../..");
    let host = root.join("target/release/damper-host");
    assert!(
        host.exists(),
        "{} missing: cargo build --release -p damper-host",
        host.display()
    );
    let out = crate_dir().join("target/loopback-run");
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(&host)
        .args([
            "run",
            "--bus",
            "loopback",
            "--lockstep",
            "--scenario",
            "half-round",
        ])
        .args(["--damper", "sequential", "--duration", "1", "--out"])
        .arg(&out)
        .status()
        .expect("damper-host runs");
    assert!(status.success(), "damper-host run failed");
    let log = std::fs::read_to_string(out.join("traffic.log")).expect("traffic.log");
    log.lines().filter_map(parse_candump).collect()
}

/// What a run of the emulated board produced.
pub struct Run {
    pub outcome: Outcome,
    pub sent: Vec<(Cycles, Frame)>,
    pub events: Vec<(Cycles, Event)>,
    pub log: Recorder,
}

/// Runs `elf` on a scripted bus at `bus_bps`, delivering `incoming` (arrival cycle, frame),
/// until `stop_after`.
pub fn run_board(
    elf_path: &str,
    bus_bps: u32,
    incoming: Vec<(Cycles, Frame)>,
    stop_after: Cycles,
    mask_tim2_at: Option<Cycles>,
) -> Run {
    let image = elf::load(elf_path, None).expect("board ELF loads");
    let options = Options {
        bus_bps,
        mask_tim2_at,
        stop_after: Some(stop_after),
    };
    let mut machine =
        Machine::new(&image, options, Recorder::new(None, true, None)).expect("machine");
    let mut bus = ScriptedBus::default();
    for (at, frame) in incoming {
        bus.push(at, frame);
    }
    let outcome = machine.run(&mut bus, &AtomicBool::new(false)).expect("run");
    let board = machine.board_mut();
    let log = std::mem::replace(&mut board.log, Recorder::new(None, false, None));
    let mut log = log;
    let events = log.kept.take().unwrap_or_default();
    Run {
        outcome,
        sent: bus.sent,
        events,
        log,
    }
}

/// Cycles of `ms` milliseconds.
pub fn ms(ms: u64) -> Cycles {
    clock::from_ms(ms)
}
