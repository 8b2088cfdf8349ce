//! The exchange loop allocates nothing per exchange: a run of 2 s makes exactly as many
//! allocations on the loop's thread as a run of 1 s (set-up and teardown are the same), in
//! lockstep and in real time, with the time series streamed to a CSV file as `run` does. The
//! CSV is formatted and written by the trace's writer thread, whose allocations do not count
//! (allocation-counter counts the calling thread's).

use std::io::BufWriter;
use std::time::Duration;

use damper_firmware::node::NodeConfig;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::Pacing;
use damper_host::model::road::Scenario;
use damper_host::model::{HalfCar, Plant};
use damper_host::output::trace::{Trace, WriterPriority};
use damper_host::studies::closed_loop::{run_on_bus, Experiment, NODES};

/// Allocations on this thread during one closed-loop run of `duration_s` on the loopback.
fn allocations_of_a_run(pacing: Pacing, duration_s: f64) -> u64 {
    let config = Config::default();
    let dir = tempfile::tempdir().unwrap();
    let file = std::fs::File::create(dir.path().join("trace.csv")).unwrap();
    let bus = LoopbackBus::new(&NODES.map(NodeConfig::paper)).unwrap();
    let experiment = Experiment {
        scenario: Scenario::HalfRound,
        kind: DamperKind::Sequential,
        duration_s,
        exchange_period: config.bus_exchange_period().unwrap(),
    };
    let csv = Box::new(BufWriter::new(file));
    let trace = Trace::streaming(HalfCar::STRUT_NAMES, csv, WriterPriority::Ordinary).unwrap();
    let mut run = None;
    let info = allocation_counter::measure(|| {
        run = Some(run_on_bus(&config, experiment, pacing, bus, "loopback", trace).unwrap());
    });
    let run = run.unwrap();
    assert!(run.error.is_none(), "{:?}", run.error);
    assert_eq!(
        run.bus.stats.exchanges,
        (duration_s * 1000.0).round() as u64
    );
    info.count_total
}

#[test]
fn lockstep_exchanges_allocate_nothing() {
    let pacing = Pacing::Lockstep {
        timeout: Duration::from_millis(100),
        max_held_steps: 0,
    };
    // A short run first: what the thread sets up once (e.g. its handle, made when it first
    // waits to join the CSV writer) is not counted against either run.
    allocations_of_a_run(pacing, 0.1);
    let (one, two) = (
        allocations_of_a_run(pacing, 1.0),
        allocations_of_a_run(pacing, 2.0),
    );
    assert_eq!(one, two, "1 s: {one} allocations, 2 s: {two}");
}

#[test]
fn real_time_exchanges_allocate_nothing() {
    let pacing = Pacing::RealTime {
        period: Duration::from_millis(1),
        max_held_steps: 1_000_000,
    };
    // A short run first: what the thread sets up once (e.g. its handle, made when it first
    // waits to join the CSV writer) is not counted against either run.
    allocations_of_a_run(pacing, 0.1);
    let (one, two) = (
        allocations_of_a_run(pacing, 0.5),
        allocations_of_a_run(pacing, 1.0),
    );
    assert_eq!(one, two, "0.5 s: {one} allocations, 1 s: {two}");
}
