//! The flashed board binary in the loop: the board ELF of the board stage, byte for byte
//! (tests/vm/build-board, its hash checked by the emulator), on an emulated STM32F405
//! (`stm32f4-emu`) whose bxCAN joins vcan0, beside the host and `damper-node`: the closed
//! loop bit-identical to the loopback, the acceptance filter, the failsafe and the
//! independent watchdog, live tuning, a board that must not join the bus, and the board's
//! response time in cycles.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_protocol::frame::heartbeat::{Heartbeat, NodeState};
use damper_protocol::NodeId;
use system_tests::board::{artefacts_dir, event_time_ns, BoardElf, BoardRun, EmulatedBoard};
use system_tests::{host, Capture, NodeProcess};

use super::{exchange, lock, read, require};

/// The bus of these tests.
const BUS: &str = "vcan0";

/// A closed loop short enough for emulation inside the VM's emulation: 1 s, 1,000
/// lockstep exchanges, over the half-round (the relief valve opens and reseats).
const CLOSED_LOOP: [&str; 7] = [
    "--lockstep",
    "--scenario",
    "half-round",
    "--damper",
    "sequential",
    "--duration",
    "1",
];
const CSV: &str = "half-round-sequential.csv";
const EXCHANGES: u64 = 1000;

/// The node's Motion watchdog (`NodeConfig::paper`: 10 periods of 1 ms).
const WATCHDOG_NS: u64 = 10_000_000;
/// The board's independent watchdog (firmware/boards/stm32f4/src/config.rs: 20 ms).
const IWDG_NS: u64 = 20_000_000;
const MS: u64 = 1_000_000;

/// Asserts the emulator stopped cleanly, touched nothing unmodelled and was never reset by
/// its watchdog.
fn assert_clean(run: &BoardRun, what: &str) {
    assert!(
        run.status.success(),
        "{what}: stm32f4-emu exited with {} ({})",
        run.status,
        run.stderr.trim()
    );
    assert!(
        run.stats["unmodelled_access"].is_null(),
        "{what}: {}",
        run.stats["unmodelled_access"]
    );
    assert_eq!(run.stats["iwdg_resets"], 0, "{what}: IWDG resets");
    assert_eq!(run.stats["fifo_overruns"], 0, "{what}: FIFO overruns");
    assert_eq!(
        run.stats["foreign_passed"], 0,
        "{what}: foreign frames passed"
    );
}

fn loopback_run(dir: &Path) {
    let mut args = vec!["run", "--bus", "loopback", "--out", dir.to_str().unwrap()];
    args.extend_from_slice(&CLOSED_LOOP);
    host(&args);
}

/// The frames of a candump log as (id text, data text): `100#7F03...` -> ("100", "7F03...").
fn logged_frames(log: &str) -> Vec<(&str, &str)> {
    log.lines()
        .filter_map(|line| line.rsplit(' ').next()?.split_once('#'))
        .collect()
}

fn count_on(frames: &[(&str, &str)], ids: &[&str]) -> u64 {
    frames.iter().filter(|(id, _)| ids.contains(id)).count() as u64
}

/// Leaves the run's outputs and the candump log for protocol/check_log.py (run on the
/// machine that booted the VM: python-can and cantools are not in the VM).
fn keep_for_the_log_check(name: &str, out: &Path, candump: &str) {
    let Some(artefacts) = artefacts_dir() else {
        return;
    };
    let dir = artefacts.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for file in [CSV, "metrics.json"] {
        std::fs::copy(out.join(file), dir.join(file)).unwrap();
    }
    std::fs::write(dir.join("candump.log"), candump).unwrap();
}

/// The closed loop on vcan0 with the given boards (node 0 first) and damper-node for the
/// nodes without one; its CSV must equal the loopback's, byte for byte.
fn closed_loop_with_boards(boards: &[&str], artefact: &str) -> Vec<BoardRun> {
    let work = tempfile::tempdir().unwrap();
    let (out, loopback) = (work.path().join("vcan"), work.path().join("loopback"));
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let emulated: Vec<EmulatedBoard> = boards
        .iter()
        .map(|name| EmulatedBoard::start(&BoardElf::named(name), BUS, &[]))
        .collect();
    let linux_nodes: Vec<NodeProcess> = (boards.len()..2)
        .map(|node| NodeProcess::start(node as u8, BUS))
        .collect();
    let mut args = vec!["run", "--bus", BUS, "--out", out.to_str().unwrap()];
    args.extend_from_slice(&CLOSED_LOOP);
    let output = host(&args);
    println!("{}", String::from_utf8_lossy(&output.stdout));
    for node in linux_nodes {
        println!("{}", node.stop());
    }
    let runs: Vec<BoardRun> = emulated.into_iter().map(EmulatedBoard::stop).collect();
    let candump = capture.stop();
    loopback_run(&loopback);
    assert!(
        read(&out.join(CSV)) == read(&loopback.join(CSV)),
        "{CSV}: the emulated board{} and the loopback differ",
        if boards.len() > 1 { "s" } else { "" }
    );
    let stats = super::bus_stats(&out, 0);
    assert_eq!(stats["exchanges"], EXCHANGES);
    assert_eq!(stats["late_held"], 0);
    for (node, run) in runs.iter().enumerate() {
        println!("board {node}: {}", run.stats);
        assert_clean(run, boards[node]);
        assert_eq!(run.stats["force_frames_sent"], EXCHANGES, "node {node}");
        assert_eq!(run.stats["response_cycles"]["count"], EXCHANGES);
    }
    keep_for_the_log_check(artefact, &out, &candump);
    runs
}

/// Also the board's response time (the last check, from the same run): cycles
/// from a Motion's arrival in the FIFO to its Force's transmit request.
#[test]
fn board_as_node_0_beside_damper_node_1_is_bit_identical_to_loopback_and_fits_the_timing() {
    let _bus = lock();
    require(BUS);
    let runs = closed_loop_with_boards(&["node0-1M"], "board-and-node");
    response_time_fits_the_timing_analysis(&runs[0].stats);
}

#[test]
fn two_emulated_boards_are_bit_identical_to_loopback() {
    let _bus = lock();
    require(BUS);
    closed_loop_with_boards(&["node0-1M", "node1-1M"], "two-boards");
}

/// Frames on ids node 0 does not own, sent with can-utils' cansend: neighbours of its
/// Motion (0x100) and parameter request (0x600) ids, the other node's and its own
/// outgoing ids, the id range's ends, and frames on node 0's ids that are not data frames
/// of an 11-bit id (an extended id 0x100, remote frames 0x100 and 0x600).
const FOREIGN_FRAMES: [&str; 14] = [
    "0FF#0102030405060708",
    "101#0102030405060708",
    "102#0102030405060708",
    "180#0102030405060708",
    "580#0102030405060708",
    "5FF#0102030405060708",
    "601#0102030405060708",
    "700#0102030405060708",
    "000#00",
    "7FF#FFFFFFFFFFFFFFFF",
    "00000100#0102030405060708",
    "00000600#0102030405060708",
    "100#R",
    "600#R",
];

#[test]
fn the_boards_filter_passes_only_its_own_ids_reconciled_with_the_bus() {
    let _bus = lock();
    require(BUS);
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("vcan");
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let board = EmulatedBoard::start(&BoardElf::named("node0-1M"), BUS, &[]);
    let rear = NodeProcess::start(1, BUS);
    // The foreign frames while the closed loop runs (node 1's frames are foreign too).
    let sender = std::thread::spawn(|| {
        for round in 0..5 {
            std::thread::sleep(Duration::from_millis(100 + 50 * round));
            for frame in FOREIGN_FRAMES {
                let sent = Command::new("cansend").args([BUS, frame]).status();
                assert!(sent.is_ok_and(|s| s.success()), "cansend {frame}");
            }
        }
    });
    let mut args = vec!["run", "--bus", BUS, "--out", out.to_str().unwrap()];
    args.extend_from_slice(&CLOSED_LOOP);
    host(&args);
    sender.join().unwrap();
    println!("{}", rear.stop());
    std::thread::sleep(Duration::from_millis(200));
    let run = board.stop();
    let candump = capture.stop();
    println!("board: {}", run.stats);
    assert_clean(&run, "filters");
    let frames = logged_frames(&candump);
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    // Every frame on the bus while the board ran, less its own, was read off the interface.
    let own = count_on(&frames, &["180", "580", "700"]);
    assert_eq!(n(&run.stats["frames_sent"]), own, "the board's frames");
    assert_eq!(
        n(&run.stats["bus_frames"]),
        frames.len() as u64 - own,
        "frames the board read against candump's {} (its own {own})",
        frames.len()
    );
    // Exactly node 0's Motion and parameter request data frames passed the filter.
    let mine = count_on(&frames, &["100", "600"]) - 10; // less the 5 x 2 remote frames
    assert_eq!(n(&run.stats["passed_filters"]), mine);
    let foreign_sent = 5 * FOREIGN_FRAMES.len() as u64;
    assert!(
        n(&run.stats["bus_frames"]) >= mine + foreign_sent + 2 * EXCHANGES,
        "node 1's and the foreign frames were on the bus"
    );
}

fn heartbeats(candump: &str) -> Vec<NodeState> {
    logged_frames(candump)
        .into_iter()
        .filter(|(id, _)| *id == "700")
        .map(|(_, data)| {
            let bytes = u64::from_str_radix(data, 16).unwrap().to_be_bytes();
            Heartbeat::parse(NodeId::FRONT, &bytes).unwrap().state
        })
        .collect()
}

/// The emulated time of the first `pwm_duty` event at `duty` after `after_ns`.
fn duty_at(run: &BoardRun, duty: f64, after_ns: u64) -> Option<u64> {
    run.events_named("pwm_duty")
        .into_iter()
        .find(|e| event_time_ns(e) > after_ns && e["duty"].as_f64() == Some(duty))
        .map(event_time_ns)
}

#[test]
fn motion_frames_stopping_open_the_valve_within_the_watchdog_and_the_heartbeat_says_failsafe() {
    let _bus = lock();
    require(BUS);
    let work = tempfile::tempdir().unwrap();
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let board = EmulatedBoard::start(&BoardElf::named("node0-1M"), BUS, &[]);
    let mut transport = SocketTransport::open(BUS, None).unwrap();
    for step in 0..300 {
        exchange(&mut transport, step, 0.2);
    }
    // No more Motion frames: the watchdog trips, and the next heartbeat (10 Hz) says so.
    std::thread::sleep(Duration::from_millis(400));
    let run = board.stop();
    let candump = capture.stop();
    assert_clean(&run, "failsafe");
    let last_motion = run
        .events_named("exchange")
        .last()
        .map(|e| event_time_ns(e))
        .expect("exchange events");
    let open = duty_at(&run, 1.0, last_motion).expect("the valve opened (duty 100 %)");
    let after = open - last_motion;
    println!(
        "failsafe: valve fully open {:.3} ms after the last Motion (emulated time)",
        after as f64 / 1e6
    );
    assert!(
        (WATCHDOG_NS..=WATCHDOG_NS + 2 * MS).contains(&after),
        "duty 100 % {after} ns after the last Motion; the watchdog is {WATCHDOG_NS} ns"
    );
    let led_off = run
        .events_named("led")
        .into_iter()
        .any(|e| event_time_ns(e) >= open && e["on"] == false);
    assert!(led_off, "the status LED went off in failsafe");
    let states = heartbeats(&candump);
    assert!(
        states.contains(&NodeState::Run) && states.last() == Some(&NodeState::Failsafe),
        "heartbeats: {states:?}"
    );
}

#[test]
fn a_stopped_tick_resets_the_board_by_its_iwdg_and_it_rejoins_in_init() {
    let _bus = lock();
    require(BUS);
    let mask_at_ms = 300;
    let mut board = EmulatedBoard::start(
        &BoardElf::named("node0-1M"),
        BUS,
        &["--mask-tim2-at-ms", &mask_at_ms.to_string()],
    );
    let reset_and_back = board.wait_until(Duration::from_secs(30), |events| {
        let reset = events.iter().position(|e| e["event"] == "iwdg_reset");
        reset.is_some_and(|at| events[at..].iter().any(|e| e["event"] == "can_sync"))
    });
    assert!(
        reset_and_back,
        "no IWDG reset and rejoin: {:?}",
        board.events()
    );
    // Rejoined: it answers Motion frames again, from init.
    let mut transport = SocketTransport::open(BUS, None).unwrap();
    for step in 0..20 {
        exchange(&mut transport, step, 0.2);
    }
    let run = board.stop();
    assert!(run.status.success(), "{}", run.stderr);
    assert!(run.stats["unmodelled_access"].is_null());
    assert_eq!(run.stats["iwdg_resets"], 1);
    let reset = event_time_ns(run.events_named("iwdg_reset")[0]);
    let masked = mask_at_ms * MS;
    println!(
        "IWDG reset {:.3} ms after the tick stopped (emulated time)",
        (reset - masked) as f64 / 1e6
    );
    assert!(
        (IWDG_NS - MS..=IWDG_NS + MS).contains(&(reset - masked)),
        "IWDG reset at {reset} ns, the tick stopped at {masked} ns"
    );
    let boots: Vec<u64> = run
        .events_named("boot")
        .into_iter()
        .map(event_time_ns)
        .collect();
    assert!(
        boots.len() == 2 && boots[1] >= reset,
        "boots at {boots:?}, the reset at {reset}"
    );
    // Back in init: the valve fully open, the LED off, until the first Motion.
    let open = duty_at(&run, 1.0, reset).expect("duty 100 % after the reset");
    let first_exchange = run
        .events_named("exchange")
        .into_iter()
        .map(event_time_ns)
        .find(|t| *t > reset)
        .expect("exchanges after the reset");
    assert!(open < first_exchange);
    assert_eq!(run.stats["force_frames_sent"], 20);
}

#[test]
fn node_set_retunes_the_emulated_board_acknowledged_and_read_back() {
    let _bus = lock();
    require(BUS);
    let board = EmulatedBoard::start(&BoardElf::named("node0-1M"), BUS, &[]);
    let mut transport = SocketTransport::open(BUS, None).unwrap();
    let mut client = ParamClient::new(Duration::from_secs(2));
    client.resync(&mut transport, NodeId::FRONT).unwrap();
    let cap = |f: &damper_protocol::frame::force::Force| f.force_n - f.gas_force_n;
    let before = cap(&exchange(&mut transport, 0, 1.0));
    let set = host(&["node", "set", "--bus", BUS, "--node", "0", "--tf", "2"]);
    let set_text = String::from_utf8_lossy(&set.stdout).into_owned();
    println!("{set_text}");
    let after = cap(&exchange(&mut transport, 1, 1.0));
    let get = host(&["node", "get", "--bus", BUS, "--node", "0"]);
    let get_text = String::from_utf8_lossy(&get.stdout).into_owned();
    println!("{get_text}");
    let run = board.stop();
    assert_clean(&run, "live tuning");
    assert!((before - 1226.4).abs() < 0.5, "cap at tf = 1: {before} N");
    assert!(
        (after / before - 2.0).abs() < 1e-3,
        "cap at tf = 2: {after} N"
    );
    assert!(
        set_text.contains("node 0: TuningFactor = 2 (read back)"),
        "acknowledged: {set_text}"
    );
    assert!(
        get_text.lines().any(|l| l == "node 0: TuningFactor = 2"),
        "read back by `node get`: {get_text}"
    );
}

#[test]
fn a_500_kbit_board_does_not_join_the_1_mbit_bus() {
    let _bus = lock();
    require(BUS);
    let work = tempfile::tempdir().unwrap();
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let board = EmulatedBoard::start(&BoardElf::named("node0-500k"), BUS, &[]);
    // A Motion for node 0 (the protocol crate's literal frame) and a host that connects.
    let sent = Command::new("cansend")
        .args([BUS, "100#7F0350C300F0D8FF"])
        .status()
        .unwrap();
    assert!(sent.success());
    let connect = Command::new(system_tests::bin("damper-host"))
        .args(["node", "get", "--bus", BUS, "--node", "0"])
        .output()
        .unwrap();
    let run = board.stop();
    let candump = capture.stop();
    let refusal = String::from_utf8_lossy(&connect.stderr);
    println!("host: {refusal}board: {}", run.stderr);
    assert!(
        !connect.status.success(),
        "the host connected to a 500 kbit/s board"
    );
    assert_eq!(refusal.trim().lines().count(), 1, "one line: {refusal}");
    assert!(refusal.contains("no acknowledge"), "{refusal}");
    assert!(
        run.stderr.contains("not synchronising"),
        "the emulator said why: {}",
        run.stderr
    );
    assert!(run.events_named("can_sync").is_empty());
    assert_eq!(run.stats["frames_sent"], 0);
    assert_eq!(run.stats["passed_filters"], 0);
    let from_board = count_on(&logged_frames(&candump), &["180", "580", "700"]);
    assert_eq!(from_board, 0, "frames from the board on the bus: {candump}");
}

/// The board's measured response against the timing analysis: `timing` with the worst
/// response as the node's execution time must still fit the exchange bound (0.8 T at 1 kHz,
/// 2 nodes, 1 Mbit/s).
fn response_time_fits_the_timing_analysis(stats: &serde_json::Value) {
    let cycles = &stats["response_cycles"];
    let cycle = |name: &str| cycles[name].as_u64().unwrap();
    let (p50, p99, max) = (cycle("p50"), cycle("p99"), cycle("max"));
    let per_exchange = &stats["cycles_per_exchange"];
    println!(
        "board response: p50 {p50} p99 {p99} max {max} cycles from Motion arrival to Force \
         transmit request ({:.2} us at 168 MHz); {} p50 / {} max instructions per exchange",
        max as f64 / 168.0,
        per_exchange["p50"],
        per_exchange["max"]
    );
    assert!(0 < p50 && p50 <= p99 && p99 <= max, "{cycles}");
    let timing = host(&["timing", "--node-instructions", &max.to_string()]);
    println!("{}", String::from_utf8_lossy(&timing.stdout));
}
