//! pyxcp, a calibration tool's XCP master, against a running `damper-node` while
//! `damper-host run` closes the loop at 1 kHz in the VM's virtual time (one vCPU, host and
//! nodes under `SCHED_FIFO`, as the timing checks run), with nothing but the A2L that
//! `damper-host a2l` writes (`xcp_master.py` reads every address, id and event from it with
//! pya2l).
//!
//! The master: connect, GET_ID, upload every characteristic (compared with `damper-host node
//! get`); once the loop runs, DOWNLOAD a new relief pressure (the force cap in the host's trace
//! changes from the next exchange); then a DAQ list of force and valve opening on the
//! "exchange" event for 2 s: every DAQ sample in a `candump -L` of the bus equals the Force
//! frame of its exchange (the node sends it right after), none missing, every packet received
//! by pyxcp, and the loop has no late frame. The same over CAN FD with 64-byte packets.
//!
//! The host's Python and the project's `.venv` reach the VM read-only through virtio-9p
//! (tests/vm/run, tests/vm/init: `DAMPER_PYTHON`, `DAMPER_REPO`, `DAMPER_PYROOT`, run under
//! `chroot`); elsewhere `DAMPER_PYTHON` and `DAMPER_REPO` name them. Missing, the test fails.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use damper_host::coupling::bus::{candump, BusFrame};
use damper_protocol::fd::force::ForceFd;
use damper_protocol::frame::force::Force;
use damper_protocol::{FrameId, NodeId};
use serde_json::Value;
use system_tests::{bin, metrics, Capture, NodeProcess};

use super::fd::{carry_fd, FD_BUS};
use super::real_time::require_virtual_time;
use super::{counter, lock, require};

/// The relief pressure pyxcp downloads [Pa], half the front strut's 6.045e5 Pa at tf = 1:
/// the force cap goes from 1,226.4 N to 608.6 N.
const NEW_RELIEF_PA: f32 = 3.0e5;
/// The force cap at the new relief pressure: α (P12)_0 with α = 2.02878e-3 m² [N].
const NEW_CAP_N: f32 = 2.028_78e-3 * NEW_RELIEF_PA;
/// The cap before [N] (docs/design.md §3.1, front axle, tf = 1).
const OLD_CAP_N: f32 = 1226.4;
/// How far a trace force in relief may lie from the cap: its gas-column part [N].
const GAS_TOLERANCE_N: f32 = 40.0;
/// The DAQ list's measurements, in the A2L's names.
const DAQ: &str = "force,valve_opening";
/// How long the DAQ list runs [s].
const DAQ_SECONDS: f64 = 2.0;
/// The closed loop's length [s]: the master's download and its DAQ fall inside it.
const RUN_SECONDS: &str = "5";
/// The road: ISO 8608 class D, rough enough that the front valve opens in every half second
/// at either cap (measured over the loopback: 25 to 193 of each 500 exchanges).
const ROAD: &str = "[road]\nrandom_class = \"D\"\n";

/// One bus for the session: the interface and the frame set.
#[derive(Debug, Clone, Copy)]
struct Bus {
    interface: &'static str,
    fd: bool,
}

#[test]
fn pyxcp_calibrates_and_measures_a_running_node_with_only_the_a2l() {
    let _bus = lock();
    require("vcan0");
    require_virtual_time();
    session(Bus {
        interface: "vcan0",
        fd: false,
    });
}

#[test]
fn pyxcp_over_can_fd_with_64_byte_packets() {
    let _bus = lock();
    require(FD_BUS);
    require_virtual_time();
    carry_fd(FD_BUS);
    session(Bus {
        interface: FD_BUS,
        fd: true,
    });
}

/// The master script as a child process, spoken to line by line.
struct Master {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Master {
    fn start(a2l: &Path, bus: Bus) -> Self {
        let missing = |name: &str| {
            panic!(
                "no Python for pyxcp: {name} is not set (tests/vm/run sets it when the \
                 project's .venv exists: run scripts/python-env first)"
            )
        };
        let python = std::env::var("DAMPER_PYTHON").unwrap_or_else(|_| missing("DAMPER_PYTHON"));
        let repo = std::env::var("DAMPER_REPO").unwrap_or_else(|_| missing("DAMPER_REPO"));
        let script = format!("{repo}/tests/tests/vcan/xcp_master.py");
        let mut command = match std::env::var("DAMPER_PYROOT") {
            Ok(root) => {
                let mut c = Command::new("chroot");
                c.args([root.as_str(), python.as_str(), script.as_str()]);
                c
            }
            Err(_) => {
                let mut c = Command::new(&python);
                c.arg(&script);
                c
            }
        };
        let set = format!("relief_pressure={NEW_RELIEF_PA}");
        let seconds = DAQ_SECONDS.to_string();
        command
            .args([
                a2l.to_str().unwrap(),
                bus.interface,
                "--set",
                &set,
                "--daq",
                DAQ,
            ])
            .args(["--event", "exchange", "--daq-seconds", &seconds]);
        if bus.fd {
            command.arg("--fd");
        }
        // (In the chroot there is no /etc/passwd to find a home in, and the tree is read-only.)
        let mut child = command
            .env("HOME", std::env::temp_dir())
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {python} {script}: {e}"));
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Self {
            child,
            stdin,
            stdout,
        }
    }

    /// The next record, which must be of `phase`.
    fn next(&mut self, phase: &str) -> Value {
        let mut line = String::new();
        self.stdout.read_line(&mut line).unwrap();
        assert!(
            !line.is_empty(),
            "pyxcp's master ended before phase {phase} (its errors are above)"
        );
        let record: Value = serde_json::from_str(&line)
            .unwrap_or_else(|e| panic!("pyxcp's master printed {line:?}: {e}"));
        assert_eq!(record["phase"], phase, "{record}");
        record
    }

    fn go(&mut self) {
        writeln!(self.stdin, "go").unwrap();
        self.stdin.flush().unwrap();
    }

    /// Ends the master's standard input (it disconnects and exits) and waits for it.
    fn finish(self) {
        let Self {
            mut child, stdin, ..
        } = self;
        drop(stdin);
        let status = child.wait().unwrap();
        assert!(status.success(), "pyxcp's master exited with {status}");
    }
}

fn session(bus: Bus) {
    let work = tempfile::tempdir().unwrap();
    let a2l = work.path().join("node0.a2l");
    let mut a2l_args = vec!["a2l", "--node", "0", "--out", a2l.to_str().unwrap()];
    if bus.fd {
        a2l_args.push("--fd");
    }
    system_tests::host(&a2l_args);
    let a2l_text = std::fs::read_to_string(&a2l).unwrap();

    let mut node_args = vec!["--period-us", "1000", "--sched-fifo", "60", "--mlockall"];
    if bus.fd {
        node_args.push("--fd");
    }
    let front = NodeProcess::start_with(0, bus.interface, &node_args);
    let rear = NodeProcess::start_with(1, bus.interface, &node_args);
    let capture = Capture::start(bus.interface, &work.path().join("bus.log"));
    let mut master = Master::start(&a2l, bus);

    let uploaded = master.next("uploaded");
    println!(
        "XCP {}: connected (MAX_CTO {}, MAX_DTO {}), GET_ID {:?}, {} characteristics uploaded, \
         {:.1} s after the master started",
        bus.interface,
        uploaded["max_cto"],
        uploaded["max_dto"],
        uploaded["identifier"],
        uploaded["characteristics"].as_array().map_or(0, Vec::len),
        uploaded["seconds_since_start"].as_f64().unwrap_or(0.0)
    );
    check_connection(&uploaded, &a2l_text, bus);
    if !bus.fd {
        // `node get` speaks the classic parameter frames.
        let got = system_tests::host(&["node", "get", "--bus", bus.interface, "--node", "0"]);
        check_upload(&uploaded, &String::from_utf8_lossy(&got.stdout));
    }

    let out = work.path().join("out");
    let road = work.path().join("road.toml");
    std::fs::write(&road, ROAD).unwrap();
    let run = closed_loop(bus, &out, &road);
    // The loop runs (in virtual time) before the master downloads.
    std::thread::sleep(std::time::Duration::from_millis(1000));
    master.go();
    let downloaded = master.next("downloaded");
    assert_eq!(
        downloaded["read_back"].as_f64().map(|v| v as f32),
        Some(NEW_RELIEF_PA),
        "{downloaded}"
    );
    let measured = master.next("measured");
    let run_output = run.wait_with_output().unwrap();
    master.finish();
    let run_text = String::from_utf8_lossy(&run_output.stdout).into_owned();
    assert!(
        run_output.status.success(),
        "damper-host run failed: {run_text}{}",
        String::from_utf8_lossy(&run_output.stderr)
    );
    std::thread::sleep(std::time::Duration::from_millis(100));
    let nodes = format!("{}\n{}", front.stop(), rear.stop());
    let log = capture.stop();
    println!("{run_text}{nodes}");

    let frames = bus_frames(&log);
    check_no_late_frame(&out, &nodes);
    check_download(&frames, &out, &a2l_text);
    check_daq(&frames, &measured, bus);
}

/// `damper-host run` at 1 kHz in real time on `bus`, under `SCHED_FIFO`, as a child.
fn closed_loop(bus: Bus, out: &Path, config: &Path) -> Child {
    let mut args = vec![
        "run",
        "--bus",
        bus.interface,
        "--scenario",
        "random",
        "--damper",
        "sequential",
        "--duration",
        RUN_SECONDS,
        "--rate",
        "1000",
        "--sched-fifo",
        "50",
        "--mlockall",
        "--max-held-steps",
        "1000000",
        // vcan has no bit timing; `timing --xcp` bounds the bus.
        "--ignore-budget",
        "--out",
        out.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ];
    if bus.fd {
        args.push("--fd");
    }
    Command::new(bin("damper-host"))
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start damper-host run: {e}"))
}

/// CONNECT's packet sizes are the frame set's, GET_ID is the A2L's name.
fn check_connection(uploaded: &Value, a2l: &str, bus: Bus) {
    let packet = if bus.fd { 64 } else { 8 };
    assert_eq!(uploaded["max_cto"], packet, "{uploaded}");
    assert_eq!(uploaded["max_dto"], packet, "{uploaded}");
    let name = uploaded["a2l_name"].as_str().unwrap();
    assert!(a2l.contains(&format!("/begin PROJECT {name} ")));
    assert_eq!(uploaded["identifier"], name, "GET_ID");
}

/// Every characteristic pyxcp uploaded equals `node get`'s value of the parameter the A2L
/// names it for (its long identifier), and `node get` lists every characteristic.
fn check_upload(uploaded: &Value, node_get: &str) {
    let characteristics = uploaded["characteristics"].as_array().unwrap();
    assert!(!characteristics.is_empty());
    for c in characteristics {
        let long = c["long"].as_str().unwrap();
        let line = node_get
            .lines()
            .find(|l| l.starts_with(&format!("node 0: {long} = ")))
            .unwrap_or_else(|| panic!("node get has no {long}: {node_get}"));
        // node get shows the mode by name (the node's values: constant 0, sequential 1).
        let text = match line.rsplit(" = ").next().unwrap() {
            "constant" => "0",
            "sequential" => "1",
            number => number,
        };
        let uploaded = c["value"].as_f64().unwrap();
        let agree = match c["type"].as_str() {
            Some("ULONG") => text.parse::<f64>().ok() == Some(uploaded),
            _ => text.parse::<f32>().ok() == Some(uploaded as f32),
        };
        assert!(agree, "{}: uploaded {uploaded}, node get {text}", c["name"]);
    }
}

/// The run made every exchange on time: nothing late, stale, held or lost, and each node
/// answered every Motion.
fn check_no_late_frame(out: &Path, nodes: &str) {
    let run = &metrics(out)["runs"][0];
    let stats = &run["bus"];
    println!("XCP run: {stats}");
    let exchanges = stats["exchanges"].as_u64().unwrap();
    assert!(exchanges >= 4900, "{stats}");
    for key in [
        "late_held",
        "stale_discarded",
        "corrupt",
        "send_errors",
        "deadline_misses",
    ] {
        assert_eq!(stats[key].as_u64(), Some(0), "bus.{key}: {stats}");
    }
    for node in [0, 1] {
        assert_eq!(counter(nodes, node, "answered"), exchanges, "node {node}");
        assert_eq!(counter(nodes, node, "xcp_dropped"), 0, "node {node}");
    }
}

/// The frames of a candump log, in order.
fn bus_frames(log: &str) -> Vec<BusFrame> {
    log.lines()
        .filter_map(|line| candump::parse_line(line).map(|(_, _, frame)| frame))
        .collect()
}

fn is(frame: &BusFrame, id: FrameId) -> bool {
    frame.raw_id() == id.raw()
}

/// The number the A2L gives `key` in its XCP_ON_CAN block.
fn a2l_id(a2l: &str, key: &str) -> u16 {
    let value = a2l
        .lines()
        .find_map(|l| l.trim().strip_prefix(key))
        .unwrap_or_else(|| panic!("no {key} in the A2L"));
    u16::from_str_radix(value.trim().trim_start_matches("0x"), 16).unwrap()
}

/// The DOWNLOAD on the bus, and the force cap in the host's trace from the exchange after its
/// positive response on: the old cap before, the new one from the next exchange on.
fn check_download(frames: &[BusFrame], out: &Path, a2l: &str) {
    let (command, response) = (a2l_id(a2l, "CAN_ID_MASTER"), a2l_id(a2l, "CAN_ID_SLAVE"));
    let download = frames
        .iter()
        .position(|f| f.raw_id() == command && f.bytes().first() == Some(&0xF0))
        .expect("a DOWNLOAD command on the bus");
    let acknowledged = download
        + frames[download..]
            .iter()
            .position(|f| f.raw_id() == response && f.bytes().first() == Some(&0xFF))
            .expect("its positive response");
    let front = FrameId::Motion(NodeId::FRONT);
    // Exchange k of the run is row k of its trace (the k-th Motion to node 0).
    let next_exchange = frames[..acknowledged]
        .iter()
        .filter(|f| is(f, front))
        .count();
    let rows = front_trace(out);
    assert!(
        next_exchange > 0 && next_exchange < rows.len(),
        "{next_exchange}"
    );
    let (before, after) = rows.split_at(next_exchange);
    let near = |force: f32, cap: f32| (force.abs() - cap).abs() <= GAS_TOLERANCE_N;
    let before_at_old = before
        .iter()
        .filter(|(f, open)| *open && near(*f, OLD_CAP_N));
    assert!(
        before_at_old.count() > 0,
        "no exchange in relief at the old cap before the download"
    );
    let over = after
        .iter()
        .position(|(f, _)| f.abs() > NEW_CAP_N + GAS_TOLERANCE_N);
    assert_eq!(over, None, "a force above the new cap after the download");
    let in_relief = after.iter().filter(|(_, open)| *open).count();
    assert!(
        after
            .iter()
            .filter(|(_, open)| *open)
            .all(|(f, _)| near(*f, NEW_CAP_N)),
        "a force in relief off the new cap after the download"
    );
    assert!(in_relief > 0, "no exchange in relief after the download");
    println!(
        "XCP download: the DOWNLOAD acknowledged before exchange {next_exchange}; from it on \
         every force within {NEW_CAP_N:.1} N (+{GAS_TOLERANCE_N} N gas), {in_relief} exchanges \
         at that cap; before it the cap {OLD_CAP_N} N"
    );
}

/// The front strut's damper force and relief flag at every step of the run's trace.
fn front_trace(out: &Path) -> Vec<(f32, bool)> {
    let csv = std::fs::read_dir(out)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "csv"))
        .expect("the run's trace CSV");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no {name} in {}", csv.display()))
    };
    let (force, open) = (column("front_damper_force_n"), column("front_relief_open"));
    lines
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            (fields[force].parse().unwrap(), fields[open] == "1")
        })
        .collect()
}

/// Every DAQ sample on the bus (its ODTs' packets on the node's response id, after the Force
/// they follow) equals that Force frame: its force bit for bit through the frame's encoding,
/// its valve opening the frame's (FD) or its relief flag (classic, an ideal valve: open 1,
/// closed 0); every Force between the first sample's and the last's has one; pyxcp received
/// every packet the bus carried.
fn check_daq(frames: &[BusFrame], measured: &Value, bus: Bus) {
    let odts = measured["odts"].as_array().unwrap();
    let first_pid = measured["first_pid"].as_u64().unwrap() as u8;
    let (force_id, response_id) = (
        FrameId::Force(NodeId::FRONT),
        FrameId::XcpResponse(NodeId::FRONT),
    );
    // (index of the Force, its bytes, the sample's words by measurement name).
    let mut samples: Vec<(usize, Vec<u8>, Vec<f32>)> = Vec::new();
    let mut forces = 0usize;
    let mut last_force: Option<Vec<u8>> = None;
    let mut pending: Vec<f32> = Vec::new();
    let mut next_odt = 0usize;
    let mut packets = 0u64;
    for frame in frames {
        if is(frame, force_id) {
            assert!(next_odt == 0, "a Force inside a DAQ sample");
            forces += 1;
            last_force = Some(frame.bytes().to_vec());
        } else if is(frame, response_id) && frame.bytes().first().is_some_and(|p| *p < 0xFC) {
            packets += 1;
            let bytes = frame.bytes();
            assert_eq!(bytes[0], first_pid + next_odt as u8, "ODT order");
            let words = odts[next_odt].as_array().unwrap().len();
            for w in 0..words {
                let at = 1 + 4 * w;
                pending.push(f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()));
            }
            next_odt += 1;
            if next_odt == odts.len() {
                let force = last_force.clone().expect("a DAQ sample before any Force");
                samples.push((forces, force, std::mem::take(&mut pending)));
                next_odt = 0;
            }
        }
    }
    assert_eq!(
        measured["packets"].as_array().map(Vec::len),
        Some(packets as usize),
        "pyxcp received every DAQ packet the bus carried"
    );
    let expected = (DAQ_SECONDS * 1000.0 * 0.95) as usize;
    assert!(samples.len() >= expected, "{} DAQ samples", samples.len());
    // None missing: one sample after every Force from the first sampled one to the last.
    let (first, last) = (samples[0].0, samples[samples.len() - 1].0);
    assert_eq!(
        samples.len(),
        last - first + 1,
        "a Force without its DAQ sample"
    );
    for (k, (_, force, words)) in samples.iter().enumerate() {
        let (daq_force, daq_opening) = (words[0], words[1]);
        if bus.fd {
            let frame = ForceFd::parse(NodeId::FRONT, force).unwrap();
            assert_eq!(daq_force.to_bits(), frame.force_n.to_bits(), "sample {k}");
            assert_eq!(
                daq_opening.to_bits(),
                frame.valve_opening.to_bits(),
                "sample {k}"
            );
        } else {
            let frame = Force::parse(NodeId::FRONT, force).unwrap();
            let again = Force {
                force_n: daq_force,
                ..frame
            };
            assert_eq!(&again.emit(NodeId::FRONT).0[..], &force[..], "sample {k}");
            let open = if frame.relief_open { 1.0 } else { 0.0 };
            assert_eq!(daq_opening, open, "sample {k}: valve opening");
        }
    }
    println!(
        "XCP DAQ on {}: {} samples ({} packets, {} per exchange) on \"exchange\", each equal to \
         its Force frame, none missing",
        bus.interface,
        samples.len(),
        packets,
        odts.len()
    );
}
