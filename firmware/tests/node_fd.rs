//! The node runtime on the FD frame set, against a mock FD-capable bus: MotionFd in, ForceFd
//! out, the classic payloads of parameter frames on FD frames, and frames of the other format
//! refused and counted.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use damper_firmware::node::{DropReason, FrameOutcome};
use damper_firmware::{DamperCore, MotionSample};
use damper_protocol::fd::any::{AnyFrame, FrameFormat};
use damper_protocol::fd::e2e::counter_for_step;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{Command, ParamAck, ParamId, ParamRequest, ParamValue};
use damper_protocol::{AliveCounter, FrameId, NodeId};

mod support;

use support::front_node_on as node;

fn motion_fd(step: u64, dz: f32, z: f32) -> AnyFrame {
    let (bytes, _) = MotionFd::new(counter_for_step(step), dz, z).emit(NodeId::FRONT);
    AnyFrame::new_fd(FrameId::Motion(NodeId::FRONT).raw(), &bytes).unwrap()
}

fn motion_classic(step: u64, dz: f32, z: f32) -> AnyFrame {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, z).emit(NodeId::FRONT);
    AnyFrame::of(FrameId::Motion(NodeId::FRONT), &bytes)
}

fn answered_fd(outcome: FrameOutcome) -> ForceFd {
    match outcome {
        FrameOutcome::AnsweredFd(force) => force,
        other => panic!("expected a ForceFd answer, got {other:?}"),
    }
}

#[test]
fn an_fd_node_answers_motion_fd_with_the_cores_f32_force_exactly() {
    let mut node = node(FrameFormat::Fd);
    let config = *node.config();
    let mut core = DamperCore::new(&config.strut, config.step_s()).unwrap();
    // 300 steps: the 8-bit counter wraps 255 -> 0 without a loss; fast enough at times to
    // open the relief valve.
    for step in 0..300u64 {
        let t = step as f32 * 1e-3;
        let (dz, z) = (1.5 * (20.0 * t).sin(), 0.075 * (1.0 - (20.0 * t).cos()));
        let force = answered_fd(
            node.handle_frame_as(&motion_fd(step, dz, z), FrameFormat::Fd)
                .unwrap(),
        );
        let (expected, _) = core.step(Some(MotionSample {
            relative_velocity_m_s: dz,
            relative_displacement_m: Some(z),
        }));
        assert_eq!(force.counter, counter_for_step(step));
        // f32 on the wire: the node's own values, bit for bit.
        assert_eq!(
            force.force_n.to_bits(),
            expected.force_n.to_bits(),
            "step {step}"
        );
        assert_eq!(
            force.slope_n_s_per_m.to_bits(),
            expected.slope_n_s_per_m.to_bits()
        );
        assert_eq!(force.gas_force_n.to_bits(), expected.gas_force_n.to_bits());
        assert_eq!(force.valve_opening, core.valve().opening());
        assert_eq!(
            force.force_cap_n,
            core.strut().orifice_force_limit_n(force.relief_open)
        );
        assert!(!force.failsafe && !force.fault);
        let sent = node.bus().tx.last().copied().unwrap();
        assert_eq!(sent.raw_id(), 0x180);
        assert_eq!(ForceFd::parse(NodeId::FRONT, sent.bytes()), Ok(force));
    }
    let c = *node.counters();
    assert_eq!(
        (c.answered, c.lost, c.wrong_sequence, c.wrong_format),
        (300, 0, 0, 0)
    );
    assert!(node.bus().tx.iter().any(|f| {
        ForceFd::parse(NodeId::FRONT, f.bytes()).is_ok_and(|force| force.relief_open)
    }));
}

#[test]
fn a_classic_motion_to_an_fd_node_is_refused_and_counted() {
    let mut node = node(FrameFormat::Fd);
    // On a classic frame, and the classic payload carried on an FD frame (wrong length).
    let classic = motion_classic(0, 0.2, 0.0);
    assert_eq!(
        node.handle_frame_as(&classic, FrameFormat::Classic)
            .unwrap(),
        FrameOutcome::Dropped(DropReason::WrongFormat)
    );
    assert_eq!(node.counters().wrong_format, 1);
    let as_fd = classic.in_format(FrameFormat::Fd).unwrap();
    assert!(matches!(
        node.handle_frame_as(&as_fd, FrameFormat::Fd).unwrap(),
        FrameOutcome::Dropped(DropReason::CorruptFd(_))
    ));
    assert_eq!((node.counters().corrupt, node.core().steps()), (1, 0));
    assert!(node.bus().tx.is_empty());
    // A MotionFd on a frame the controller reports as classic is the wrong format too.
    assert_eq!(
        node.handle_frame_as(&motion_fd(0, 0.2, 0.0), FrameFormat::Classic)
            .unwrap(),
        FrameOutcome::Dropped(DropReason::WrongFormat)
    );
    assert_eq!(node.counters().wrong_format, 2);
    // The node is still in Init, and the next good frame is answered.
    answered_fd(
        node.handle_frame_as(&motion_fd(0, 0.2, 0.0), FrameFormat::Fd)
            .unwrap(),
    );
}

#[test]
fn an_fd_frame_to_a_classic_node_is_refused_and_counted() {
    let mut node = node(FrameFormat::Classic);
    for frame in [
        motion_fd(0, 0.2, 0.0),
        motion_classic(0, 0.2, 0.0)
            .in_format(FrameFormat::Fd)
            .unwrap(),
    ] {
        assert_eq!(
            node.handle_frame_as(&frame, FrameFormat::Fd).unwrap(),
            FrameOutcome::Dropped(DropReason::WrongFormat)
        );
    }
    assert_eq!((node.counters().wrong_format, node.core().steps()), (2, 0));
    assert!(node.bus().tx.is_empty());
    // Another node's FD frame is not this node's business: ignored as foreign, not refused.
    let rear = MotionFd::new(0, 0.1, 0.0).emit(NodeId::REAR).0;
    let rear = AnyFrame::new_fd(FrameId::Motion(NodeId::REAR).raw(), &rear).unwrap();
    assert_eq!(
        node.handle_frame_as(&rear, FrameFormat::Fd).unwrap(),
        FrameOutcome::NotForUs
    );
    assert_eq!(node.counters().wrong_format, 2);
    // Classic frames still work.
    assert!(matches!(
        node.handle_frame(&motion_classic(0, 0.2, 0.0)).unwrap(),
        FrameOutcome::Answered(_)
    ));
}

#[test]
fn an_fd_node_serves_parameter_requests_on_fd_frames_and_refuses_classic_ones() {
    let mut node = node(FrameFormat::Fd);
    let bytes = ParamRequest {
        counter: AliveCounter::default(),
        command: Command::Get,
        param: ParamId::ExchangePeriodUs,
        value: ParamValue::Count(0),
        sequence: 7,
    }
    .emit(NodeId::FRONT);
    let classic = AnyFrame::of(FrameId::ParamRequest(NodeId::FRONT), &bytes);
    assert_eq!(
        node.handle_frame_as(&classic, FrameFormat::Classic)
            .unwrap(),
        FrameOutcome::Dropped(DropReason::WrongFormat)
    );
    let fd = classic.in_format(FrameFormat::Fd).unwrap();
    assert_eq!(
        node.handle_frame_as(&fd, FrameFormat::Fd).unwrap(),
        FrameOutcome::Parameter
    );
    let ack = node.bus().tx.last().copied().unwrap();
    let ack = ParamAck::parse(NodeId::FRONT, ack.bytes()).unwrap();
    assert_eq!((ack.sequence, ack.value), (7, ParamValue::Count(1000)));
    assert_eq!(node.counters().wrong_format, 1);
}

#[test]
fn a_resync_starts_a_new_fd_counter_sequence() {
    let mut node = node(FrameFormat::Fd);
    for step in 0..100 {
        answered_fd(
            node.handle_frame_as(&motion_fd(step, 0.1, 0.0), FrameFormat::Fd)
                .unwrap(),
        );
    }
    // Counter 0 after 99: a wrong sequence, until the host resyncs the node (between runs).
    assert_eq!(
        node.handle_frame_as(&motion_fd(0, 0.1, 0.0), FrameFormat::Fd)
            .unwrap(),
        FrameOutcome::Dropped(DropReason::WrongSequence)
    );
    let bytes = ParamRequest {
        counter: AliveCounter::default(),
        command: Command::Set,
        param: ParamId::Resync,
        value: ParamValue::Count(0),
        sequence: 1,
    }
    .emit(NodeId::FRONT);
    let resync = AnyFrame::new_fd(FrameId::ParamRequest(NodeId::FRONT).raw(), &bytes).unwrap();
    assert_eq!(
        node.handle_frame_as(&resync, FrameFormat::Fd).unwrap(),
        FrameOutcome::Parameter
    );
    assert_eq!(
        answered_fd(
            node.handle_frame_as(&motion_fd(0, 0.1, 0.0), FrameFormat::Fd)
                .unwrap()
        )
        .counter,
        0
    );
}
