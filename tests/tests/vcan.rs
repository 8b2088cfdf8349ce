//! System tests on a real SocketCAN interface: vcan0 (in a VM in CI), and QEMU's emulated
//! SJA1000 controllers can0/can1 with the `sja1000` feature. Built only with the `vcan`
//! feature; they fail, never skip, when the interface is missing.

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use damper_firmware::node::NodeConfig;
use damper_firmware::{DamperCore, MotionSample};
use damper_host::coupling::bus::candump;
use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::{BusFrame, Transport};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::motion::Motion;
use damper_protocol::{AliveCounter, FrameId, NodeId};
use system_tests::{host, interface_exists, metrics, FaultProxy, NodeProcess};

#[path = "vcan/board.rs"]
mod board;
#[path = "vcan/exchange_period.rs"]
mod exchange_period;
#[path = "vcan/fd.rs"]
mod fd;
#[path = "vcan/real_time.rs"]
mod real_time;
#[path = "vcan/realtime_options.rs"]
mod realtime_options;
#[path = "vcan/xcp.rs"]
mod xcp;

/// The tests share vcan0: one at a time.
static BUS: Mutex<()> = Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    BUS.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn require(interface: &str) {
    assert!(
        interface_exists(interface),
        "{interface} does not exist: these tests need SocketCAN (see tests/vm/run)"
    );
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn bus_stats(dir: &Path, run: usize) -> serde_json::Value {
    metrics(dir)["runs"][run]["bus"].clone()
}

fn closed_loop(bus: &str, node_bus: &str, dir: &Path, extra: &[&str]) -> String {
    let front = NodeProcess::start(0, node_bus);
    let rear = NodeProcess::start(1, node_bus);
    let dir_arg = dir.to_str().unwrap();
    let mut args = vec!["run", "--bus", bus, "--out", dir_arg];
    args.extend_from_slice(extra);
    let output = host(&args);
    let summary = format!("{}\n{}", front.stop(), rear.stop());
    format!("{}{summary}", String::from_utf8_lossy(&output.stdout))
}

#[test]
fn vcan0_exists() {
    require("vcan0");
}

#[test]
fn lockstep_over_vcan_is_bit_identical_to_loopback_and_close_to_simulate() {
    let _bus = lock();
    require("vcan0");
    let work = tempfile::tempdir().unwrap();
    let (vcan, loopback, direct) = (
        work.path().join("vcan"),
        work.path().join("loopback"),
        work.path().join("direct"),
    );
    let args = ["--lockstep", "--scenario", "half-round", "--damper", "both"];
    let report = closed_loop("vcan0", "vcan0", &vcan, &args);
    println!("{report}");
    host(&[
        "run",
        "--bus",
        "loopback",
        "--out",
        loopback.to_str().unwrap(),
        "--lockstep",
        "--scenario",
        "half-round",
        "--damper",
        "both",
    ]);
    host(&[
        "simulate",
        "--scenario",
        "half-round",
        "--out",
        direct.to_str().unwrap(),
    ]);
    for damper in ["constant", "sequential"] {
        let file = format!("half-round-{damper}.csv");
        assert!(
            read(&vcan.join(&file)) == read(&loopback.join(&file)),
            "{file}: vcan and loopback differ"
        );
    }
    let (bus, sim) = (metrics(&vcan), metrics(&direct));
    for run in 0..2 {
        for key in ["peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2"] {
            let a = sim["runs"][run]["metrics"][key].as_f64().unwrap();
            let b = bus["runs"][run]["metrics"][key].as_f64().unwrap();
            assert!(
                ((b - a) / a).abs() < 0.01,
                "run {run} {key}: simulate {a}, vcan {b}"
            );
        }
    }
}

/// 30,000 exchanges: 120,000 frames, nearly fifteen times the 8,192 that the receiver thread
/// buffers, and 2,000 rounds of the E2E counter.
#[test]
fn lockstep_30k_exchanges_answered_exactly_once_in_order() {
    let _bus = lock();
    require("vcan0");
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("long");
    let report = closed_loop(
        "vcan0",
        "vcan0",
        &dir,
        &[
            "--lockstep",
            "--scenario",
            "ramp",
            "--damper",
            "sequential",
            "--duration",
            "30",
        ],
    );
    println!("{report}");
    let stats = bus_stats(&dir, 0);
    assert_eq!(stats["exchanges"], 30_000);
    assert_eq!(stats["motions_sent"], 60_000);
    assert_eq!(stats["forces_used"], 60_000);
    assert_eq!(stats["late_held"], 0);
    assert_eq!(stats["stale_discarded"], 0);
    assert_eq!(stats["corrupt"], 0);
    assert_eq!(stats["send_errors"], 0);
    assert_eq!(stats["node_steps"], serde_json::json!([30_000, 30_000]));
    // The node processes' own counts.
    for node in [0, 1] {
        assert_eq!(counter(&report, node, "answered"), 30_000, "node {node}");
    }
    // The traffic as the bus saw it: 30,000 Motions per node, every one answered by one
    // Force with its counter, before the next Motion of that node, counters in order.
    let log = std::fs::read_to_string(dir.join("traffic.log")).unwrap();
    for node in [NodeId::FRONT, NodeId::REAR] {
        let (mut next, mut awaiting, mut answered, mut motions) = (0u8, None::<u8>, 0u32, 0u32);
        for line in log.lines() {
            let (_, _, frame) = candump::parse_line(line).expect("candump line");
            match FrameId::from_raw(frame.raw_id()) {
                Some(FrameId::Motion(n)) if n == node => {
                    assert_eq!(
                        awaiting,
                        None,
                        "node {}: Motion before the last was answered",
                        node.value()
                    );
                    let motion = Motion::parse(n, frame.bytes()).unwrap();
                    motions += 1;
                    assert_eq!(motion.counter.value(), next);
                    next = (next + 1) % 15;
                    awaiting = Some(motion.counter.value());
                }
                Some(FrameId::Force(n)) if n == node => {
                    let force = Force::parse(n, frame.bytes()).unwrap();
                    assert_eq!(Some(force.counter.value()), awaiting.take());
                    answered += 1;
                }
                _ => {}
            }
        }
        assert_eq!(motions, 30_000, "node {}", node.value());
        assert_eq!(answered, 30_000, "node {}", node.value());
    }
}

fn exchange(transport: &mut SocketTransport, step: u64, dz: f32) -> Force {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, 0.0).emit(NodeId::FRONT);
    transport
        .send(&BusFrame::new_standard(FrameId::Motion(NodeId::FRONT).raw(), &bytes).unwrap())
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(2);
    while let Some(received) = transport.receive_until(deadline).unwrap() {
        if received.frame.raw_id() == FrameId::Force(NodeId::FRONT).raw() {
            let force = Force::parse(NodeId::FRONT, received.frame.bytes()).unwrap();
            if force.counter == AliveCounter::for_step(step) {
                return force;
            }
        }
    }
    panic!("no Force for step {step}");
}

#[test]
fn live_tuning_changes_the_force_cap_from_the_next_step() {
    let _bus = lock();
    require("vcan0");
    let node = NodeProcess::start(0, "vcan0");
    let mut transport = SocketTransport::open("vcan0", None).unwrap();
    let mut client = ParamClient::new(Duration::from_secs(2));
    client.resync(&mut transport, NodeId::FRONT).unwrap();
    let cap = |f: &Force| f.force_n - f.gas_force_n;
    let mut forces = Vec::new();
    for step in 0..20 {
        forces.push(exchange(&mut transport, step, 1.0));
    }
    // Another client (a separate process) retunes the running node.
    let output = host(&["node", "set", "--bus", "vcan0", "--node", "0", "--tf", "2"]);
    println!("{}", String::from_utf8_lossy(&output.stdout));
    for step in 20..40 {
        forces.push(exchange(&mut transport, step, 1.0));
    }
    node.stop();
    let before = cap(&forces[19]);
    let after = cap(&forces[20]);
    assert!((before - 1226.4).abs() < 0.5, "cap at tf = 1: {before} N");
    assert!(
        (after / before - 2.0).abs() < 1e-3,
        "cap from the next step: {after} N"
    );
    assert!(forces[20..].iter().all(|f| (cap(f) - after).abs() < 0.05));
}

#[test]
fn cansend_motion_gets_the_right_force_back_through_candump() {
    let _bus = lock();
    require("vcan0");
    let node = NodeProcess::start(0, "vcan0");
    // Node 0, counter 3, dZ = 0.5 m/s, Z = -0.01 m (the protocol crate's literal frame).
    let motion_hex = "7F0350C300F0D8FF";
    let dump = Command::new("candump")
        .args(["-L", "-n", "1", "-T", "3000", "vcan0,180:7FF"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("candump (can-utils) is installed");
    std::thread::sleep(Duration::from_millis(300));
    let sent = Command::new("cansend")
        .args(["vcan0", &format!("100#{motion_hex}")])
        .status()
        .unwrap();
    assert!(sent.success());
    let output = dump.wait_with_output().unwrap();
    node.stop();
    let text = String::from_utf8_lossy(&output.stdout);
    let (_, _, frame) = candump::parse_line(text.lines().next().unwrap_or_default())
        .unwrap_or_else(|| panic!("no Force frame in candump output: {text:?}"));
    // What the node must answer: the same firmware core, in-process.
    let motion = Motion::parse(
        NodeId::FRONT,
        &u64::from_str_radix(motion_hex, 16).unwrap().to_be_bytes(),
    )
    .unwrap();
    let config = NodeConfig::paper(NodeId::FRONT);
    let mut core = DamperCore::new(&config.strut, config.step_s()).unwrap();
    let (output, _) = core.step(Some(MotionSample {
        relative_velocity_m_s: motion.relative_velocity_m_s,
        relative_displacement_m: Some(motion.relative_displacement_m),
    }));
    let expected = Force {
        counter: motion.counter,
        force_n: output.force_n,
        slope_n_s_per_m: output.slope_n_s_per_m,
        gas_force_n: output.gas_force_n,
        relief_open: output.status.relief_open,
        failsafe: false,
        fault: false,
        saturated: false,
    }
    .emit(NodeId::FRONT)
    .0;
    assert_eq!(frame.raw_id(), 0x180);
    assert_eq!(frame.bytes(), expected, "Force frame from the node: {text}");
}

#[cfg(feature = "sja1000")]
#[test]
fn closed_loop_through_emulated_sja1000_controllers_matches_loopback() {
    let _bus = lock();
    require("can0");
    require("can1");
    let work = tempfile::tempdir().unwrap();
    let (can, loopback) = (work.path().join("can"), work.path().join("loopback"));
    let args = [
        "--lockstep",
        "--scenario",
        "sine-bump",
        "--damper",
        "sequential",
        "--duration",
        "2",
    ];
    let report = closed_loop("can0", "can1", &can, &args);
    println!("{report}");
    host(&[
        "run",
        "--bus",
        "loopback",
        "--out",
        loopback.to_str().unwrap(),
        "--lockstep",
        "--scenario",
        "sine-bump",
        "--damper",
        "sequential",
        "--duration",
        "2",
    ]);
    let file = "sine-bump-sequential.csv";
    assert!(
        read(&can.join(file)) == read(&loopback.join(file)),
        "{file}: SJA1000 and loopback differ"
    );
    assert_eq!(
        bus_stats(&can, 0)["node_steps"],
        serde_json::json!([2000, 2000])
    );
}

fn counter(summary: &str, node: u8, name: &str) -> u64 {
    let line = summary
        .lines()
        .find(|l| l.starts_with(&format!("damper-node {node}:")))
        .unwrap_or_else(|| panic!("no summary of node {node} in {summary:?}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words
        .iter()
        .position(|w| *w == name)
        .unwrap_or_else(|| panic!("no {name} in {line}"));
    words[at + 1].parse().unwrap()
}

/// Exchanges of the VM soak: 50,000 in CI; `DAMPER_SOAK_EXCHANGES=1000000` for the long one.
fn soak_exchanges() -> u64 {
    std::env::var("DAMPER_SOAK_EXCHANGES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50_000)
}

/// One node's exchanges in the host's candump log, in the order its receiver saw the frames.
#[derive(Debug, Default)]
struct LoggedExchanges {
    motions: u64,
    /// Well-formed Forces with the counter of the node's last Motion, the first such.
    answered_in_order: u64,
    /// Well-formed Forces that were not (another counter, or a second copy).
    out_of_order: u64,
    /// Well-formed Forces logged after the node's last Motion (its answer included).
    after_last_motion: u64,
}

impl LoggedExchanges {
    fn forces(&self) -> u64 {
        self.answered_in_order + self.out_of_order
    }
}

fn logged_exchanges(log: &str, node: NodeId) -> LoggedExchanges {
    let mut seen = LoggedExchanges::default();
    let mut awaiting = None::<u8>;
    for line in log.lines() {
        let (_, _, frame) = candump::parse_line(line).expect("candump line");
        match FrameId::from_raw(frame.raw_id()) {
            Some(FrameId::Motion(n)) if n == node => {
                let motion = Motion::parse(n, frame.bytes()).expect("the host's own Motion");
                seen.motions += 1;
                seen.after_last_motion = 0;
                awaiting = Some(motion.counter.value());
            }
            Some(FrameId::Force(n)) if n == node => {
                let Ok(force) = Force::parse(n, frame.bytes()) else {
                    continue;
                };
                seen.after_last_motion += 1;
                if awaiting == Some(force.counter.value()) {
                    awaiting = None;
                    seen.answered_in_order += 1;
                } else {
                    seen.out_of_order += 1;
                }
            }
            _ => {}
        }
    }
    seen
}

/// The options of a `run` through injected faults, up to its duration: lockstep, a node may
/// be silent 5 ms before its force is held, for at most 50 steps in a row; the ramp, the
/// sequential damper.
const THROUGH_FAULTS: [&str; 10] = [
    "--lockstep",
    "--timeout-ms",
    "5",
    "--max-held-steps",
    "50",
    "--scenario",
    "ramp",
    "--damper",
    "sequential",
    "--duration",
];

#[test]
fn soak_through_the_fault_proxy_reconciles_host_log_proxy_and_nodes() {
    let _bus = lock();
    require("vcan0");
    require("vcan1");
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("soak");
    let front = NodeProcess::start(0, "vcan1");
    let rear = NodeProcess::start(1, "vcan1");
    let proxy = FaultProxy::start(
        "vcan0",
        "vcan1",
        &[
            "--seed",
            "7",
            "--drop",
            "0.001",
            "--duplicate",
            "0.001",
            "--delay",
            "0.0005",
            "--reorder",
            "0.0005",
            "--bit-flip",
            "0.001",
            "--wrong-length",
            "0.0005",
            "--foreign",
            "0.001",
            "--burst",
            "0.0001",
            "--burst-length",
            "3",
        ],
    );
    let started = std::time::Instant::now();
    let duration = (soak_exchanges() as f64 / 1000.0).to_string();
    let mut run = std::process::Command::new(system_tests::bin("damper-host"))
        .args(["run", "--bus", "vcan0"])
        .args(THROUGH_FAULTS)
        .args([&duration, "--out", dir.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Resident memory of the host process while it runs, sampled every 200 ms.
    let mut rss: Vec<(f64, u64)> = Vec::new();
    while run.try_wait().unwrap().is_none() {
        if let Some(pages) = std::fs::read_to_string(format!("/proc/{}/statm", run.id()))
            .ok()
            .and_then(|s| s.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        {
            rss.push((started.elapsed().as_secs_f64(), pages));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let output = run.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "the soak run failed: {}",
        String::from_utf8_lossy(&output.stdout)
    );
    let host_wall_s = started.elapsed().as_secs_f64();
    println!("{}", String::from_utf8_lossy(&output.stdout));
    let proxy_summary = proxy.stop();
    std::thread::sleep(Duration::from_millis(200));
    let nodes = format!("{}\n{}", front.stop(), rear.stop());
    println!("proxy: {proxy_summary}\n{nodes}");

    let stats = bus_stats(&dir, 0);
    let faults = &proxy_summary["injected"];
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    let exchanges = n(&stats["exchanges"]);
    assert_eq!(exchanges, soak_exchanges());
    let sum = |name| counter(&nodes, 0, name) + counter(&nodes, 1, name);
    // The host's counts against its candump log (its receiver saw every frame on vcan0, its
    // own through the kernel's loopback): one Motion per node per exchange, all sent; every
    // well-formed Force that reached the loop was used or discarded as stale, so the two add
    // up to the Forces logged, less at most those logged after the last Motion (the loop
    // stops reading when the last exchange is complete); every Force used is in the log after
    // its Motion and before the node's next; a stale one is a copy or another counter, or a
    // late Force that still came before the next Motion.
    let log = std::fs::read_to_string(dir.join("traffic.log")).unwrap();
    let logged = [NodeId::FRONT, NodeId::REAR].map(|node| logged_exchanges(&log, node));
    println!("host log: {logged:?}");
    assert_eq!(n(&stats["send_errors"]), 0);
    assert_eq!(
        [logged[0].motions, logged[1].motions],
        [exchanges, exchanges]
    );
    assert_eq!(n(&stats["motions_sent"]), 2 * exchanges);
    let total = |f: fn(&LoggedExchanges) -> u64| f(&logged[0]) + f(&logged[1]);
    let (used, stale) = (n(&stats["forces_used"]), n(&stats["stale_discarded"]));
    let (forces, tail) = (
        total(LoggedExchanges::forces),
        total(|l| l.after_last_motion),
    );
    assert!(
        used + stale <= forces && forces - (used + stale) <= tail,
        "{used} Forces used and {stale} stale of {forces} logged ({tail} after the last Motion)"
    );
    let in_order = total(|l| l.answered_in_order);
    assert!(
        used <= in_order,
        "{used} used, {in_order} in order in the log"
    );
    assert!(
        stale + tail >= total(|l| l.out_of_order),
        "{stale} stale, {} out of order in the log",
        total(|l| l.out_of_order)
    );
    // Against the node processes and the proxy: every Force used is one a node answered, and
    // every Force logged is an answer or a copy the proxy made.
    assert!(
        used <= sum("answered"),
        "{used} used, {} answered",
        sum("answered")
    );
    assert!(
        forces <= sum("answered") + n(&faults["duplicated"]),
        "{forces} Forces logged, {} answered, {} duplicated",
        sum("answered"),
        n(&faults["duplicated"])
    );
    assert!(
        n(&faults["dropped"]) > 0 && n(&faults["bit_flips"]) > 0,
        "faults were injected"
    );
    // Nodes: every Motion the proxy delivered was answered or dropped as corrupt, repeated or
    // out of sequence, and every corruption was caught.
    let handled = sum("answered") + sum("corrupt") + sum("repeated") + sum("wrong_sequence");
    assert_eq!(handled, n(&faults["delivered_to_nodes"]));
    assert_eq!(sum("corrupt"), n(&faults["corrupted_to_nodes"]));
    // Host: what the proxy delivered during the run was used, stale, corrupt or a heartbeat.
    // Outside the run's exchanges (process start, node set-up, read-back) the host does not
    // count frames: at most the nodes' heartbeats of that time (10 Hz each) and the last
    // exchange's delayed frames.
    let counted = n(&stats["forces_used"])
        + n(&stats["stale_discarded"])
        + n(&stats["corrupt"])
        + n(&stats["heartbeats"]);
    let delivered = n(&faults["delivered_to_host"]);
    let outside_s = host_wall_s - stats["wall_time_s"].as_f64().unwrap() + 0.3;
    let allowance = (2.0 * 10.0 * outside_s).ceil() as u64 + 4;
    assert!(
        counted <= delivered && delivered - counted <= allowance,
        "host counted {counted} of {delivered} (allowance {allowance} outside the run)"
    );
    let (corrupt, injected) = (n(&stats["corrupt"]), n(&faults["corrupted_to_host"]));
    assert!(
        corrupt <= injected && injected - corrupt <= allowance / 50 + 2,
        "host caught {corrupt} of {injected} corruptions"
    );
    // Memory stays flat: every sample from the warm-up on until 2 s before the process ended
    // (then it writes its outputs and draws the plot) within 5 % of the first of them. The
    // warm-up is a tenth of the run, and at least the time the trace takes to fill the rows it
    // keeps in memory once (with a half for margin): until then it touches new pages.
    let run_wall = stats["wall_time_s"].as_f64().unwrap();
    let warm_fraction = (1.5 * damper_host::output::trace::MAX_TRACE_ROWS as f64
        / soak_exchanges() as f64)
        .max(0.1);
    assert!(
        warm_fraction <= 0.5,
        "a soak of {} exchanges is too short for the memory check (at least {})",
        soak_exchanges(),
        3 * damper_host::output::trace::MAX_TRACE_ROWS
    );
    let warm_at = host_wall_s - run_wall + warm_fraction * run_wall;
    let steady: Vec<u64> = rss
        .iter()
        .filter(|(t, _)| *t >= warm_at && *t <= host_wall_s - 2.0)
        .map(|(_, p)| *p)
        .collect();
    let warm = *steady.first().expect("RSS samples during the run");
    let peak = *steady.iter().max().unwrap();
    println!(
        "host RSS: {warm} pages after warm-up, at most {peak} during the run ({} samples)",
        steady.len()
    );
    assert!(
        peak as f64 <= warm as f64 * 1.05,
        "host RSS grew from {warm} to {peak} pages"
    );
}

#[test]
fn bus_going_down_and_up_degrades_the_run_but_it_completes() {
    let _bus = lock();
    require("vcan0");
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("down");
    // The nodes start in 0.6 s, the host's set-up takes milliseconds; the 20 s run lasts
    // 3.5 s in the VM's virtual time (lockstep at about 5,800 exchanges/s) and longer under
    // wall-clock emulation: the flap falls inside it either way.
    let flap = std::thread::spawn(|| {
        std::thread::sleep(Duration::from_millis(2000));
        let down = Command::new("ip")
            .args(["link", "set", "vcan0", "down"])
            .status()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let up = Command::new("ip")
            .args(["link", "set", "vcan0", "up"])
            .status()
            .unwrap();
        assert!(down.success() && up.success());
    });
    let report = closed_loop(
        "vcan0",
        "vcan0",
        &dir,
        &[
            "--lockstep",
            "--timeout-ms",
            "5",
            "--max-held-steps",
            "100000",
            "--scenario",
            "ramp",
            "--damper",
            "sequential",
            "--duration",
            "20",
        ],
    );
    flap.join().unwrap();
    println!("{report}");
    let stats = bus_stats(&dir, 0);
    assert_eq!(stats["exchanges"], 20_000);
    assert_eq!(stats["degraded"], true);
    assert!(stats["late_held"].as_u64().unwrap() > 0);
    assert!(stats["stopped_early"].is_null());
}
