//! What the loopback bus tests share (`bus_loopback.rs` for the classic frame set,
//! `bus_loopback_fd.rs` for the FD one): a lockstep half-car run over the loopback test double
//! with both nodes set up as `damper-host run` sets them up.

use std::time::Duration;

use damper_firmware::node::NodeConfig;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::{BusLink, FrameFormat, Pacing, Transport};
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::{run_half_car, HalfCarRun};
use damper_protocol::NodeId;

/// The two nodes of the half car: front and rear.
pub const NODES: [NodeId; 2] = [NodeId::FRONT, NodeId::REAR];

/// `duration_s` of `scenario` with dampers `kind`, in lockstep (the host waits for every
/// Force, holding none) over a loopback bus of the paper's two nodes on the frame set
/// `format`, each node's strut configured and the node resynced by parameter frames first,
/// the traffic recorded from then on. Returns the run, the bus afterwards (its traffic and
/// nodes) and the number of exchanges made. Panics if the bus does not use `format`, a step
/// fails or a frame on the nodes' ids was corrupt.
pub fn lockstep_loopback_run(
    config: &Config,
    scenario: Scenario,
    kind: DamperKind,
    duration_s: f64,
    format: FrameFormat,
) -> (HalfCarRun, LoopbackBus, u64) {
    let configs = NODES.map(|node| NodeConfig {
        format,
        ..NodeConfig::paper(node)
    });
    let mut bus = LoopbackBus::new(&configs).unwrap();
    assert_eq!(bus.format(), format);
    let struts = config.half_car_struts(kind);
    let mut client = ParamClient::new(Duration::from_millis(100));
    for (node, strut) in NODES.iter().zip(&struts) {
        client.configure_strut(&mut bus, *node, strut).unwrap();
        client.resync(&mut bus, *node).unwrap();
    }
    bus.record_traffic();
    let pacing = Pacing::Lockstep {
        timeout: Duration::from_millis(100),
        max_held_steps: 0,
    };
    let link = BusLink::new(bus, NODES, struts, pacing).unwrap();
    let (run, link) = run_half_car(config, scenario, link, duration_s).unwrap();
    let exchanges = link.stats().exchanges;
    assert_eq!(link.stats().corrupt, 0);
    (run, link.into_transport(), exchanges)
}
