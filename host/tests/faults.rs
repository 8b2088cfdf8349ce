//! Faults injected between the host and the nodes (loopback test double, in-process): the
//! closed loop survives them, and every frame and every fault is accounted for exactly.

use std::time::Duration;

use damper_firmware::node::NodeConfig;
use damper_host::cancel::CancelToken;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::fault::{FaultInjector, FaultRates};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::{BusFrame, BusLink, FrameFormat, Pacing, Received, Transport};
use damper_host::coupling::integrator::Simulator;
use damper_host::coupling::LinkError;
use damper_host::model::road::Scenario;
use damper_host::output::metrics::PeakTracker;
use damper_host::studies::closed_loop::NODES;
use damper_host::studies::half_car_run::half_car;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::ParamAck;
use damper_protocol::{FrameId, NodeId};
use nalgebra::SVector;
use std::time::Instant;

/// The lockstep answer timeout. The loopback answers a Motion the moment it is sent and gives
/// up at once when it has nothing, so the timeout costs no time; it only has to be longer than
/// any pause the machine's load can put between starting an exchange and sending its Motion,
/// or a run's outcome would depend on that load.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(1);

/// Resident set size of this process [pages].
fn rss_pages() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

/// A tap between the link and the fault injector: what the host put on the bus and what it
/// got back, classified from the frames alone (ids, counters, arrival against the wait's
/// deadline), independently of the link's own counters.
#[derive(Debug)]
struct HostSideTap<T> {
    inner: T,
    /// Counter of the last Motion sent to each node, and whether its Force came in time.
    awaiting: [Option<(u8, bool)>; 2],
    motions: u64,
    /// Force frames with the counter of their node's last Motion, the first, by the deadline.
    forces_in_time: u64,
    /// Well-formed Force frames that were not: wrong counter, a second copy, or late.
    forces_stale: u64,
    /// Frames on the nodes' ids that do not parse.
    corrupt: u64,
    heartbeats: u64,
}

impl<T> HostSideTap<T> {
    fn new(inner: T) -> Self {
        Self {
            inner,
            awaiting: [None; 2],
            motions: 0,
            forces_in_time: 0,
            forces_stale: 0,
            corrupt: 0,
            heartbeats: 0,
        }
    }
}

impl<T: Transport> Transport for HostSideTap<T> {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        if let Some(FrameId::Motion(node)) = FrameId::from_raw(frame.raw_id()) {
            let counter = if frame.is_fd() {
                MotionFd::parse(node, frame.bytes()).ok().map(|m| m.counter)
            } else {
                Motion::parse(node, frame.bytes())
                    .ok()
                    .map(|m| m.counter.value())
            };
            let counter = counter.expect("the host's own Motion");
            self.awaiting[usize::from(node.value())] = Some((counter, false));
            self.motions += 1;
        }
        self.inner.send(frame)
    }

    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
        let received = self.inner.receive_until(deadline)?;
        let Some(r) = received else {
            return Ok(None);
        };
        match FrameId::from_raw(r.frame.raw_id()) {
            Some(FrameId::Force(node)) => match force_counter(node, &r.frame) {
                Some(force_counter) => {
                    let slot = &mut self.awaiting[usize::from(node.value())];
                    match slot {
                        Some((counter, answered @ false))
                            if *counter == force_counter && r.at <= deadline =>
                        {
                            *answered = true;
                            self.forces_in_time += 1;
                        }
                        _ => self.forces_stale += 1,
                    }
                }
                None => self.corrupt += 1,
            },
            Some(FrameId::Heartbeat(node)) => match Heartbeat::parse(node, r.frame.bytes()) {
                Ok(_) => self.heartbeats += 1,
                Err(_) => self.corrupt += 1,
            },
            Some(FrameId::ParamAck(node)) if ParamAck::parse(node, r.frame.bytes()).is_err() => {
                self.corrupt += 1
            }
            _ => {}
        }
        Ok(received)
    }

    fn format(&self) -> FrameFormat {
        self.inner.format()
    }
}

/// The counter of a Force in either frame set, if it parses (E2E, length, range checks).
fn force_counter(node: NodeId, frame: &BusFrame) -> Option<u8> {
    if frame.is_fd() {
        ForceFd::parse(node, frame.bytes()).ok().map(|f| f.counter)
    } else {
        Force::parse(node, frame.bytes())
            .ok()
            .map(|f| f.counter.value())
    }
}

const RATES: FaultRates = FaultRates {
    drop: 1e-3,
    duplicate: 1e-3,
    delay: 5e-4,
    reorder: 5e-4,
    bit_flip: 1e-3,
    wrong_length: 5e-4,
    wrong_id: 0.0,
    foreign: 1e-3,
    burst: 1e-4,
    burst_length: 3,
};

#[test]
fn soak_with_faults_reconciles_the_hosts_counts_with_the_bus_the_injector_and_the_nodes() {
    let exchanges: u64 = if cfg!(debug_assertions) {
        50_000
    } else {
        1_000_000
    };
    soak(FrameFormat::Classic, exchanges);
}

/// The same soak on the CAN FD frame set: its CRC-16, its lengths and its counters under the
/// same faults (a cut FD frame is cut to a shorter FD length).
#[test]
fn soak_with_faults_over_fd_reconciles_as_the_classic_one_does() {
    let exchanges: u64 = if cfg!(debug_assertions) {
        20_000
    } else {
        200_000
    };
    soak(FrameFormat::Fd, exchanges);
}

/// The soaks one at a time: each checks the process's resident memory, which a soak on
/// another thread would move.
static ONE_SOAK_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `exchanges` exchanges of the half-car on a random road through the fault injector, nodes
/// and host speaking `format`; every count reconciled.
fn soak(format: FrameFormat, exchanges: u64) {
    let _alone = ONE_SOAK_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut config = Config::default();
    config.road.random_length_m = 2000.0;
    let struts = config.half_car_struts(DamperKind::Sequential);
    let nodes = NODES.map(|node| NodeConfig {
        format,
        ..NodeConfig::paper(node)
    });
    let mut bus = LoopbackBus::new(&nodes).unwrap();
    assert_eq!(bus.format(), format);
    let mut client = ParamClient::new(Duration::from_millis(100));
    for (node, strut) in NODES.iter().zip(&struts) {
        client.configure_strut(&mut bus, *node, strut).unwrap();
        client.resync(&mut bus, *node).unwrap();
    }
    let injector = FaultInjector::new(bus, RATES, 2026);
    let pacing = Pacing::Lockstep {
        timeout: ANSWER_TIMEOUT,
        max_held_steps: 20,
    };
    let tap = HostSideTap::new(injector);
    let link = BusLink::new(tap, NODES, struts, pacing).unwrap();
    let plant = half_car(&config, Scenario::Random, &CancelToken::new());
    let mut sim = Simulator::new(&plant, link, SVector::zeros(), config.steps());
    let mut peaks = PeakTracker::<2>::default();
    let period = config.numerics.exchange_period_s;
    sim.run_until(exchanges as f64 / 10.0 * period, &mut peaks)
        .unwrap();
    let warm = rss_pages();
    sim.run_until(exchanges as f64 * period, &mut peaks)
        .unwrap();
    let end = rss_pages();

    let link = sim.into_link();
    let stats = link.stats().clone();
    let tap = link.into_transport();
    let injector = &tap.inner;
    let faults = *injector.injected();
    let nodes = injector.inner().nodes();
    println!(
        "{format:?}: {exchanges} exchanges; injected {faults:?}; host {stats:?}; on the bus: {} Motions, \
         {} Forces in time, {} stale, {} corrupt, {} heartbeats",
        tap.motions, tap.forces_in_time, tap.forces_stale, tap.corrupt, tap.heartbeats
    );
    let sum = |f: fn(&damper_firmware::node::NodeCounters) -> u32| -> u64 {
        nodes.iter().map(|n| u64::from(f(n.counters()))).sum()
    };

    // The host's counts against the frames it sent and received, as the tap saw them: one
    // Motion per strut per exchange; the Forces used are those with their Motion's counter,
    // the first, by the deadline; every other well-formed Force was discarded as stale; each
    // strut step without such a Force held the previous force.
    assert_eq!(stats.exchanges, exchanges);
    assert_eq!((stats.motions_sent, stats.send_errors), (tap.motions, 0));
    assert_eq!(tap.motions, 2 * exchanges);
    assert_eq!(stats.forces_used, tap.forces_in_time);
    assert_eq!(stats.stale_discarded, tap.forces_stale);
    assert_eq!(stats.late, 2 * exchanges - tap.forces_in_time);
    assert_eq!(stats.corrupt, tap.corrupt);
    assert_eq!(stats.heartbeats, tap.heartbeats);
    // Against the nodes and the injector: every Force used is one a node answered, and each
    // answer not used, each held step and each stale Force goes back to an injected fault
    // (a held step also to a Motion the node took as a wrong sequence after losses).
    let answered = sum(|c| c.answered);
    assert!(stats.forces_used <= answered, "{answered} answered");
    let lost_on_the_way =
        faults.dropped + faults.corrupted_to_host + faults.delayed + faults.reordered;
    assert!(
        answered - stats.forces_used <= lost_on_the_way,
        "{} answers not used, {lost_on_the_way} frames dropped, corrupted, delayed or reordered",
        answered - stats.forces_used
    );
    let missed = faults.dropped
        + faults.bit_flips
        + faults.wrong_length
        + faults.delayed
        + faults.reordered
        + sum(|c| c.wrong_sequence);
    assert!(
        stats.late > 0 && stats.late <= missed,
        "{} held, {missed} faults",
        stats.late
    );
    let late_copies = faults.duplicated + faults.delayed + faults.reordered;
    assert!(
        stats.stale_discarded > 0 && stats.stale_discarded <= late_copies,
        "{} stale, {late_copies} frames duplicated, delayed or reordered",
        stats.stale_discarded
    );
    assert!(
        faults.dropped > 0 && faults.bit_flips > 0 && faults.bursts > 0,
        "faults were injected"
    );
    // Host side: every protocol frame that reached the host was used, discarded as stale,
    // rejected as corrupt, or was a heartbeat.
    assert_eq!(
        stats.forces_used + stats.stale_discarded + stats.corrupt + stats.heartbeats,
        faults.delivered_to_host
    );
    // Every corruption on the way to the host was detected (CRC-8 catches every single-bit
    // flip; a short frame fails its length check).
    assert_eq!(stats.corrupt, faults.corrupted_to_host);
    // Node side: every Motion that reached the nodes was answered, or dropped as corrupt,
    // repeated or out of sequence; every corruption on the way was detected.
    let handled =
        sum(|c| c.answered) + sum(|c| c.corrupt) + sum(|c| c.repeated) + sum(|c| c.wrong_sequence);
    assert_eq!(handled, faults.delivered_to_nodes);
    assert_eq!(sum(|c| c.corrupt), faults.corrupted_to_nodes);
    // Memory stays flat: no per-exchange allocation that grows.
    assert!(
        end as f64 <= warm as f64 * 1.05,
        "RSS grew from {warm} to {end} pages"
    );
}

#[test]
fn a_silent_node_is_held_then_the_run_aborts_with_its_name() {
    let config = Config::default();
    let struts = config.half_car_struts(DamperKind::Sequential);
    let bus = LoopbackBus::new(&NODES.map(NodeConfig::paper)).unwrap();
    // Every frame to and from the nodes lost after the first exchange: a burst without end.
    let rates = FaultRates {
        burst: 1.0,
        burst_length: u32::MAX,
        ..FaultRates::default()
    };
    let injector = FaultInjector::new(bus, rates, 1);
    let pacing = Pacing::Lockstep {
        timeout: ANSWER_TIMEOUT,
        max_held_steps: 5,
    };
    let link = BusLink::new(injector, NODES, struts, pacing).unwrap();
    let partial = damper_host::studies::half_car_run::run_half_car_partial(
        &config,
        Scenario::HalfRound,
        link,
        1.0,
    );
    let error = partial.error.expect("the run aborts").to_string();
    assert!(
        error.contains("node 0") && error.contains("6 in a row"),
        "{error}"
    );
    assert_eq!(
        partial.link.stats().late,
        5 * 2 + 1,
        "5 held steps per strut before the abort"
    );
    assert_eq!(
        partial.run.trace.rows().len(),
        5,
        "what was recorded is kept"
    );
}

#[test]
fn same_seed_same_faults() {
    let run = |seed| {
        let bus = LoopbackBus::new(&NODES.map(NodeConfig::paper)).unwrap();
        let config = Config::default();
        let injector = FaultInjector::new(bus, RATES, seed);
        let pacing = Pacing::Lockstep {
            timeout: ANSWER_TIMEOUT,
            max_held_steps: 20,
        };
        let link = BusLink::new(
            injector,
            NODES,
            config.half_car_struts(DamperKind::Sequential),
            pacing,
        )
        .unwrap();
        let partial = damper_host::studies::half_car_run::run_half_car_partial(
            &config,
            Scenario::SineBump,
            link,
            5.0,
        );
        (
            *partial.link.into_transport().injected(),
            partial.run.metrics.peak_heave_accel_m_s2,
        )
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7).0, run(8).0);
}

/// A frame the injector delays arrives after the deadline of the wait that releases it, at
/// once (the loopback gives up immediately) and whatever the machine's load: so the link
/// counts it late every time.
#[test]
fn a_delayed_frame_arrives_after_the_deadline_without_waiting_for_it() {
    use damper_host::coupling::bus::{BusFrame, Transport};
    use damper_protocol::frame::motion::Motion;
    use damper_protocol::{AliveCounter, FrameId};
    use std::time::Instant;

    let bus = LoopbackBus::new(&NODES.map(NodeConfig::paper)).unwrap();
    let rates = FaultRates {
        delay: 1.0,
        ..FaultRates::default()
    };
    let mut injector = FaultInjector::new(bus, rates, 3);
    let (bytes, _) = Motion::new(AliveCounter::for_step(0), 0.1, 0.0).emit(NODES[0]);
    let motion = BusFrame::new_standard(FrameId::Motion(NODES[0]).raw(), &bytes).unwrap();
    let started = Instant::now();
    injector.send(&motion).unwrap();
    // The Motion itself was delayed: this wait releases it to the node, whose Force the next
    // wait delays in turn and then releases.
    assert!(injector
        .receive_until(started + Duration::from_secs(10))
        .unwrap()
        .is_none());
    let deadline = Instant::now() + Duration::from_secs(10);
    let force = injector
        .receive_until(deadline)
        .unwrap()
        .expect("the Force");
    assert_eq!(
        FrameId::from_raw(force.frame.raw_id()),
        Some(FrameId::Force(NODES[0]))
    );
    assert!(force.at > deadline, "counted as arrived after the deadline");
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "without waiting for it"
    );
}
