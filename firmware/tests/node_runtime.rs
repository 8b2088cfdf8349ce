//! The node runtime against a mock bus, valve actuator and status pin.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::VecDeque;

use damper_firmware::node::{DropReason, FrameOutcome, Node, NodeConfig, FAILSAFE_VALVE_OPENING};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::{Strut, StrutConfig};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::{Heartbeat, NodeState};
use damper_protocol::frame::motion::{Motion, RELATIVE_VELOCITY};
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, FrameId, NodeId};
use embedded_can::{ExtendedId, Frame, Id, StandardId};

#[derive(Debug, Clone, PartialEq)]
struct MockFrame {
    id: Id,
    data: Vec<u8>,
}

impl Frame for MockFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= 8).then(|| Self {
            id: id.into(),
            data: data.to_vec(),
        })
    }
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        false
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

#[derive(Debug, Default)]
struct MockBus {
    rx: VecDeque<MockFrame>,
    tx: Vec<MockFrame>,
}

impl embedded_can::nb::Can for MockBus {
    type Frame = MockFrame;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, frame: &MockFrame) -> nb::Result<Option<MockFrame>, Self::Error> {
        self.tx.push(frame.clone());
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<MockFrame, Self::Error> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

type TestNode = Node<MockBus, RecordingValve, RecordingPin>;

fn node() -> TestNode {
    node_with(NodeConfig::paper(NodeId::FRONT))
}

fn node_with(config: NodeConfig) -> TestNode {
    let mut node = Node::new(
        config,
        MockBus::default(),
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .unwrap();
    node.start().unwrap();
    node
}

fn frame(id: FrameId, bytes: [u8; 8]) -> MockFrame {
    MockFrame::new(StandardId::new(id.raw()).unwrap(), &bytes).unwrap()
}

fn motion(step: u64, dz: f32, z: f32) -> MockFrame {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, z).emit(NodeId::FRONT);
    frame(FrameId::Motion(NodeId::FRONT), bytes)
}

fn request(command: Command, param: ParamId, value: ParamValue, sequence: u8) -> MockFrame {
    let bytes = ParamRequest {
        counter: AliveCounter::default(),
        command,
        param,
        value,
        sequence,
    }
    .emit(NodeId::FRONT);
    frame(FrameId::ParamRequest(NodeId::FRONT), bytes)
}

fn answered(outcome: FrameOutcome) -> Force {
    match outcome {
        FrameOutcome::Answered(force) => force,
        other => panic!("expected a Force answer, got {other:?}"),
    }
}

fn last_ack(node: &mut TestNode) -> ParamAck {
    let frame = node.bus().tx.last().cloned().unwrap();
    assert_eq!(frame.id, Id::Standard(StandardId::new(0x580).unwrap()));
    ParamAck::parse(NodeId::FRONT, &frame.data).unwrap()
}

#[test]
fn starts_in_init_with_the_valve_in_failsafe() {
    let node = node();
    assert_eq!(node.state(), NodeState::Init);
    assert_eq!(node.valve().duty, (FAILSAFE_VALVE_OPENING * 1000.0) as u16);
}

#[test]
fn valid_motion_is_answered_with_the_cores_force() {
    let mut node = node();
    let force = answered(node.handle_frame(&motion(0, 0.2, 0.01)).unwrap());
    assert_eq!(node.state(), NodeState::Run);
    let strut = Strut::new(&NodeConfig::paper(NodeId::FRONT).strut).unwrap();
    let received = Motion::parse(NodeId::FRONT, &motion(0, 0.2, 0.01).data).unwrap();
    let expected = strut.evaluate_ideal(
        received.relative_displacement_m,
        received.relative_velocity_m_s,
    );
    assert!((force.force_n - expected.force_n).abs() <= 0.005);
    assert_eq!(force.counter, AliveCounter::for_step(0));
    let sent = node.bus().tx.last().cloned().unwrap();
    assert_eq!(sent.id, Id::Standard(StandardId::new(0x180).unwrap()));
    assert_eq!(Force::parse(NodeId::FRONT, &sent.data).unwrap(), force);
    assert_eq!(node.core().steps(), 1);
}

#[test]
fn every_motion_frame_is_one_step_and_one_answer() {
    let mut node = node();
    for step in 0..100 {
        let force = answered(node.handle_frame(&motion(step, 0.1, 0.0)).unwrap());
        assert_eq!(force.counter, AliveCounter::for_step(step));
    }
    assert_eq!(node.core().steps(), 100);
    assert_eq!(node.counters().answered, 100);
    assert_eq!(node.bus().tx.len(), 100);
}

#[test]
fn corrupt_motion_is_dropped_and_counted() {
    let mut node = node();
    let mut bad = motion(0, 0.2, 0.0);
    bad.data[3] ^= 0x04;
    assert!(matches!(
        node.handle_frame(&bad).unwrap(),
        FrameOutcome::Dropped(DropReason::Corrupt(_))
    ));
    assert_eq!(node.counters().corrupt, 1);
    assert!(node.bus().tx.is_empty());
    assert_eq!(node.core().steps(), 0);
}

#[test]
fn repeated_motion_is_dropped() {
    let mut node = node();
    node.handle_frame(&motion(0, 0.2, 0.0)).unwrap();
    assert_eq!(
        node.handle_frame(&motion(0, 0.2, 0.0)).unwrap(),
        FrameOutcome::Dropped(DropReason::Repeated)
    );
    assert_eq!(node.counters().repeated, 1);
}

#[test]
fn lost_frames_are_counted_and_a_large_jump_is_a_wrong_sequence() {
    let mut node = node();
    node.handle_frame(&motion(0, 0.1, 0.0)).unwrap();
    answered(node.handle_frame(&motion(3, 0.1, 0.0)).unwrap());
    assert_eq!(node.counters().lost, 2);
    assert_eq!(
        node.handle_frame(&motion(10, 0.1, 0.0)).unwrap(),
        FrameOutcome::Dropped(DropReason::WrongSequence)
    );
    answered(node.handle_frame(&motion(11, 0.1, 0.0)).unwrap());
}

#[test]
fn watchdog_puts_the_node_in_failsafe_and_it_recovers() {
    let mut node = node();
    node.handle_frame(&motion(0, 0.1, 0.0)).unwrap();
    for _ in 0..10 {
        node.tick().unwrap();
    }
    assert_eq!(
        node.state(),
        NodeState::Run,
        "10 silent periods are tolerated"
    );
    node.tick().unwrap();
    assert_eq!(node.state(), NodeState::Failsafe);
    assert_eq!(node.valve().duty, 1000);
    assert_eq!(node.counters().watchdog_trips, 1);
    for step in 20..22 {
        let force = answered(node.handle_frame(&motion(step, 1.0, 0.0)).unwrap());
        assert!(
            force.failsafe,
            "still in failsafe after {} good frames",
            step - 19
        );
    }
    let force = answered(node.handle_frame(&motion(22, 1.0, 0.0)).unwrap());
    assert!(!force.failsafe);
    assert_eq!(node.state(), NodeState::Run);
}

#[test]
fn tuning_factor_changes_the_force_cap_from_the_next_step() {
    let mut node = node();
    let before = answered(node.handle_frame(&motion(0, 2.0, 0.0)).unwrap());
    node.handle_frame(&request(
        Command::Set,
        ParamId::TuningFactor,
        ParamValue::Float(1.5),
        7,
    ))
    .unwrap();
    let ack = last_ack(&mut node);
    assert_eq!(ack.result, Ok(()));
    assert_eq!(ack.sequence, 7);
    let ParamValue::Float(tf) = ack.value else {
        panic!("tf is a float")
    };
    assert!((tf - 1.5).abs() < 1e-5, "read-back {tf}");
    let after = answered(node.handle_frame(&motion(1, 2.0, 0.0)).unwrap());
    let ratio = (after.force_n - after.gas_force_n) / (before.force_n - before.gas_force_n);
    assert!((ratio - 1.5).abs() < 1e-3, "cap ratio {ratio}");
}

#[test]
fn the_exchange_period_reads_back_and_cannot_be_set() {
    let mut config = NodeConfig::paper(NodeId::FRONT);
    config.exchange_period_us = 2000;
    let mut node = node_with(config);
    assert_eq!(node.core().step_s(), 2.0e-3);
    let get = request(
        Command::Get,
        ParamId::ExchangePeriodUs,
        ParamValue::Count(0),
        1,
    );
    node.handle_frame(&get).unwrap();
    assert_eq!(last_ack(&mut node).value, ParamValue::Count(2000));
    let set = request(
        Command::Set,
        ParamId::ExchangePeriodUs,
        ParamValue::Count(1000),
        2,
    );
    node.handle_frame(&set).unwrap();
    let ack = last_ack(&mut node);
    assert_eq!(ack.result, Err(RejectReason::ReadOnly));
    assert_eq!(ack.value, ParamValue::Count(2000));
}

#[test]
fn the_relief_pressure_reads_back_as_the_tuning_factor_set_it() {
    let mut node = node();
    let tf = request(
        Command::Set,
        ParamId::TuningFactor,
        ParamValue::Float(2.0),
        1,
    );
    node.handle_frame(&tf).unwrap();
    let get = request(
        Command::Get,
        ParamId::ReliefPressurePa,
        ParamValue::Count(0),
        2,
    );
    node.handle_frame(&get).unwrap();
    let expected = node.config().relief_pressure_pa(2.0);
    assert_eq!(last_ack(&mut node).value, ParamValue::Float(expected));
    assert_eq!(node.config().strut.relief_pressure_pa, expected);
}

#[test]
fn bad_parameter_values_are_rejected_with_a_reason() {
    let mut node = node();
    let cases = [
        (
            ParamId::ReliefPressurePa,
            ParamValue::Float(f32::NAN),
            RejectReason::NotFinite,
        ),
        (
            ParamId::ReliefPressurePa,
            ParamValue::Float(-1.0),
            RejectReason::OutOfRange,
        ),
        (
            ParamId::ValveReseatRatio,
            ParamValue::Float(1.5),
            RejectReason::OutOfRange,
        ),
        (
            ParamId::Mode,
            ParamValue::Float(2.0),
            RejectReason::OutOfRange,
        ),
        (
            ParamId::StepCount,
            ParamValue::Count(5),
            RejectReason::ReadOnly,
        ),
    ];
    let relief = node.config().strut.relief_pressure_pa;
    for (i, (param, value, reason)) in cases.into_iter().enumerate() {
        node.handle_frame(&request(Command::Set, param, value, i as u8))
            .unwrap();
        assert_eq!(
            last_ack(&mut node).result,
            Err(reason),
            "{param:?} = {value:?}"
        );
    }
    assert_eq!(
        node.config().strut.relief_pressure_pa,
        relief,
        "nothing changed"
    );
    assert_eq!(node.counters().rejected_params, 5);
}

#[test]
fn unknown_parameter_code_is_rejected() {
    let mut node = node();
    let mut bytes = request(Command::Get, ParamId::Mode, ParamValue::Count(0), 3).data;
    bytes[2] = 0x55;
    // Re-seal with a valid CRC so that only the code is wrong.
    let mut payload: [u8; 8] = bytes.try_into().unwrap();
    damper_protocol::e2e::protect(0x600, &mut payload, AliveCounter::default(), 2);
    node.handle_frame(&frame(FrameId::ParamRequest(NodeId::FRONT), payload))
        .unwrap();
    let ack = last_ack(&mut node);
    assert_eq!(ack.result, Err(RejectReason::UnknownParameter));
    assert_eq!(ack.param_code, 0x55);
}

#[test]
fn step_count_reads_back() {
    let mut node = node();
    for step in 0..42 {
        node.handle_frame(&motion(step, 0.0, 0.0)).unwrap();
    }
    node.handle_frame(&request(
        Command::Get,
        ParamId::StepCount,
        ParamValue::Count(0),
        1,
    ))
    .unwrap();
    assert_eq!(last_ack(&mut node).value, ParamValue::Count(42));
}

#[test]
fn heartbeat_reports_state_and_counters() {
    let mut node = node();
    node.handle_frame(&motion(0, 0.0, 0.0)).unwrap();
    node.handle_frame(&motion(0, 0.0, 0.0)).unwrap();
    for _ in 0..100 {
        node.tick().unwrap();
    }
    let beats: Vec<Heartbeat> = node
        .bus()
        .tx
        .iter()
        .filter(|f| f.id == Id::Standard(StandardId::new(0x700).unwrap()))
        .map(|f| Heartbeat::parse(NodeId::FRONT, &f.data).unwrap())
        .collect();
    assert_eq!(beats.len(), 1);
    assert_eq!(beats[0].state, NodeState::Failsafe);
    assert_eq!(beats[0].faults.repeated, 1);
    assert_eq!(beats[0].faults.watchdog_trips, 1);
}

#[test]
fn other_nodes_and_foreign_frames_are_ignored() {
    let mut node = node();
    let (bytes, _) = Motion::new(AliveCounter::default(), 0.1, 0.0).emit(NodeId::REAR);
    let rear = frame(FrameId::Motion(NodeId::REAR), bytes);
    assert_eq!(node.handle_frame(&rear).unwrap(), FrameOutcome::NotForUs);
    let extended = MockFrame::new(ExtendedId::new(0x100).unwrap(), &[0; 8]).unwrap();
    assert_eq!(
        node.handle_frame(&extended).unwrap(),
        FrameOutcome::NotForUs
    );
    assert_eq!(node.counters().foreign_frames, 2);
    assert!(node.bus().tx.is_empty());
}

#[test]
fn poll_drains_the_receive_queue() {
    let mut node = node();
    for step in 0..5 {
        node.bus().rx.push_back(motion(step, 0.1, 0.0));
    }
    assert_eq!(node.poll().unwrap(), 5);
    assert_eq!(node.counters().answered, 5);
}

#[test]
fn motion_flagged_invalid_is_stepped_as_missing_and_answered_with_fault() {
    let mut node = node();
    node.handle_frame(&motion(0, 0.3, 0.0)).unwrap();
    let (bytes, _) = Motion::new(AliveCounter::for_step(1), f32::NAN, 0.0).emit(NodeId::FRONT);
    let force = answered(
        node.handle_frame(&frame(FrameId::Motion(NodeId::FRONT), bytes))
            .unwrap(),
    );
    assert!(
        force.fault,
        "the answer says the force rests on a held sample"
    );
    assert!(force.force_n.is_finite());
    assert_eq!(node.counters().invalid_samples, 1);
}

#[test]
fn a_motion_beyond_the_fields_range_is_stepped_at_the_fields_limit() {
    // The constant-orifice damper has no relief cap, so nothing but the clamp of dZ to its
    // field's range (+-83.9 m/s) can make 500 m/s act as the limit: the core steps at the
    // limit (unclamped, 500 m/s would wrap to -3.3 m/s on the 24-bit field), and the answer
    // is the strut's force at the limit.
    let mut config = NodeConfig::paper(NodeId::FRONT);
    config.strut = StrutConfig::constant_orifice();
    let mut node = node_with(config);
    let sent = motion(0, 500.0, 0.0);
    let received = Motion::parse(NodeId::FRONT, &sent.data).unwrap();
    let limit = RELATIVE_VELOCITY.decode(RELATIVE_VELOCITY.max_raw());
    assert!(received.saturated, "the Motion says a value was clamped");
    assert_eq!(received.relative_velocity_m_s, limit);
    let force = answered(node.handle_frame(&sent).unwrap());
    assert_eq!(node.core().relative_velocity_m_s(), limit);
    let strut = Strut::new(&config.strut).unwrap();
    assert_eq!(strut.force_cap_n(), f32::INFINITY);
    let at_limit = strut.evaluate_ideal(0.0, limit);
    let expected = Force {
        counter: received.counter,
        force_n: at_limit.force_n,
        slope_n_s_per_m: at_limit.slope_n_s_per_m,
        gas_force_n: at_limit.gas_force_n,
        relief_open: false,
        failsafe: false,
        fault: at_limit.status.bottomed_out,
        saturated: false,
    }
    .emit(NodeId::FRONT);
    assert_eq!(force, expected.1);
    assert_eq!(node.bus().tx.last().unwrap().data, expected.0);
}
