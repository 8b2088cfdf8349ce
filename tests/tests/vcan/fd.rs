//! The CAN FD frame set over vcan: `run --fd` in lockstep against two `damper-node --fd`
//! processes on an interface that carries FD frames (MTU 72), bit-identical to the FD
//! loopback, every frame on the bus an FD frame, and nothing refused by the nodes.

use std::path::Path;
use std::process::Command;

use damper_host::coupling::bus::candump;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::{FrameId, NodeId};
use system_tests::{host, Capture, NodeProcess};

use super::{counter, lock, read, require};

/// The interface the FD test runs on (vcan1: vcan0 stays as the other tests expect it).
pub(super) const FD_BUS: &str = "vcan1";

fn ip(args: &[&str]) {
    let status = Command::new("ip").args(args).status().expect("ip");
    assert!(status.success(), "ip {}", args.join(" "));
}

/// Lets `interface` carry FD frames (a vcan's MTU can change only while it is down).
pub(super) fn carry_fd(interface: &str) {
    ip(&["link", "set", interface, "down"]);
    ip(&["link", "set", interface, "mtu", "72"]);
    ip(&["link", "set", interface, "up"]);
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
