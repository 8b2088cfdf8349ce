//! The exchange period decided once: a node reports the period it integrates at
//! (`damper-node --period-us`), and `damper-host run` refuses, before the first exchange and
//! in one line naming the node, to drive a node whose period is not the host's.

use std::process::Command;

use system_tests::{bin, NodeProcess};

use super::{counter, lock, require};

#[test]
fn a_node_at_another_period_stops_the_run_before_it_starts_and_is_named() {
    let _bus = lock();
    require("vcan0");
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("mismatch");
    let front = NodeProcess::start(0, "vcan0");
    let rear = NodeProcess::start_with(1, "vcan0", &["--period-us", "2000"]);
    let output = Command::new(bin("damper-host"))
        .args([
            "run",
            "--bus",
            "vcan0",
            "--lockstep",
            "--scenario",
            "half-round",
            "--damper",
            "sequential",
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let summary = format!("{}\n{}", front.stop(), rear.stop());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && output.status.code().is_some(),
        "damper-host run against a 2000 us node did not fail by itself: {:?}\n{stderr}",
        output.status
    );
    let expected = "node 1 (rear) integrates with a 2000 us step; the host exchanges every \
                    1000 us: restart the node with --period-us 1000";
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains(expected)).collect();
    assert_eq!(
        errors.len(),
        1,
        "one line naming the node expected: {stderr:?}"
    );
    // Refused at connect: no Motion frame reached either node.
    assert_eq!(counter(&summary, 0, "steps"), 0, "{summary}");
    assert_eq!(counter(&summary, 1, "steps"), 0, "{summary}");
}
