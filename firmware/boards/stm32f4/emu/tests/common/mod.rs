//! Shared by the emulator's tests: the board ELFs, the host's recorded traffic, and a run of
//! the emulated board on a scripted in-memory bus.

#![allow(dead_code)] // each test binary uses a part of these helpers

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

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
/// `./build-board-elfs` into `$BOARD_ELF_DIR` (default: this crate's `target/board-elfs`).
pub fn board_elf(variant: &str) -> String {
    let dir = std::env::var_os("BOARD_ELF_DIR")
        .map_or_else(|| crate_dir().join("target/board-elfs"), PathBuf::from);
    let path = dir.join(format!("{variant}.elf"));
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
    static TRAFFIC: OnceLock<Vec<Frame>> = OnceLock::new();
    TRAFFIC.get_or_init(record_loopback_traffic).clone()
}

fn record_loopback_traffic() -> Vec<Frame> {
    let root = crate_dir().join("../../../..");
    let host = root.join("target/release/damper-host");
    assert!(
        host.exists(),
        "{} missing: cargo build --release -p damper-host",
        host.display()
    );
    let out = crate_dir().join(format!("target/loopback-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let output = Command::new(&host)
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
        .output()
        .expect("damper-host runs");
    assert!(
        output.status.success(),
        "damper-host run failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let log = std::fs::read_to_string(out.join("traffic.log")).expect("traffic.log");
    let _ = std::fs::remove_dir_all(&out);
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

/// Runs `elf` with a lockstep host: `frames` one at a time from `first`, each next one `delay`
/// after the board's answer, until `stop_after`.
pub fn run_lockstep(
    elf_path: &str,
    frames: Vec<Frame>,
    first: Cycles,
    delay: Cycles,
    stop_after: Cycles,
) -> Run {
    let image = elf::load(elf_path, None).expect("board ELF loads");
    let options = Options {
        bus_bps: 1_000_000,
        mask_tim2_at: None,
        stop_after: Some(stop_after),
    };
    let mut machine =
        Machine::new(&image, options, Recorder::new(None, true, None)).expect("machine");
    let mut bus = ScriptedBus::lockstep(first, delay, frames);
    let outcome = machine.run(&mut bus, &AtomicBool::new(false)).expect("run");
    let mut log = std::mem::replace(
        &mut machine.board_mut().log,
        Recorder::new(None, false, None),
    );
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

/// The host frames to node 0 of the loopback run (with `params`, its parameter requests too),
/// one per 1 ms from `first_ms`, the first `count` of them.
pub fn motion_schedule(first_ms: u64, count: usize) -> Vec<(Cycles, Frame)> {
    host_frames(first_ms, count, true)
}

/// As [`motion_schedule`]; `params` false leaves out the parameter requests (which set, among
/// others, the node's watchdog periods for the lockstep host).
pub fn host_frames(first_ms: u64, count: usize, params: bool) -> Vec<(Cycles, Frame)> {
    let ids: &[u32] = if params { &[0x100, 0x600] } else { &[0x100] };
    loopback_traffic()
        .into_iter()
        .filter(|f| ids.contains(&f.id))
        .take(count)
        .enumerate()
        .map(|(i, f)| (ms(first_ms + i as u64), f))
        .collect()
}

/// The node state a heartbeat frame carries.
pub fn heartbeat_state(frame: &Frame) -> damper_protocol::frame::heartbeat::NodeState {
    let node = damper_protocol::NodeId::new((frame.id - 0x700) as u8).expect("node id");
    damper_protocol::frame::heartbeat::Heartbeat::parse(node, frame.payload())
        .expect("heartbeat parses")
        .state
}
