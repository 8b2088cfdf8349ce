//! The flashed board binary in the loop: the board ELF of the board stage, byte for byte
//! (tests/vm/build-board, its hash checked by the emulator), on an emulated STM32F405
//! (`stm32f4-emu`) whose bxCAN joins vcan0, beside the host and `damper-node`: the closed
//! loop bit-identical to the loopback, the acceptance filter, the failsafe and the
//! independent watchdog, live tuning, a board that must not join the bus, and the board's
//! response time in cycles.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::Transport;
use damper_protocol::frame::heartbeat::{Heartbeat, NodeState};
use damper_protocol::{FrameId, NodeId};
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

/// What is wrong with an emulator run: an unclean exit, an unmodelled access, an IWDG
/// reset, a FIFO overrun, a foreign frame passed by the filter (empty if nothing).
fn faults_of(run: &BoardRun, what: &str) -> Vec<String> {
    let mut faults = Vec::new();
    if !run.status.success() {
        faults.push(format!(
            "{what}: exit {} ({})",
            run.status,
            run.stderr.trim()
        ));
    }
    if !run.stats["unmodelled_access"].is_null() {
        faults.push(format!("{what}: {}", run.stats["unmodelled_access"]));
    }
    for counter in ["iwdg_resets", "fifo_overruns", "foreign_passed"] {
        if run.stats[counter] != 0 {
            faults.push(format!("{what}: {counter} {}", run.stats[counter]));
        }
    }
    faults
}

fn assert_clean(run: &BoardRun, what: &str) {
    let faults = faults_of(run, what);
    assert!(faults.is_empty(), "{faults:?}");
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

/// A closed loop on vcan0 with emulated boards (node 0 first) and damper-node for the
/// nodes without one.
struct BoardLoop {
    /// What went wrong: the host's run failed, the CSV differs from the loopback's, an
    /// exchange was missed, a board run was not clean (empty if nothing).
    faults: Vec<String>,
    runs: Vec<BoardRun>,
    out: tempfile::TempDir,
    candump: String,
}

fn closed_loop_with_boards(boards: &[&str]) -> BoardLoop {
    let work = tempfile::tempdir().unwrap();
    let (out, loopback) = (work.path().join("vcan"), work.path().join("loopback"));
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let emulated: Vec<EmulatedBoard> = boards
        .iter()
        .zip([NodeId::FRONT, NodeId::REAR])
        .map(|(name, node)| EmulatedBoard::start(&BoardElf::named(name), node, BUS, &[]))
        .collect();
    let linux_nodes: Vec<NodeProcess> = (boards.len()..2)
        .map(|node| NodeProcess::start(node as u8, BUS))
        .collect();
    let output = Command::new(system_tests::bin("damper-host"))
        .args(["run", "--bus", BUS, "--out", out.to_str().unwrap()])
        .args(CLOSED_LOOP)
        .output()
        .unwrap();
    println!("{}", String::from_utf8_lossy(&output.stdout));
    for node in linux_nodes {
        println!("{}", node.stop());
    }
    let runs: Vec<BoardRun> = emulated.into_iter().map(EmulatedBoard::stop).collect();
    let candump = capture.stop();
    let mut faults = Vec::new();
    if output.status.success() {
        loopback_run(&loopback);
        if read(&out.join(CSV)) != read(&loopback.join(CSV)) {
            faults.push(format!(
                "{CSV}: the emulated boards' and the loopback's differ"
            ));
        }
        let stats = super::bus_stats(&out, 0);
        if stats["exchanges"] != EXCHANGES || stats["late_held"] != 0 {
            faults.push(format!("the host's bus statistics: {stats}"));
        }
    } else {
        let stderr = String::from_utf8_lossy(&output.stderr);
        faults.push(format!("the host's run failed: {}", stderr.trim()));
    }
    for (run, name) in runs.iter().zip(boards) {
        println!("{name}: {}", run.stats);
        faults.extend(faults_of(run, name));
        if run.stats["force_frames_sent"] != EXCHANGES {
            faults.push(format!(
                "{name}: {} Force frames",
                run.stats["force_frames_sent"]
            ));
        }
    }
    BoardLoop {
        faults,
        runs,
        out: work,
        candump,
    }
}

/// Runs the closed loop, requires it faultless, and leaves its outputs and candump log for
/// protocol/check_log.py (run on the machine that booted the VM: python-can and cantools
/// are not in the VM).
/// (The boards' events and statistics go with them, to look into a failure.)
fn faultless_closed_loop(boards: &[&str], artefact: &str) -> Vec<BoardRun> {
    let run = closed_loop_with_boards(boards);
    if let Some(artefacts) = artefacts_dir() {
        let dir = artefacts.join(artefact);
        std::fs::create_dir_all(&dir).unwrap();
        for file in [CSV, "metrics.json"] {
            let _ = std::fs::copy(run.out.path().join("vcan").join(file), dir.join(file));
        }
        std::fs::write(dir.join("candump.log"), &run.candump).unwrap();
        for (board, name) in run.runs.iter().zip(boards) {
            let events: Vec<String> = board.events.iter().map(|e| e.to_string()).collect();
            std::fs::write(dir.join(format!("{name}.events")), events.join("\n")).unwrap();
            std::fs::write(dir.join(format!("{name}.stats")), board.stats.to_string()).unwrap();
        }
    }
    assert!(run.faults.is_empty(), "{:?}", run.faults);
    for board in &run.runs {
        assert_eq!(board.stats["response_cycles"]["count"], EXCHANGES);
    }
    run.runs
}

/// Also the board's response time (the last check, from the same run): cycles
/// from a Motion's arrival in the FIFO to its Force's transmit request.
#[test]
fn board_as_node_0_beside_damper_node_1_is_bit_identical_to_loopback_and_fits_the_timing() {
    let _bus = lock();
    require(BUS);
    let runs = faultless_closed_loop(&["node0-1M"], "board-and-node");
    response_time_fits_the_timing_analysis(&runs[0].stats);
}

#[test]
fn two_emulated_boards_are_bit_identical_to_loopback() {
    let _bus = lock();
    require(BUS);
    faultless_closed_loop(&["node0-1M", "node1-1M"], "two-boards");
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

/// Times each of [`FOREIGN_FRAMES`] goes on the bus in the filter check.
const FOREIGN_ROUNDS: u64 = 5;

/// How many of the foreign frames cansend put on the bus are on `ids`.
fn foreign_on(ids: &[&str]) -> u64 {
    let on = |f: &&&str| f.split_once('#').is_some_and(|(id, _)| ids.contains(&id));
    FOREIGN_ROUNDS * FOREIGN_FRAMES.iter().filter(on).count() as u64
}

/// The filter check on board `elf` (node 0) during a closed loop with damper-node as node 1
/// and the foreign frames: what it found wrong (empty if nothing).
fn filter_faults(elf: &str) -> Vec<String> {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("vcan");
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let board = EmulatedBoard::start(&BoardElf::named(elf), NodeId::FRONT, BUS, &[]);
    let rear = NodeProcess::start(1, BUS);
    let sender = std::thread::spawn(|| {
        for round in 0..FOREIGN_ROUNDS {
            std::thread::sleep(Duration::from_millis(100 + 50 * round));
            for frame in FOREIGN_FRAMES {
                let sent = Command::new("cansend").args([BUS, frame]).status();
                assert!(sent.is_ok_and(|s| s.success()), "cansend {frame}");
            }
        }
    });
    let run_status = Command::new(system_tests::bin("damper-host"))
        .args(["run", "--bus", BUS, "--out", out.to_str().unwrap()])
        .args(CLOSED_LOOP)
        .status()
        .unwrap();
    sender.join().unwrap();
    println!("{}", rear.stop());
    std::thread::sleep(Duration::from_millis(200));
    let run = board.stop();
    let candump = capture.stop();
    println!("{elf}: {}", run.stats);
    let mut faults = faults_of(&run, elf);
    if !run_status.success() {
        faults.push(format!("the host's run failed ({run_status})"));
    }
    let frames = logged_frames(&candump);
    let n = |name: &str| run.stats[name].as_u64().unwrap_or(u64::MAX);
    let outgoing = ["180", "580", "700"];
    let own = count_on(&frames, &outgoing) - foreign_on(&outgoing);
    // Exactly node 0's Motion and parameter request data frames may pass the filter.
    let mine = frames
        .iter()
        .filter(|(id, data)| ["100", "600"].contains(id) && !data.starts_with('R'))
        .count() as u64;
    let checks = [
        ("frames sent, against candump's", n("frames_sent"), own),
        (
            "frames read off the bus, against candump's less the board's",
            n("bus_frames"),
            frames.len() as u64 - own,
        ),
        (
            "frames passed, against node 0's data frames",
            n("passed_filters"),
            mine,
        ),
    ];
    for (what, emulator, bus) in checks {
        if emulator != bus {
            faults.push(format!("{what}: {emulator} and {bus}"));
        }
    }
    let foreign = FOREIGN_ROUNDS * FOREIGN_FRAMES.len() as u64;
    if (frames.len() as u64) < mine + foreign + 2 * EXCHANGES {
        faults.push(format!(
            "{} frames on the bus: not the whole closed loop and the foreign frames",
            frames.len()
        ));
    }
    faults
}

#[test]
fn the_boards_filter_passes_only_its_own_ids_reconciled_with_the_bus() {
    let _bus = lock();
    require(BUS);
    let faults = filter_faults("node0-1M");
    assert!(faults.is_empty(), "{faults:?}");
}

/// Negative check: a board whose filter also passes a foreign id (node 1's Motion: the board
/// crate's test-only `fault-foreign-filter` feature) fails the filter check.
#[test]
fn a_board_whose_filter_passes_a_foreign_id_is_caught() {
    let _bus = lock();
    require(BUS);
    let faults = filter_faults("fault-foreign-filter");
    println!("caught: {faults:?}");
    assert!(
        faults.iter().any(|f| f.contains("foreign_passed")),
        "the foreign-filter board passed the filter check: {faults:?}"
    );
}

/// Negative check: a board whose receive handler never releases its FIFO (the board crate's
/// test-only `fault-no-fifo-release` feature) fails the closed loop.
#[test]
fn a_board_whose_handler_keeps_its_fifo_is_caught() {
    let _bus = lock();
    require(BUS);
    let faults = closed_loop_with_boards(&["fault-no-fifo-release"]).faults;
    println!("caught: {faults:?}");
    assert!(
        !faults.is_empty(),
        "the no-fifo-release board passed the closed loop"
    );
}

/// Waits up to 20 s for node 0's next heartbeat for which `wanted` holds.
fn wait_for_heartbeat(
    transport: &mut SocketTransport,
    wanted: impl Fn(&Heartbeat) -> bool,
) -> Option<Heartbeat> {
    let deadline = Instant::now() + Duration::from_secs(20);
    while let Some(received) = transport.receive_until(deadline).unwrap() {
        if received.frame.raw_id() == FrameId::Heartbeat(NodeId::FRONT).raw() {
            let beat = Heartbeat::parse(NodeId::FRONT, received.frame.bytes()).unwrap();
            if wanted(&beat) {
                return Some(beat);
            }
        }
    }
    None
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
    let board = EmulatedBoard::start(&BoardElf::named("node0-1M"), NodeId::FRONT, BUS, &[]);
    let mut transport = SocketTransport::open(BUS, None).unwrap();
    // 300 exchanges, one a millisecond: the 10 Hz heartbeat says run on the way.
    for step in 0..300 {
        exchange(&mut transport, step, 0.2);
        std::thread::sleep(Duration::from_millis(1));
    }
    // No more Motion frames: the watchdog trips, and the next heartbeat (10 Hz) says so.
    let failsafe = wait_for_heartbeat(&mut transport, |beat| beat.state == NodeState::Failsafe);
    let run = board.stop();
    assert!(failsafe.is_some(), "no failsafe heartbeat within 20 s");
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
    // Within a tick (1 ms) of the watchdog's 10 periods: the tick counts the periods.
    assert!(
        (WATCHDOG_NS - MS..=WATCHDOG_NS + MS).contains(&after),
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
    let board = EmulatedBoard::start(
        &BoardElf::named("node0-1M"),
        NodeId::FRONT,
        BUS,
        &["--mask-tim2-at-ms", &mask_at_ms.to_string()],
    );
    // The tick stops 300 ms into emulated time, the IWDG resets the MCU 20 ms later, it
    // boots and joins again: its heartbeats, every 100 ms, start again at counter 0.
    let mut transport = SocketTransport::open(BUS, None).unwrap();
    let counted = wait_for_heartbeat(&mut transport, |beat| beat.counter.value() > 0);
    let restarted = wait_for_heartbeat(&mut transport, |beat| beat.counter.value() == 0);
    assert!(
        counted.is_some() && restarted.is_some(),
        "no heartbeats from a restarted board"
    );
    // Rejoined: it answers Motion frames again, from init.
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
    let board = EmulatedBoard::start(&BoardElf::named("node0-1M"), NodeId::FRONT, BUS, &[]);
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
    // `--tf 2` goes to the node as its relief pressure: acknowledged with the value read
    // back, and `node get` reads the same.
    let pressure = set_text
        .lines()
        .find_map(|l| l.strip_suffix(" (read back, from tf = 2)"))
        .unwrap_or_else(|| panic!("no acknowledged relief pressure: {set_text}"));
    assert!(
        pressure.starts_with("node 0: relief pressure [Pa] = "),
        "{set_text}"
    );
    assert!(
        get_text.lines().any(|l| l == pressure),
        "`node get` does not read back {pressure:?}: {get_text}"
    );
}

#[test]
fn a_500_kbit_board_does_not_join_the_1_mbit_bus() {
    let _bus = lock();
    require(BUS);
    let work = tempfile::tempdir().unwrap();
    let capture = Capture::start(BUS, &work.path().join("candump.log"));
    let board = EmulatedBoard::spawn(&BoardElf::named("node0-500k"), BUS, &[]);
    // Time to boot and to try to join (the 1 Mbit/s boards send their first heartbeat
    // within 0.2 s).
    std::thread::sleep(Duration::from_millis(1000));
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
