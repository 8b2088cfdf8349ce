//! The closed loop over the CAN FD frame set on the loopback test double: MotionFd and ForceFd
//! through the codec and the node runtime. FD carries the node's f32 values unquantised and
//! the force cap the node computes, so the run is bit-identical to the in-process one (the
//! classic set agrees within 1 % by its peaks, `bus_loopback.rs`).

mod lockstep_loopback;

use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::FrameFormat;
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::{simulate_half_car, HalfCarRun};
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::FrameId;
use lockstep_loopback::{lockstep_loopback_run, NODES};

fn csv(run: &HalfCarRun) -> String {
    let mut bytes = Vec::new();
    run.trace.write_csv(&mut bytes).unwrap();
    String::from_utf8(bytes).unwrap()
}

/// The largest difference between two time series' values, relative to each column's
/// largest magnitude.
fn largest_relative_difference(a: &str, b: &str) -> f64 {
    let rows = |text: &str| -> Vec<Vec<f64>> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap_or(0.0)).collect())
            .collect()
    };
    let (a, b) = (rows(a), rows(b));
    assert_eq!(a.len(), b.len());
    let columns = a[0].len();
    let mut worst: f64 = 0.0;
    for c in 0..columns {
        let scale = a.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
        if scale == 0.0 {
            continue;
        }
        for (ra, rb) in a.iter().zip(&b) {
            worst = worst.max((ra[c] - rb[c]).abs() / scale);
        }
    }
    worst
}

#[test]
fn the_fd_lockstep_run_is_bit_identical_to_the_in_process_run() {
    let config = Config::default();
    for scenario in [Scenario::HalfRound, Scenario::SineBump] {
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            let direct = simulate_half_car(&config, scenario, kind, 2.0).unwrap();
            let (fd, _, exchanges) =
                lockstep_loopback_run(&config, scenario, kind, 2.0, FrameFormat::Fd);
            assert_eq!(exchanges, 2000);
            let (a, b) = (csv(&direct), csv(&fd));
            // The CSV writes every value in its shortest round-trip form: equal text is
            // equal bits.
            assert!(
                a == b,
                "{scenario:?} {kind:?}: not bit-identical, largest relative difference {:e}",
                largest_relative_difference(&a, &b)
            );
        }
    }
}

#[test]
fn fd_loopback_runs_are_bit_identical_and_every_frame_is_fd() {
    let config = Config::default();
    let (scenario, kind) = (Scenario::HalfRound, DamperKind::Sequential);
    let run = || lockstep_loopback_run(&config, scenario, kind, 1.0, FrameFormat::Fd);
    let (first, bus, _) = run();
    let (second, _, _) = run();
    assert_eq!(csv(&first), csv(&second));
    assert!(bus.traffic().iter().all(|f| f.is_fd()));
    // `run` makes its runs one after another on one bus: the nodes are resynced between them.
    let out = tempfile::tempdir().unwrap();
    let twice = std::process::Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args([
            "run",
            "--fd",
            "--bus",
            "loopback",
            "--lockstep",
            "--damper",
            "both",
        ])
        .args(["--duration", "0.5", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&twice.stdout);
    assert!(twice.status.success(), "{stdout}");
    assert_eq!(stdout.matches("500 exchanges").count(), 2, "{stdout}");
    // metrics.json says which frame set each run used.
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("metrics.json")).unwrap()).unwrap();
    for run in metrics["runs"].as_array().unwrap() {
        assert_eq!(run["bus"]["frame_set"], "fd", "{}", run["bus"]);
    }
    for (index, node) in NODES.iter().enumerate() {
        let motions = bus
            .traffic()
            .iter()
            .filter(|f| f.raw_id() == FrameId::Motion(*node).raw())
            .map(|f| MotionFd::parse(*node, f.bytes()).unwrap().counter);
        let forces = bus
            .traffic()
            .iter()
            .filter(|f| f.raw_id() == FrameId::Force(*node).raw())
            .map(|f| ForceFd::parse(*node, f.bytes()).unwrap().counter);
        let expected: Vec<u8> = (0..1000u64).map(|k| (k % 256) as u8).collect();
        assert_eq!(motions.collect::<Vec<_>>(), expected, "node {index}");
        assert_eq!(forces.collect::<Vec<_>>(), expected, "node {index}");
        let counters = bus.nodes()[index].counters();
        assert_eq!(
            (counters.answered, counters.lost, counters.wrong_format),
            (1000, 0, 0)
        );
    }
}
