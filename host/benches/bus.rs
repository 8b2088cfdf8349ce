//! Cost of one closed-loop exchange on the host: two Motion frames encoded, delivered to two
//! in-process node runtimes on the loopback test double (E2E check, damper step, Force
//! encode), and the two Force frames decoded back into strut forces.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_main, Criterion};
use damper_firmware::node::NodeConfig;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::{BusLink, Pacing};
use damper_host::coupling::{DamperLink, StrutMotion};
use damper_protocol::NodeId;

fn loopback_exchange(c: &mut Criterion) {
    let nodes = [NodeId::FRONT, NodeId::REAR];
    let bus = LoopbackBus::new(&nodes.map(NodeConfig::paper)).expect("paper nodes");
    let struts = Config::default().half_car_struts(DamperKind::Sequential);
    let pacing = Pacing::Lockstep {
        timeout: Duration::from_millis(100),
        max_held_steps: 0,
    };
    let mut link = BusLink::new(bus, nodes, struts, pacing).expect("link");
    let mut step = 0u64;
    c.bench_function("loopback exchange, 2 nodes", |b| {
        b.iter(|| {
            let v = (step as f64 * 0.01).sin();
            let motion = StrutMotion {
                relative_displacement_m: 0.01 * v,
                relative_velocity_m_s: v,
            };
            let forces = link.exchange(step, &[motion; 2]);
            step += 1;
            black_box(forces)
        })
    });
}

mod group {
    #![allow(missing_docs)]
    use super::loopback_exchange;
    criterion::criterion_group!(benches, loopback_exchange);
}

criterion_main!(group::benches);
