//! The CAN FD frame set over vcan: `run --fd` in lockstep against two `damper-node --fd`
//! processes on an interface that carries FD frames (MTU 72), bit-identical to the FD
//! loopback, every frame on the bus an FD frame, and nothing refused by the nodes.

use std::path::Path;
use std::process::Command;

use damper_host::coupling::bus::candump;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::{FrameId, NodeId};
use system_tests::{host, Capture, FaultProxy, NodeProcess};

use super::{counter, lock, read, require, THROUGH_FAULTS};

/// The interface the FD test runs on (vcan1: vcan0 stays as the other tests expect it).
pub(super) const FD_BUS: &str = "vcan1";

/// The nodes' side of the fault proxy in the FD test through it.
const FD_NODE_SIDE: &str = "vcan2";

fn ip(args: &[&str]) {
    let status = Command::new("ip").args(args).status().expect("ip");
    assert!(status.success(), "ip {}", args.join(" "));
}

/// Sets the MTU of `interface` (a vcan's MTU can change only while it is down).
fn set_mtu(interface: &str, mtu: &str) {
    ip(&["link", "set", interface, "down"]);
    ip(&["link", "set", interface, "mtu", mtu]);
    ip(&["link", "set", interface, "up"]);
}

/// Lets `interface` carry FD frames (MTU 72).
pub(super) fn carry_fd(interface: &str) {
    set_mtu(interface, "72");
}

fn run_fd(bus: &str, out: &Path) -> String {
    let output = host(&[
        "run",
        "--fd",
        "--bus",
        bus,
        "--out",
        out.to_str().unwrap(),
        "--lockstep",
        "--scenario",
        "half-round",
        "--damper",
        "both",
    ]);
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The frames of a candump log line by line, as text (`100##1...`: id, FD marker, flags digit,
/// data), without the time and the interface.
fn frame_texts(log: &str) -> Vec<&str> {
    log.lines()
        .map(|line| line.rsplit(' ').next().unwrap_or_default())
        .collect()
}

/// The frames of `frames` on `id` (hex, as the log writes it).
fn on_id<'a>(frames: &[&'a str], id: &str) -> Vec<&'a str> {
    frames
        .iter()
        .copied()
        .filter(|f| f.split('#').next() == Some(id))
        .collect()
}

/// The host's traffic log holds, in its own `##` lines, exactly the frames can-utils' candump
/// saw on the bus over the same time, written the same way: on each id, the log's frames are
/// a run of candump's, in the same order. (Across ids the order may differ: a socket gets the
/// frames of different senders in the order they reached it.)
fn same_frames_as_candump(log: &str, candump: &str) {
    let (ours, theirs) = (frame_texts(log), frame_texts(candump));
    assert!(ours.len() > 1000, "{} frames in the host's log", ours.len());
    let mut ids: Vec<&str> = ours.iter().filter_map(|f| f.split('#').next()).collect();
    ids.sort_unstable();
    ids.dedup();
    for id in ids {
        let (mine, seen) = (on_id(&ours, id), on_id(&theirs, id));
        let first = seen.iter().position(|f| *f == mine[0]);
        let same = first.is_some_and(|at| seen.get(at..at + mine.len()) == Some(mine.as_slice()));
        if !same {
            let parted = first.map_or(0, |at| {
                mine.iter()
                    .zip(&seen[at..])
                    .position(|(a, b)| a != b)
                    .unwrap_or(mine.len())
            });
            panic!(
                "id {id}: the host's log has {} frames, candump {}; from candump's frame {first:?} \
                 on this id they part at the log's frame {parted}: {:?} against {:?}",
                mine.len(),
                seen.len(),
                mine.get(parted),
                first.and_then(|at| seen.get(at + parted)),
            );
        }
    }
}

#[test]
fn fd_lockstep_over_vcan_is_bit_identical_to_the_fd_loopback() {
    let _bus = lock();
    require(FD_BUS);
    carry_fd(FD_BUS);
    let work = tempfile::tempdir().unwrap();
    let (vcan, loopback) = (work.path().join("vcan"), work.path().join("loopback"));
    let capture = Capture::start(FD_BUS, &work.path().join("candump.log"));
    let front = NodeProcess::start_with(0, FD_BUS, &["--fd"]);
    let rear = NodeProcess::start_with(1, FD_BUS, &["--fd"]);
    let report = run_fd(FD_BUS, &vcan);
    let summary = format!("{}\n{}", front.stop(), rear.stop());
    let candump = capture.stop();
    println!("{report}{summary}");
    run_fd("loopback", &loopback);
    for damper in ["constant", "sequential"] {
        let file = format!("half-round-{damper}.csv");
        assert!(
            read(&vcan.join(&file)) == read(&loopback.join(&file)),
            "{file}: FD over vcan and the FD loopback differ"
        );
    }
    let log = String::from_utf8(read(&vcan.join("traffic.log"))).unwrap();
    same_frames_as_candump(&log, &candump);
    // The log: every frame FD, each node's Motions answered by Forces echoing their 8-bit
    // counters, none refused or corrupt at the nodes.
    let frames: Vec<_> = log
        .lines()
        .map(|line| {
            candump::parse_line(line)
                .unwrap_or_else(|| panic!("bad line {line}"))
                .2
        })
        .collect();
    assert!(
        frames.iter().all(|f| f.is_fd()),
        "a classic frame on the FD bus"
    );
    for node in [NodeId::FRONT, NodeId::REAR] {
        let of = |id: FrameId| frames.iter().filter(move |f| f.raw_id() == id.raw());
        let motions: Vec<u8> = of(FrameId::Motion(node))
            .map(|f| MotionFd::parse(node, f.bytes()).unwrap().counter)
            .collect();
        let forces: Vec<u8> = of(FrameId::Force(node))
            .map(|f| ForceFd::parse(node, f.bytes()).unwrap().counter)
            .collect();
        // Two runs of 5,000 exchanges (1 kHz, 5 s each).
        assert_eq!(motions.len(), 10_000, "node {}", node.value());
        assert_eq!(motions, forces, "node {}", node.value());
        let n = node.value();
        assert_eq!(counter(&summary, n, "answered"), 10_000);
        assert_eq!(counter(&summary, n, "wrong_format"), 0);
        assert_eq!(counter(&summary, n, "corrupt"), 0);
    }
}

#[test]
fn an_fd_node_refuses_classic_motions_and_a_classic_node_fd_ones() {
    let _bus = lock();
    require(FD_BUS);
    carry_fd(FD_BUS);
    let fd_node = NodeProcess::start_with(0, FD_BUS, &["--fd"]);
    let classic_node = NodeProcess::start(1, FD_BUS);
    // A classic Motion to node 0 (FD) and an FD frame to node 1 (classic), as cansend sends
    // them (`##` for FD).
    for frame in ["100#0000000000000000", "101##1000000000000000000000000"] {
        let status = Command::new("cansend")
            .args([FD_BUS, frame])
            .status()
            .expect("cansend");
        assert!(status.success(), "cansend {frame}");
    }
    std::thread::sleep(std::time::Duration::from_millis(200));
    let summary = format!("{}\n{}", fd_node.stop(), classic_node.stop());
    println!("{summary}");
    for n in [0, 1] {
        assert_eq!(counter(&summary, n, "wrong_format"), 1, "{summary}");
        assert_eq!(counter(&summary, n, "answered"), 0, "{summary}");
    }
}

/// `faultproxy` between two FD interfaces (host on vcan1, nodes on vcan2): the FD frames pass
/// as FD frames, and every fault it injects is accounted for by the nodes' and the host's
/// counters: each Motion it delivered answered or refused, each corruption caught (CRC-16,
/// FD lengths), toward the nodes exactly, toward the host within what came outside the run.
/// Named a soak so that it runs with the fault soak in the one-vCPU VM: its 5 ms lockstep
/// timeout holds there, in virtual time; with two vCPUs one vCPU's turn can hold the other's
/// timer interrupts longer (seen in CI: node wake-ups late by milliseconds, the run aborted
/// after 50 held steps in a row).
#[test]
fn soak_over_fd_through_the_fault_proxy_every_fault_is_accounted_for() {
    let _bus = lock();
    for interface in [FD_BUS, FD_NODE_SIDE] {
        require(interface);
        carry_fd(interface);
    }
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let front = NodeProcess::start_with(0, FD_NODE_SIDE, &["--fd"]);
    let rear = NodeProcess::start_with(1, FD_NODE_SIDE, &["--fd"]);
    let rate = "0.005";
    let mut faults = vec!["--seed", "11", "--burst", "0.0005", "--burst-length", "3"];
    for fault in [
        "--drop",
        "--duplicate",
        "--delay",
        "--reorder",
        "--bit-flip",
        "--wrong-length",
        "--foreign",
    ] {
        faults.extend([fault, rate]);
    }
    let proxy = FaultProxy::start(FD_BUS, FD_NODE_SIDE, &faults);
    let mut args = vec!["run", "--fd", "--bus", FD_BUS];
    args.extend(THROUGH_FAULTS);
    args.extend(["5", "--out", out.to_str().unwrap()]);
    let report = host(&args);
    let summary = proxy.stop();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let nodes = format!("{}\n{}", front.stop(), rear.stop());
    println!(
        "{}proxy: {summary}\n{nodes}",
        String::from_utf8_lossy(&report.stdout)
    );

    let faults = &summary["injected"];
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"));
    let stats = &system_tests::metrics(&out)["runs"][0]["bus"];
    assert_eq!(stats["frame_set"], "fd");
    assert_eq!(n(&stats["exchanges"]), 5000);
    for fault in [
        "dropped",
        "duplicated",
        "bit_flips",
        "wrong_length",
        "corrupted_to_host",
    ] {
        assert!(n(&faults[fault]) > 0, "no {fault} injected: {faults}");
    }
    let log = String::from_utf8(read(&out.join("traffic.log"))).unwrap();
    let frames: Vec<_> = log.lines().filter_map(candump::parse_line).collect();
    assert_eq!(frames.len(), log.lines().count(), "every log line parses");
    // Every frame FD but the proxy's foreign ones (classic, id 0x050; those toward the host).
    let classic: Vec<u16> = frames
        .iter()
        .filter(|(_, _, f)| !f.is_fd())
        .map(|(_, _, f)| f.raw_id())
        .collect();
    assert!(
        classic.iter().all(|id| *id == 0x050),
        "classic frames in the log: {classic:x?}"
    );
    assert!(classic.len() as u64 <= n(&faults["foreign"]));
    let sum = |name| counter(&nodes, 0, name) + counter(&nodes, 1, name);
    let handled = sum("answered") + sum("corrupt") + sum("repeated") + sum("wrong_sequence");
    assert_eq!(
        handled,
        n(&faults["delivered_to_nodes"]),
        "Motions delivered to the nodes"
    );
    assert_eq!(
        sum("corrupt"),
        n(&faults["corrupted_to_nodes"]),
        "corruptions caught by the nodes"
    );
    assert_eq!(sum("wrong_format"), 0);
    assert!(n(&stats["forces_used"]) <= sum("answered"));
    let (caught, injected) = (n(&stats["corrupt"]), n(&faults["corrupted_to_host"]));
    assert!(
        caught <= injected && injected - caught <= 2,
        "the host caught {caught} of {injected} corruptions"
    );
}

/// The FD frame set on an interface that carries classic frames only (MTU 16) is refused at
/// start, by the host and by a node, each in one line that says how to set the MTU: not left
/// to fail at the first frame.
#[test]
fn the_fd_set_on_a_classic_only_interface_is_refused_in_one_line() {
    let _bus = lock();
    require(FD_NODE_SIDE);
    set_mtu(FD_NODE_SIDE, "16");
    let work = tempfile::tempdir().unwrap();
    let host = Command::new(system_tests::bin("damper-host"))
        .args([
            "run",
            "--fd",
            "--bus",
            FD_NODE_SIDE,
            "--lockstep",
            "--duration",
            "0.1",
        ])
        .arg("--out")
        .arg(work.path())
        .output()
        .unwrap();
    let mut node = Command::new(system_tests::bin("damper-node"))
        .args(["--node", "0", "--fd", "--bus", FD_NODE_SIDE])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // It must stop by itself; one still running after 5 s is killed (and fails below).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while node.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = node.kill();
    let node = node.wait_with_output().unwrap();
    carry_fd(FD_NODE_SIDE);
    for (who, output) in [("damper-host", &host), ("damper-node", &node)] {
        let stderr = String::from_utf8_lossy(&output.stderr);
        println!("{who}: {stderr}");
        assert_eq!(output.status.code(), Some(1), "{who}: {stderr}");
        assert!(
            stderr.contains("classic CAN frames only (MTU 16)")
                && stderr.contains(&format!("ip link set {FD_NODE_SIDE} mtu 72")),
            "{who}: {stderr}"
        );
        let lines = stderr.lines().filter(|l| l.contains("error")).count();
        assert_eq!(lines, 1, "{who}: {stderr}");
    }
}
