//! The real-time options of `damper-node` (`--sched-fifo`, `--cpu`, `--mlockall`), checked
//! from outside the process: the kernel's own account in `/proc/<pid>/stat` and
//! `/proc/<pid>/status` while the node runs, not only the node's summary line. The VM runs
//! the tests as root with one vCPU and an empty hotplug slot (`tests/vm/run`: `-smp
//! 1,maxcpus=2`), so every option is permitted there, CPU 7 does not exist, and the kernel's
//! mask of an unpinned process (`0-1`, every possible CPU) differs from a pinned one's (`0`).

use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use damper_host::coupling::bus::candump;
use system_tests::{bin, NodeProcess};

use super::{lock, require};

/// SCHED_FIFO's number in the policy field of `/proc/<pid>/stat`.
const SCHED_FIFO: u64 = 1;

/// The CPU the tests pin to: the VM's first, online whatever its number of vCPUs.
const PINNED_CPU: &str = "0";

/// `Cpus_allowed_list` of this (unpinned) harness, which the processes it starts inherit: it
/// must name more than the pinned CPU, or pinning could not be told from not pinning.
fn unpinned_cpus() -> String {
    let cpus = status_field(std::process::id(), "Cpus_allowed_list");
    assert_ne!(
        cpus, PINNED_CPU,
        "the VM's unpinned processes may use only CPU {PINNED_CPU}: pinning cannot be checked \
         (tests/vm/run boots a hotplug slot beside the vCPU for it)"
    );
    cpus
}

/// Fields 3.. of `/proc/<pid>/stat` (after the command name in parentheses, which may hold
/// spaces): index 0 is field 3.
fn stat_fields(pid: u32) -> Vec<String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let (_, rest) = stat.rsplit_once(')').unwrap();
    rest.split_whitespace().map(str::to_owned).collect()
}

/// Field `n` (numbered from 1, as in proc(5)) of `/proc/<pid>/stat`.
fn stat_field(pid: u32, n: usize) -> u64 {
    stat_fields(pid)[n - 3].parse().unwrap()
}

/// One thread of a process, as the kernel accounts for it.
#[derive(Debug)]
struct ThreadView {
    name: String,
    policy: u64,
    priority: u64,
    cpus: String,
}

/// The threads of `pid`: name (`comm`), policy and real-time priority (`stat` fields 41 and
/// 40) and allowed CPUs.
fn threads_by_name(pid: u32) -> Vec<ThreadView> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).unwrap();
    tasks
        .filter_map(|task| {
            let dir = task.ok()?.path();
            let stat = std::fs::read_to_string(dir.join("stat")).ok()?;
            let status = std::fs::read_to_string(dir.join("status")).ok()?;
            let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
            Some(ThreadView {
                name: std::fs::read_to_string(dir.join("comm"))
                    .ok()?
                    .trim()
                    .to_owned(),
                // Fields after the name start at field 3.
                policy: fields.get(41 - 3)?.parse().ok()?,
                priority: fields.get(40 - 3)?.parse().ok()?,
                cpus: status
                    .lines()
                    .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?
                    .trim()
                    .to_owned(),
            })
        })
        .collect()
}

/// The CPUs a helper thread that leaves the loop's pin gets back: the process's mask as
/// sched_getaffinity reports it, which the kernel limits to the online CPUs (`0` in the
/// one-vCPU VM, where the return therefore cannot be told from the pin: the workspace test
/// `a_helper_thread_gets_the_cpus_back_and_the_pinned_thread_keeps_its_cpu` of
/// damper-realtime checks it on the host's CPUs).
fn online_cpus() -> String {
    std::fs::read_to_string("/sys/devices/system/cpu/online")
        .unwrap()
        .trim()
        .to_owned()
}

/// The value of `name:` in `/proc/<pid>/status`.
fn status_field(pid: u32, name: &str) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name}:")))
        .unwrap_or_else(|| panic!("no {name} in /proc/{pid}/status:\n{status}"))
        .trim()
        .to_owned()
}

/// The summary line of node `node` as "name value" pairs.
fn summary_pairs(summary: &str, node: u8) -> HashMap<String, String> {
    let line = summary
        .lines()
        .find(|l| l.starts_with(&format!("damper-node {node}:")))
        .unwrap_or_else(|| panic!("no summary of node {node} in {summary:?}"));
    let words: Vec<&str> = line.split_whitespace().skip(2).collect();
    assert_eq!(words.len() % 2, 0, "not name value pairs: {line}");
    words
        .chunks(2)
        .map(|pair| (pair[0].to_owned(), pair[1].to_owned()))
        .collect()
}

/// Sends a Motion frame to node 0 with cansend; returns the candump line of its answer.
fn motion_through_candump() -> String {
    let dump = Command::new("candump")
        .args(["-L", "-n", "1", "-T", "3000", "vcan0,180:7FF"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("candump (can-utils) is installed");
    std::thread::sleep(Duration::from_millis(300));
    let sent = Command::new("cansend")
        .args(["vcan0", "100#7F0350C300F0D8FF"])
        .status()
        .unwrap();
    assert!(sent.success());
    let output = dump.wait_with_output().unwrap();
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn node_under_sched_fifo_pinned_and_locked_answers_and_says_so() {
    let _bus = lock();
    require("vcan0");
    let node = NodeProcess::start_with(
        0,
        "vcan0",
        &["--sched-fifo", "50", "--cpu", PINNED_CPU, "--mlockall"],
    );
    let pid = node.pid().unwrap();
    // The kernel's account: policy (field 41) and real-time priority (field 40).
    assert_eq!(stat_field(pid, 41), SCHED_FIFO, "policy of damper-node");
    assert_eq!(stat_field(pid, 40), 50, "rt_priority of damper-node");
    unpinned_cpus();
    assert_eq!(status_field(pid, "Cpus_allowed_list"), PINNED_CPU);
    let locked_kib: u64 = status_field(pid, "VmLck")
        .trim_end_matches("kB")
        .trim()
        .parse()
        .unwrap();
    assert!(locked_kib > 0, "VmLck {locked_kib} kB");
    assert_eq!(status_field(pid, "THP_enabled"), "0");

    let dump = motion_through_candump();
    let summary = node.stop();
    let (_, _, frame) = candump::parse_line(dump.lines().next().unwrap_or_default())
        .unwrap_or_else(|| panic!("no Force frame in candump output: {dump:?}"));
    assert_eq!(frame.raw_id(), 0x180);

    println!("{summary}");
    let pairs = summary_pairs(&summary, 0);
    assert_eq!(pairs["answered"], "1", "{summary}");
    assert_eq!(pairs["sched_fifo"], "50", "{summary}");
    assert_eq!(pairs["cpu"], PINNED_CPU, "{summary}");
    assert_eq!(pairs["mlocked"], "1", "{summary}");
    assert_eq!(pairs["stack_prefault_kib"], "256", "{summary}");
    pairs["missed_ticks"].parse::<u64>().unwrap();
}

#[test]
fn without_options_the_node_is_an_ordinary_process() {
    let _bus = lock();
    require("vcan0");
    let node = NodeProcess::start(0, "vcan0");
    let pid = node.pid().unwrap();
    assert_ne!(stat_field(pid, 41), SCHED_FIFO);
    assert_eq!(status_field(pid, "Cpus_allowed_list"), unpinned_cpus());
    assert_eq!(status_field(pid, "VmLck"), "0 kB");
    // Transparent huge pages are off whatever the options (a khugepaged collapse stalls the
    // process for milliseconds).
    assert_eq!(status_field(pid, "THP_enabled"), "0");
    let summary = node.stop();
    let pairs = summary_pairs(&summary, 0);
    assert_eq!(pairs["sched_fifo"], "-", "{summary}");
    assert_eq!(pairs["cpu"], "-", "{summary}");
    assert_eq!(pairs["mlocked"], "0", "{summary}");
    assert_eq!(pairs["thp_disabled"], "1", "{summary}");
    pairs["missed_ticks"].parse::<u64>().unwrap();
}

#[test]
fn a_cpu_that_does_not_exist_fails_fast_in_one_line() {
    let _bus = lock();
    require("vcan0");
    let mut child = Command::new(bin("damper-node"))
        .args(["--node", "0", "--bus", "vcan0", "--cpu", "7"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    if child.try_wait().unwrap().is_none() {
        let _ = child.kill();
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && output.status.code().is_some(),
        "damper-node --cpu 7 did not fail by itself within 5 s: {:?}\n{stderr}",
        output.status
    );
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {stderr:?}");
    assert!(
        lines[0].starts_with("error: --cpu 7: no such CPU"),
        "{stderr:?}"
    );
    assert!(output.stdout.is_empty(), "no summary expected");
}

/// The host's exchange loop under `run --rate --sched-fifo --cpu --mlockall`: the kernel's
/// account of the running process, and metrics.json's record of what was in force.
#[test]
fn host_real_time_loop_under_sched_fifo_pinned_and_locked_says_so() {
    let _bus = lock();
    require("vcan0");
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("rt");
    let front = NodeProcess::start_with(0, "vcan0", &["--sched-fifo", "60"]);
    let rear = NodeProcess::start_with(1, "vcan0", &["--sched-fifo", "60"]);
    let mut run = Command::new(bin("damper-host"))
        .args([
            "run",
            "--bus",
            "vcan0",
            "--rate",
            "1000",
            // Hold late forces for the whole run: this test is about the settings in force, so
            // the run must complete whatever its timing (e.g. under wall-clock emulation).
            "--max-held-steps",
            "1000000",
            "--duration",
            "3",
            "--damper",
            "sequential",
            "--sched-fifo",
            "50",
            "--cpu",
            PINNED_CPU,
            "--mlockall",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // Sample the kernel's view once the exchanges run (the main thread is the loop's).
    let started = Instant::now();
    let mut seen = None;
    while started.elapsed() < Duration::from_secs(20) && run.try_wait().unwrap().is_none() {
        if std::fs::metadata(out.join("traffic.log")).map_or(0, |m| m.len()) > 100_000 {
            let pid = run.id();
            seen = Some((
                stat_field(pid, 41),
                stat_field(pid, 40),
                status_field(pid, "Cpus_allowed_list"),
                status_field(pid, "VmLck"),
                threads_by_name(pid),
            ));
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let output = run.wait_with_output().unwrap();
    let nodes = format!("{}\n{}", front.stop(), rear.stop());
    let stdout = String::from_utf8_lossy(&output.stdout);
    println!("{stdout}{nodes}");
    assert!(output.status.success(), "run failed: {stdout}");
    let (policy, priority, cpus, locked, threads) = seen.expect("the run was sampled while it ran");
    assert_eq!((policy, priority), (SCHED_FIFO, 50), "policy and priority");
    assert_eq!(cpus, PINNED_CPU);
    assert_ne!(locked, "0 kB", "VmLck");
    // The receiver keeps the loop's settings; the logger and the CSV writer leave them.
    unpinned_cpus();
    let all_cpus = online_cpus();
    let thread = |name: &str| {
        threads
            .iter()
            .find(|t| t.name == name)
            .unwrap_or_else(|| panic!("no thread {name} in {threads:?}"))
    };
    let receiver = thread(damper_host::coupling::bus::socket::RECEIVER_THREAD);
    assert_eq!((receiver.policy, receiver.priority), (SCHED_FIFO, 50));
    assert_eq!(receiver.cpus, PINNED_CPU);
    let logger = thread(damper_host::coupling::bus::socket::LOGGER_THREAD);
    assert_eq!(
        (logger.policy, logger.priority),
        (0, 0),
        "logger: SCHED_OTHER"
    );
    assert_eq!(logger.cpus, all_cpus, "logger: the process's CPUs");
    // The CSV writer of a real-time loop runs at idle priority (SCHED_IDLE = 5).
    let writer = thread(damper_host::output::trace::CSV_WRITER_THREAD);
    assert_eq!(
        (writer.policy, writer.priority),
        (5, 0),
        "CSV writer: SCHED_IDLE"
    );
    assert_eq!(writer.cpus, all_cpus, "CSV writer: the process's CPUs");
    let bus = &system_tests::metrics(&out)["runs"][0]["bus"];
    assert_eq!(bus["realtime"]["sched_fifo_priority"], 50);
    assert_eq!(bus["realtime"]["cpu"], 0);
    assert_eq!(bus["realtime"]["memory_locked"], true);
    assert_eq!(bus["realtime"]["timer_slack_ns"], 1);
    assert_eq!(bus["realtime"]["transparent_huge_pages_disabled"], true);
    // Every exchange was made; timing is judged by the timing checks (real_time.rs). (In a
    // two-vCPU VM late frames were seen here under SCHED_FIFO, 6 of 6,000 once with the logger
    // at the loop's priority on its CPU and 2 of 6,000 once with a CSV writer at the ordinary
    // policy: under instruction counting a busy vCPU holds the other's timer interrupts.)
    assert_eq!(bus["exchanges"], 3000, "{bus}");
    assert_eq!(summary_pairs(&nodes, 0)["sched_fifo"], "60");
}
