//! The closed loop through the codec and the node runtime on the loopback test double
//! (not SocketCAN): it agrees with the in-process run, and every Motion is answered once.

mod lockstep_loopback;

use damper_host::config::{Config, DamperKind};
use damper_host::coupling::bus::FrameFormat;
use damper_host::model::road::Scenario;
use damper_host::output::metrics::Metrics;
use damper_host::studies::half_car_run::simulate_half_car;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::motion::Motion;
use damper_protocol::FrameId;
use lockstep_loopback::{lockstep_loopback_run, NODES};

fn peaks(m: &Metrics) -> [f64; 5] {
    [
        m.peak_heave_m,
        m.peak_pitch_rad,
        m.peak_heave_accel_m_s2,
        m.struts[0].peak_damper_force_n,
        m.struts[1].peak_damper_force_n,
    ]
}

#[test]
fn codec_path_agrees_with_in_process_within_one_percent() {
    let config = Config::default();
    for scenario in Scenario::ALL {
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            let direct = simulate_half_car(&config, scenario, kind, 3.0).unwrap();
            let (bus, _, _) =
                lockstep_loopback_run(&config, scenario, kind, 3.0, FrameFormat::Classic);
            for (a, b) in peaks(&direct.metrics).into_iter().zip(peaks(&bus.metrics)) {
                assert!(
                    ((b - a) / a).abs() < 0.01,
                    "{scenario:?} {kind:?}: {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn loopback_runs_are_bit_identical() {
    let config = Config::default();
    let (scenario, kind) = (Scenario::HalfRound, DamperKind::Sequential);
    let run = || lockstep_loopback_run(&config, scenario, kind, 2.0, FrameFormat::Classic);
    let (first, _, _) = run();
    let (second, _, _) = run();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    first.trace.write_csv(&mut a).unwrap();
    second.trace.write_csv(&mut b).unwrap();
    assert_eq!(a, b);
}

#[test]
fn every_motion_is_answered_exactly_once_in_order() {
    let config = Config::default();
    let (_, bus, exchanges) = lockstep_loopback_run(
        &config,
        Scenario::SineBump,
        DamperKind::Sequential,
        2.0,
        FrameFormat::Classic,
    );
    assert_eq!(exchanges, 2000);
    for (index, node) in NODES.iter().enumerate() {
        let mut expected_counter = 0u8;
        let mut awaiting: Option<u8> = None;
        let mut answered = 0;
        for frame in bus.traffic() {
            match FrameId::from_raw(frame.raw_id()) {
                Some(FrameId::Motion(n)) if n == *node => {
                    assert_eq!(
                        awaiting, None,
                        "node {index}: Motion before the last was answered"
                    );
                    let motion = Motion::parse(n, frame.bytes()).unwrap();
                    assert_eq!(motion.counter.value(), expected_counter);
                    expected_counter = (expected_counter + 1) % 15;
                    awaiting = Some(motion.counter.value());
                }
                Some(FrameId::Force(n)) if n == *node => {
                    let force = Force::parse(n, frame.bytes()).unwrap();
                    assert_eq!(Some(force.counter.value()), awaiting.take(), "node {index}");
                    answered += 1;
                }
                _ => {}
            }
        }
        assert_eq!(answered, 2000);
        assert_eq!(bus.nodes()[index].core().steps(), 2000);
        assert_eq!(bus.nodes()[index].counters().answered, 2000);
    }
}
