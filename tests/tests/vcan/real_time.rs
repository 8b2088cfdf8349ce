//! Timing checks of the real-time closed loop, in the VM's virtual time.
//!
//! `VM_CPUS=1 tests/vm/run real_time::` boots the VM with one vCPU under QEMU's instruction
//! counting (`-icount shift=0,sleep=off`): guest time advances by 1 ns per executed
//! instruction and jumps over idle time, so what is measured here is the time the software's
//! instructions take on one core of a "1 GHz in-order CPU", not a real PC's, and it does not
//! move with the host machine's load. The checks fail if the guest
//! clock is wall-clock TCG (`DAMPER_VM_CLOCK` must say `icount`): there the figures are the
//! emulator's, not the software's.
//!
//! Every check reconciles against counts that are independent of the host's own counters: the
//! nodes' `answered` counters (separate processes), their step counts read back over the bus,
//! their heartbeats' watchdog-trip counters, and the candump log of the traffic.

use std::path::{Path, PathBuf};

use damper_host::coupling::bus::budget::BusFormat;
use damper_host::coupling::bus::response_time::{ExchangeSpec, ExchangeVerdict};
use damper_host::coupling::bus::{candump, BusFrame};
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::motion::Motion;
use damper_protocol::{FrameId, NodeId};
use serde_json::Value;
use system_tests::{host, metrics, NodeProcess};

use super::fd::{carry_fd, FD_BUS};
use super::{counter, lock, require};

/// Share of the period after which a Force frame counts as late (the host's rule).
const LATE_FRACTION: f64 = damper_host::coupling::bus::bus_link::LATE_AFTER_PERIOD_FRACTION;

/// Length of each on-time run in virtual time: 5,000 exchanges at 1 kHz, 10,000 at 2 kHz,
/// 20,000 at 4 kHz.
const SECONDS: u32 = 5;

/// Peak metrics compared with the lockstep run of the same scenario.
const PEAKS: [&str; 3] = ["peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2"];

pub(super) fn require_virtual_time() {
    let clock = std::env::var("DAMPER_VM_CLOCK").unwrap_or_default();
    assert_eq!(
        clock, "icount",
        "timing checks need the VM's instruction-counting clock (tests/vm/run, VM_CLOCK=icount); \
         under wall-clock emulation their figures are the emulator's"
    );
    // Under instruction counting QEMU runs the vCPUs one at a time on one host thread, and a
    // busy vCPU holds the others' timer interrupts until its turn ends: a second vCPU adds no
    // capacity in guest time, only delays (a CSV writer on it made the loop wake up to 160 us
    // late; with one vCPU, 15 us at most). One vCPU is one core, modelled faithfully.
    let cpus = std::thread::available_parallelism().map_or(0, std::num::NonZeroUsize::get);
    assert_eq!(
        cpus, 1,
        "timing checks need a VM with one vCPU (VM_CPUS=1 tests/vm/run real_time::)"
    );
    // The host and the nodes turn transparent huge pages off for themselves; this harness
    // (glibc, with a heap per thread) does so too, for itself and what it starts: on the one
    // vCPU a collapse of its pages stalled the loop for 1.5-2.0 ms (1 and 2 kHz: 5 and 21 late
    // frames, `thp_collapse_alloc +1`).
    damper_realtime::disable_transparent_huge_pages()
        .expect("transparent huge pages off for the test harness");
}

/// One closed-loop run with fresh node processes, and what it left behind.
struct LoopRun {
    dir: PathBuf,
    /// `runs[0]` of metrics.json.
    run: Value,
    /// The nodes' summary lines.
    nodes: String,
    period_us: u32,
    /// The bus it ran on (the lockstep reference: the loopback, marked with its frame set).
    bus: Bus,
}

impl LoopRun {
    /// `bus` of the run's metrics.
    fn bus_stats(&self) -> &Value {
        &self.run["bus"]
    }

    fn count(&self, key: &str) -> u64 {
        self.bus_stats()[key]
            .as_u64()
            .unwrap_or_else(|| panic!("bus.{key} in {}", self.dir.display()))
    }

    fn peak(&self, key: &str) -> f64 {
        self.run["metrics"][key].as_f64().unwrap()
    }
}

/// Where a closed loop runs: the host's interface, the nodes' interface, and the frame set.
#[derive(Debug, Clone, Copy)]
struct Bus {
    host: &'static str,
    nodes: &'static str,
    /// The CAN FD frame set (`run --fd`, `damper-node --fd`) on an interface with MTU 72.
    fd: bool,
}

/// vcan0, classic frames.
const VCAN: Bus = Bus {
    host: "vcan0",
    nodes: "vcan0",
    fd: false,
};

/// vcan1 carrying FD frames (set up by [`carry_fd`]), the FD frame set.
const VCAN_FD: Bus = Bus {
    host: FD_BUS,
    nodes: FD_BUS,
    fd: true,
};

impl Bus {
    /// The interfaces exist, and an FD bus carries FD frames.
    fn prepare(self) {
        require(self.host);
        require(self.nodes);
        if self.fd {
            carry_fd(self.host);
        }
    }
}

/// One closed-loop run: where, at what rate, for how long, and how the processes are scheduled.
#[derive(Debug, Clone, Copy)]
struct LoopSpec {
    bus: Bus,
    /// The nodes' step rate (and the host's exchange rate in real time).
    rate_hz: u32,
    /// Real time (`--rate`) or lockstep (config period 1 / `rate_hz`).
    real_time: bool,
    seconds: f64,
    /// The host's loop and the nodes under `SCHED_FIFO` with their memory locked: the nodes
    /// at 60, above the host's 50, so that a node's answer preempts the host's loop; both
    /// above the logger thread, the test harness and the kernel's ordinary threads.
    fifo: bool,
}

impl LoopSpec {
    /// Real time at `rate_hz` on vcan0, classic frames, ordinary scheduling.
    fn real_time(rate_hz: u32, seconds: f64) -> Self {
        Self {
            bus: VCAN,
            rate_hz,
            real_time: true,
            seconds,
            fifo: false,
        }
    }

    /// Lockstep with the nodes stepping at `rate_hz` on vcan0.
    fn lockstep(rate_hz: u32, seconds: f64) -> Self {
        Self {
            real_time: false,
            ..Self::real_time(rate_hz, seconds)
        }
    }

    /// The same run on `bus`.
    fn on(self, bus: Bus) -> Self {
        Self { bus, ..self }
    }

    /// The same run under `SCHED_FIFO`.
    fn under_fifo(self) -> Self {
        Self { fifo: true, ..self }
    }
}

/// Runs the half-car over `SCENARIO` with the sequential damper as `spec` says, with fresh
/// node processes.
fn closed_loop(work: &Path, name: &str, spec: LoopSpec) -> LoopRun {
    let LoopSpec { bus, rate_hz, .. } = spec;
    let period_us = 1_000_000 / rate_hz;
    let dir = work.join(name);
    let config = period_config(&dir, period_us);
    let period_arg = period_us.to_string();
    let mut node_args = vec!["--period-us", period_arg.as_str()];
    if bus.fd {
        node_args.push("--fd");
    }
    if spec.fifo {
        node_args.extend(["--sched-fifo", "60", "--mlockall"]);
    }
    let front = NodeProcess::start_with(0, bus.nodes, &node_args);
    let rear = NodeProcess::start_with(1, bus.nodes, &node_args);
    let (rate_arg, duration) = (rate_hz.to_string(), spec.seconds.to_string());
    let out = dir.join("out");
    let mut args = run_args(bus.host, bus.fd, &duration, &out);
    if spec.fifo {
        args.extend(["--sched-fifo", "50", "--mlockall"]);
    }
    if spec.real_time {
        // Hold late forces for the whole run: the run completes and its counts say how it went.
        args.extend(["--rate", &rate_arg, "--max-held-steps", "1000000"]);
        args.push("--ignore-budget"); // vcan has no bit timing; the bound is checked below
    } else {
        args.extend(["--lockstep", "--config", config.to_str().unwrap()]);
    }
    let before = memory_events();
    let output = host(&args);
    let after = memory_events();
    println!(
        "MEMORY {name}: {}",
        MEMORY_EVENTS
            .iter()
            .zip(before.iter().zip(&after))
            .map(|(key, (a, b))| format!("{key} +{}", b.saturating_sub(*a)))
            .collect::<Vec<_>>()
            .join(" ")
    );
    // The nodes' watchdog trips once after the host's last Motion: let it, so that their
    // summaries are complete, then stop them.
    std::thread::sleep(std::time::Duration::from_millis(100));
    let nodes = format!("{}\n{}", front.stop(), rear.stop());
    println!("{}{nodes}", String::from_utf8_lossy(&output.stdout));
    let run = metrics(&out)["runs"][0].clone();
    LoopRun {
        dir: out,
        run,
        nodes,
        period_us,
        bus,
    }
}

/// The arguments of `damper-host run` common to every run here: the half-round with the
/// sequential damper on `bus` (the host's interface, or `loopback`) for `duration` seconds,
/// outputs in `out`, with `--fd` when `fd`.
fn run_args<'a>(bus: &'a str, fd: bool, duration: &'a str, out: &'a Path) -> Vec<&'a str> {
    let mut args = vec![
        "run",
        "--bus",
        bus,
        "--scenario",
        "half-round",
        "--damper",
        "sequential",
        "--duration",
        duration,
        "--out",
        out.to_str().unwrap(),
    ];
    if fd {
        args.push("--fd");
    }
    args
}

/// A directory `dir` with a config file setting the exchange period, and that file's path.
fn period_config(dir: &Path, period_us: u32) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let config = dir.join("period.toml");
    let period_s = f64::from(period_us) * 1e-6;
    std::fs::write(
        &config,
        format!("[numerics]\nexchange_period_s = {period_s}\n"),
    )
    .unwrap();
    config
}

/// The lockstep reference of the runs at `rate_hz`: the same scenario in lockstep over the
/// loopback test double, whose in-process nodes step at the run's period with the codec and
/// the node runtime in the path (the suite's lockstep test holds it bit-identical to lockstep
/// over vcan), without the VM time that two node processes and the kernel's CAN path take.
/// With `fd`, the FD frame set over the FD loopback.
fn lockstep_reference(work: &Path, rate_hz: u32, seconds: f64, fd: bool) -> LoopRun {
    let period_us = 1_000_000 / rate_hz;
    let dir = work.join("lockstep");
    let config = period_config(&dir, period_us);
    let out = dir.join("out");
    let duration = seconds.to_string();
    let mut args = run_args("loopback", fd, &duration, &out);
    args.extend(["--lockstep", "--config", config.to_str().unwrap()]);
    host(&args);
    let run = metrics(&out)["runs"][0].clone();
    LoopRun {
        dir: out,
        run,
        nodes: String::new(),
        period_us,
        bus: Bus {
            host: "loopback",
            nodes: "loopback",
            fd,
        },
    }
}

/// The guest kernel's counters of memory events that take milliseconds of kernel time (a
/// khugepaged collapse into our processes stalled the loop for 3 ms before they turned
/// transparent huge pages off): printed for each run, to explain a stall should one appear.
const MEMORY_EVENTS: [&str; 5] = [
    "thp_fault_alloc",
    "thp_fault_fallback",
    "thp_collapse_alloc",
    "compact_stall",
    "pgmajfault",
];

fn memory_events() -> Vec<u64> {
    let vmstat = std::fs::read_to_string("/proc/vmstat").unwrap_or_default();
    MEMORY_EVENTS
        .iter()
        .map(|key| {
            vmstat
                .lines()
                .find_map(|line| line.strip_prefix(key)?.trim().parse().ok())
                .unwrap_or(0)
        })
        .collect()
}

/// What the candump log says of one node's exchanges.
#[derive(Debug, Default)]
struct NodeTraffic {
    motions: u64,
    /// Motions answered by one Force with their counter before the next Motion.
    answered_in_order: u64,
    /// Longest time from a Motion to its Force in the log [us].
    max_motion_to_force_us: f64,
    /// Watchdog-trip counter of the first and last heartbeat sent while Motions flowed.
    trips_first_last: Option<(u8, u8)>,
}

fn traffic(dir: &Path, node: NodeId) -> NodeTraffic {
    let log = std::fs::read_to_string(dir.join("traffic.log")).unwrap();
    let frames: Vec<(f64, BusFrame)> = log
        .lines()
        .map(|line| {
            let (t, _, frame) = candump::parse_line(line).expect("candump line");
            (t, frame)
        })
        .collect();
    let is_motion = |f: &BusFrame| FrameId::from_raw(f.raw_id()) == Some(FrameId::Motion(node));
    let first_motion = frames.iter().position(|(_, f)| is_motion(f));
    let last_motion = frames.iter().rposition(|(_, f)| is_motion(f));
    let mut t = NodeTraffic::default();
    let mut awaiting: Option<(u8, f64)> = None;
    for (i, (at, frame)) in frames.iter().enumerate() {
        match FrameId::from_raw(frame.raw_id()) {
            Some(FrameId::Motion(n)) if n == node => {
                t.motions += 1;
                awaiting = Some((logged_counter(FrameId::Motion(n), frame), *at));
            }
            Some(FrameId::Force(n)) if n == node => {
                if let Some((counter, sent)) = awaiting.take() {
                    if counter == logged_counter(FrameId::Force(n), frame) {
                        t.answered_in_order += 1;
                        t.max_motion_to_force_us = t.max_motion_to_force_us.max((at - sent) * 1e6);
                    }
                }
            }
            Some(FrameId::Heartbeat(n)) if n == node => {
                let inside =
                    first_motion.is_some_and(|a| i > a) && last_motion.is_some_and(|b| i < b);
                if inside {
                    let beat = Heartbeat::parse(n, frame.bytes()).expect("heartbeat in the log");
                    let trips = beat.faults.watchdog_trips;
                    t.trips_first_last = Some(match t.trips_first_last {
                        None => (trips, trips),
                        Some((first, _)) => (first, trips),
                    });
                }
            }
            _ => {}
        }
    }
    t
}

/// The alive counter of a Motion or Force in the log, read as the frame set it was sent in
/// (parsed here, not by the host's link, so that the log is checked on its own).
fn logged_counter(id: FrameId, frame: &BusFrame) -> u8 {
    let bytes = frame.bytes();
    let counter = match (id, frame.is_fd()) {
        (FrameId::Motion(n), true) => MotionFd::parse(n, bytes).map(|m| m.counter).ok(),
        (FrameId::Motion(n), false) => Motion::parse(n, bytes).map(|m| m.counter.value()).ok(),
        (FrameId::Force(n), true) => ForceFd::parse(n, bytes).map(|f| f.counter).ok(),
        (FrameId::Force(n), false) => Force::parse(n, bytes).map(|f| f.counter.value()).ok(),
        _ => None,
    };
    counter.unwrap_or_else(|| panic!("{id:?} in the log does not parse: {frame:?}"))
}

/// Everything a real-time run must show to count as on time, as a list of violations (empty:
/// on time). Used for the runs that must pass and for the one that must fail.
fn timing_violations(run: &LoopRun, exchanges: u64, p99_bound_us: u32) -> Vec<String> {
    let mut bad = Vec::new();
    let mut check = |ok: bool, what: String| {
        if !ok {
            bad.push(what);
        }
    };
    let late_threshold_us = f64::from(run.period_us) * LATE_FRACTION;
    check(
        run.count("exchanges") == exchanges,
        format!("{} exchanges, expected {exchanges}", run.count("exchanges")),
    );
    for key in [
        "late_held",
        "deadline_misses",
        "stale_discarded",
        "corrupt",
        "send_errors",
    ] {
        check(run.count(key) == 0, format!("{key} = {}", run.count(key)));
    }
    check(
        run.bus_stats()["node_steps"] == serde_json::json!([exchanges, exchanges]),
        format!(
            "node steps {} (read back over the bus)",
            run.bus_stats()["node_steps"]
        ),
    );
    // No latency is recorded where no Force answered its Motion in time (null in the stats).
    let p99 = run.bus_stats()["latency_p99_us"].as_u64();
    check(
        p99.is_some_and(|p99| p99 <= u64::from(p99_bound_us)),
        match p99 {
            Some(p99) => format!("latency p99 {p99} us above the bound {p99_bound_us} us"),
            None => format!("no latency p99 recorded (bound {p99_bound_us} us)"),
        },
    );
    for node in [NodeId::FRONT, NodeId::REAR] {
        let n = node.value();
        // The node processes' own counters.
        let answered = counter(&run.nodes, n, "answered");
        check(
            answered == exchanges,
            format!("node {n} answered {answered}"),
        );
        for key in ["lost", "repeated", "wrong_sequence", "corrupt"] {
            let value = counter(&run.nodes, n, key);
            check(value == 0, format!("node {n} {key} = {value}"));
        }
        // The trip after the host's last Motion is the only one allowed.
        let trips = counter(&run.nodes, n, "watchdog_trips");
        check(trips <= 1, format!("node {n} watchdog_trips = {trips}"));
        // The bus as the log saw it.
        let seen = traffic(&run.dir, node);
        check(
            seen.motions == exchanges,
            format!("node {n}: {} Motions in the log", seen.motions),
        );
        check(
            seen.answered_in_order == exchanges,
            format!(
                "node {n}: {} Motions answered in order in the log",
                seen.answered_in_order
            ),
        );
        check(
            seen.max_motion_to_force_us < late_threshold_us,
            format!(
                "node {n}: a Force came {:.0} us after its Motion in the log (late after {late_threshold_us:.0} us)",
                seen.max_motion_to_force_us
            ),
        );
        match seen.trips_first_last {
            Some((first, last)) => check(
                first == last,
                format!("node {n}: watchdog tripped during the run (heartbeats {first} -> {last})"),
            ),
            None => check(false, format!("node {n}: no heartbeat during the run")),
        }
    }
    bad
}

fn peaks_within(run: &LoopRun, reference: &LoopRun, tolerance: f64) -> Vec<String> {
    PEAKS
        .iter()
        .filter_map(|key| {
            let (a, b) = (reference.peak(key), run.peak(key));
            let error = ((b - a) / a).abs();
            (error > tolerance)
                .then(|| format!("{key}: {b} against lockstep {a} ({:.3} %)", error * 100.0))
        })
        .collect()
}

/// The bound the p99 latency must stay under: the response-time analysis' worst-case
/// Motion-to-Force latency of an exchange at this rate on a 1 Mbit/s classic CAN bus, or for
/// an FD bus on 1 Mbit/s arbitration and 5 Mbit/s data (`damper-host timing [--fd]`), where
/// that bus can carry the rate; else (vcan carries more than such a bus can) the late
/// threshold 0.8 T.
fn p99_bound_us(bus: Bus, rate_hz: u32) -> u32 {
    let late_us = (1e6 / f64::from(rate_hz) * LATE_FRACTION) as u32;
    let format = if bus.fd {
        BusFormat::Fd {
            data_bitrate: 5_000_000,
        }
    } else {
        BusFormat::Classic
    };
    let spec = ExchangeSpec {
        format,
        ..ExchangeSpec::new(1_000_000, f64::from(rate_hz), 2)
    };
    match spec.exchange_bound() {
        Ok(bound) if bound.verdict == ExchangeVerdict::OnTime => {
            u32::try_from(bound.worst_ns / 1000).map_or(late_us, |us| us.min(late_us))
        }
        _ => late_us,
    }
}

fn print_figures(name: &str, run: &LoopRun) {
    let b = run.bus_stats();
    println!(
        "TIMING {name}: exchanges {} late {} deadline misses {} latency p50 {} p99 {} p99.9 {} max {} us; \
         wake-up lateness p50 {} p99 {} max {} us",
        b["exchanges"],
        b["late_held"],
        b["deadline_misses"],
        b["latency_p50_us"],
        b["latency_p99_us"],
        b["latency_p99_9_us"],
        b["latency_max_us"],
        b["wakeup_lateness_histogram"]["p50_us"],
        b["wakeup_lateness_histogram"]["p99_us"],
        b["wakeup_lateness_histogram"]["max_us"],
    );
}

fn assert_on_time(name: &str, run: &LoopRun, reference: &LoopRun, rate_hz: u32, seconds: u64) {
    print_figures(name, run);
    let bound_us = p99_bound_us(run.bus, rate_hz);
    println!("TIMING {name}: p99 bound {bound_us} us");
    let mut bad = timing_violations(run, u64::from(rate_hz) * seconds, bound_us);
    bad.extend(peaks_within(run, reference, 0.005));
    assert!(bad.is_empty(), "{name}: {}", bad.join("; "));
}

#[test]
fn real_time_1khz_in_virtual_time_is_on_time_twice_and_matches_lockstep() {
    let _bus = lock();
    VCAN.prepare();
    require_virtual_time();
    let work = tempfile::tempdir().unwrap();
    let reference = lockstep_reference(work.path(), 1000, f64::from(SECONDS), false);
    let first = closed_loop(
        work.path(),
        "rt1",
        LoopSpec::real_time(1000, f64::from(SECONDS)),
    );
    let second = closed_loop(
        work.path(),
        "rt2",
        LoopSpec::real_time(1000, f64::from(SECONDS)),
    );
    assert_on_time(
        "1 kHz, first run",
        &first,
        &reference,
        1000,
        u64::from(SECONDS),
    );
    assert_on_time(
        "1 kHz, second run",
        &second,
        &reference,
        1000,
        u64::from(SECONDS),
    );
    // Virtual time is not bit-identical from run to run (timer interrupts): the
    // spread between the two runs is bounded instead.
    for (key, bound_us) in [("latency_p99_us", 60), ("latency_max_us", 150)] {
        let (a, b) = (first.count(key), second.count(key));
        println!("TIMING 1 kHz spread of {key}: {a} and {b} us");
        assert!(
            a.abs_diff(b) <= bound_us,
            "{key}: {a} us and {b} us differ by more than {bound_us} us"
        );
    }
}

#[test]
fn real_time_2khz_in_virtual_time_is_on_time_and_matches_lockstep() {
    let _bus = lock();
    VCAN.prepare();
    require_virtual_time();
    let work = tempfile::tempdir().unwrap();
    let reference = lockstep_reference(work.path(), 2000, f64::from(SECONDS), false);
    let run = closed_loop(
        work.path(),
        "rt",
        LoopSpec::real_time(2000, f64::from(SECONDS)),
    );
    assert_on_time("2 kHz", &run, &reference, 2000, u64::from(SECONDS));
}

/// The FD frame set at 4 kHz (250 us period, late after 200 us): on time in virtual time
/// over vcan1 carrying FD frames, and the same peaks as the FD loopback in lockstep.
///
/// Not 5 kHz: on the one vCPU the host's loop, both nodes' answers and the host's receiver
/// thread run one after the other in each exchange, and at 5 kHz (late after 160 us) the
/// longest of those chains came out late in 3 of 33 runs of 5 s (2, 10 and 60 late of
/// 50,000; latency p99 70-95 us, max up to 131 us on time), so 5 kHz has no margin there;
/// 4 kHz had 0 late in 20 of 20 runs (latency max 82-129 us against the 200 us threshold).
#[test]
fn real_time_4khz_over_fd_in_virtual_time_is_on_time_and_matches_lockstep() {
    let _bus = lock();
    VCAN_FD.prepare();
    require_virtual_time();
    let work = tempfile::tempdir().unwrap();
    let seconds = f64::from(SECONDS);
    let reference = lockstep_reference(work.path(), 4000, seconds, true);
    let run = closed_loop(
        work.path(),
        "rt",
        LoopSpec::real_time(4000, seconds).on(VCAN_FD).under_fifo(),
    );
    assert_on_time("4 kHz over FD", &run, &reference, 4000, SECONDS.into());
}

/// The negative case: at a rate the software cannot carry in virtual time, the same check
/// fails, with counted late frames and the run flagged degraded: classic frames under
/// ordinary scheduling, and FD frames under `SCHED_FIFO` (the setting that carries 4 kHz).
#[test]
fn real_time_10khz_in_virtual_time_is_late_and_the_check_says_so() {
    let _bus = lock();
    VCAN.prepare();
    VCAN_FD.prepare();
    require_virtual_time();
    let work = tempfile::tempdir().unwrap();
    for (name, spec) in [
        ("10 kHz", LoopSpec::real_time(10_000, 0.5)),
        (
            "10 kHz over FD, SCHED_FIFO",
            LoopSpec::real_time(10_000, 0.5).on(VCAN_FD).under_fifo(),
        ),
    ] {
        let run = closed_loop(work.path(), &name.replace([' ', ','], "-"), spec);
        print_figures(name, &run);
        let bad = timing_violations(&run, 5_000, p99_bound_us(spec.bus, 10_000));
        println!("TIMING {name} violations: {}", bad.join("; "));
        assert!(
            run.count("late_held") > 0,
            "{name}: late frames are counted"
        );
        assert_eq!(run.bus_stats()["degraded"], true, "{name}");
        assert!(
            bad.iter().any(|v| v.starts_with("late_held")),
            "{name}: {bad:?}"
        );
    }
}

/// Closed-loop rates for `bench/run`, in virtual time: lockstep throughput, and real time at
/// 1 to 10 kHz (vcan has no bit timing: above 1,185 Hz a 1 Mbit/s classic bus could not carry
/// the frames). Prints one `BENCH {json}` line per run; asserts only that each run completed.
#[cfg(feature = "vm-bench")]
#[test]
fn bench_closed_loop_rates() {
    let _bus = lock();
    VCAN.prepare();
    require_virtual_time();
    let work = tempfile::tempdir().unwrap();
    let lockstep = closed_loop(work.path(), "lockstep", LoopSpec::lockstep(1000, 20.0));
    println!(
        "BENCH {}",
        serde_json::json!({"case": "lockstep", "rate_hz": null, "bus": lockstep.bus_stats()})
    );
    // Rates whose periods are whole microseconds, as the nodes step (3 kHz is refused).
    for rate_hz in [1000, 2000, 2500, 4000, 5000, 10_000] {
        let run = closed_loop(
            work.path(),
            &format!("rt{rate_hz}"),
            LoopSpec::real_time(rate_hz, 5.0),
        );
        let case = format!("real time {} kHz", f64::from(rate_hz) / 1000.0);
        println!(
            "BENCH {}",
            serde_json::json!({"case": case, "rate_hz": rate_hz, "bus": run.bus_stats()})
        );
    }
    // Under SCHED_FIFO, classic and FD: what the scheduling buys at the rates FD is for.
    VCAN_FD.prepare();
    for (case, spec) in [
        (
            "real time 5 kHz, SCHED_FIFO",
            LoopSpec::real_time(5000, 2.0),
        ),
        (
            "real time 5 kHz over FD, SCHED_FIFO",
            LoopSpec::real_time(5000, 2.0).on(VCAN_FD),
        ),
        (
            "real time 10 kHz over FD, SCHED_FIFO",
            LoopSpec::real_time(10_000, 1.0).on(VCAN_FD),
        ),
    ] {
        let run = closed_loop(
            work.path(),
            &case.replace([' ', ','], "-"),
            spec.under_fifo(),
        );
        println!(
            "BENCH {}",
            serde_json::json!({"case": case, "rate_hz": null, "bus": run.bus_stats()})
        );
    }
    // Through QEMU's emulated SJA1000 controllers (host on can0, nodes on can1), for the
    // comparison with the response-time bound of a 1 Mbit/s bus.
    let sja1000 = Bus {
        host: "can0",
        nodes: "can1",
        fd: false,
    };
    let run = closed_loop(
        work.path(),
        "sja1000",
        LoopSpec::real_time(1000, 5.0).on(sja1000),
    );
    println!(
        "BENCH {}",
        serde_json::json!({"case": "SJA1000 can0/can1, real time 1 kHz", "rate_hz": null, "bus": run.bus_stats()})
    );
}
