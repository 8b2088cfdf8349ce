//! The node behind the XCP engine: calibration writes meet the `ParamRequest` gate, uploads
//! read what `ParamRequest` get reads, and XCP traffic leaves the exchange alone.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use damper_firmware::node::{FrameOutcome, Node};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::xcp::map::{a2l_name, parameter_address, Measurement};
use damper_firmware::xcp::XcpSlave;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, CanFrame, FrameId, NodeId};
use embedded_can::{Frame, StandardId};
use proptest::prelude::*;

mod support;

use support::{front_node as node, RecordingBus};

type TestNode = Node<RecordingBus, RecordingValve, RecordingPin>;

fn frame(id: FrameId, bytes: &[u8]) -> CanFrame {
    CanFrame::new(StandardId::new(id.raw()).unwrap(), bytes).unwrap()
}

fn motion(step: u64, dz: f32) -> CanFrame {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, 0.01).emit(NodeId::FRONT);
    frame(FrameId::Motion(NodeId::FRONT), &bytes)
}

fn param_request(
    node: &mut TestNode,
    command: Command,
    param: ParamId,
    value: ParamValue,
) -> ParamAck {
    let bytes = ParamRequest {
        counter: AliveCounter::default(),
        command,
        param,
        value,
        sequence: 1,
    }
    .emit(NodeId::FRONT);
    let outcome = node
        .handle_frame(&frame(FrameId::ParamRequest(NodeId::FRONT), &bytes))
        .unwrap();
    assert_eq!(outcome, FrameOutcome::Parameter);
    let ack = node.bus().tx.pop().unwrap();
    ParamAck::parse(NodeId::FRONT, ack.data()).unwrap()
}

fn xcp(slave: &mut XcpSlave, node: &mut TestNode, command: &[u8]) -> Vec<u8> {
    slave.handle(command, node).unwrap().to_vec()
}

fn connected() -> XcpSlave {
    let mut slave = XcpSlave::new(8, a2l_name(NodeId::FRONT));
    let mut probe = node();
    assert_eq!(xcp(&mut slave, &mut probe, &[0xFF, 0])[0], 0xFF);
    slave
}

fn download(slave: &mut XcpSlave, node: &mut TestNode, address: u32, raw: u32) -> Vec<u8> {
    let a = address.to_le_bytes();
    assert_eq!(
        xcp(slave, node, &[0xF6, 0, 0, 0, a[0], a[1], a[2], a[3]]),
        [0xFF]
    );
    let v = raw.to_le_bytes();
    xcp(slave, node, &[0xF0, 4, v[0], v[1], v[2], v[3]])
}

fn upload_word(slave: &mut XcpSlave, node: &mut TestNode, address: u32) -> u32 {
    let a = address.to_le_bytes();
    let r = xcp(slave, node, &[0xF4, 4, 0, 0, a[0], a[1], a[2], a[3]]);
    assert_eq!(r[0], 0xFF, "{r:02x?}");
    u32::from_le_bytes([r[1], r[2], r[3], r[4]])
}

fn raw(value: ParamValue) -> u32 {
    match value {
        ParamValue::Float(v) => v.to_bits(),
        ParamValue::Count(n) => n,
    }
}

fn xcp_code(reason: RejectReason) -> u8 {
    match reason {
        RejectReason::ReadOnly => 0x23,
        _ => 0x22,
    }
}

/// Values around every limit the gate has, and a few wild ones.
fn probe_values() -> Vec<u32> {
    let floats = [
        -1.0f32,
        0.0,
        1e-45,
        0.5,
        1.0,
        1.0001,
        2.0,
        9.99,
        10.0,
        10.01,
        1.0e6,
        2.5e6,
        3.0e38,
        f32::NAN,
        f32::INFINITY,
        -0.0,
    ];
    let counts = [0u32, 1, 2, 10, 60_000, 60_001, u32::MAX];
    floats.iter().map(|f| f.to_bits()).chain(counts).collect()
}

#[test]
fn a_calibration_write_meets_the_same_gate_as_a_parameter_request() {
    for param in ParamId::ALL {
        for value in probe_values() {
            let mut by_request = node();
            let typed = if param.is_count() {
                ParamValue::Count(value)
            } else {
                ParamValue::Float(f32::from_bits(value))
            };
            let ack = param_request(&mut by_request, Command::Set, param, typed);
            let mut by_xcp = node();
            let mut slave = connected();
            let response = download(&mut slave, &mut by_xcp, parameter_address(param), value);
            let want = match ack.result {
                Ok(()) => vec![0xFF],
                Err(reason) => vec![0xFE, xcp_code(reason)],
            };
            assert_eq!(response, want, "{param:?} = {value:#x}");
            assert_eq!(
                by_xcp.config(),
                by_request.config(),
                "{param:?} = {value:#x}"
            );
            assert_eq!(
                by_xcp.counters().rejected_params,
                by_request.counters().rejected_params
            );
        }
    }
}

#[test]
fn an_upload_reads_what_a_parameter_get_reads() {
    let mut node = node();
    let mut slave = connected();
    node.handle_frame(&motion(0, 0.4)).unwrap();
    for param in ParamId::ALL {
        let ack = param_request(&mut node, Command::Get, param, ParamValue::Count(0));
        assert_eq!(
            upload_word(&mut slave, &mut node, parameter_address(param)),
            raw(ack.value),
            "{param:?}"
        );
    }
}

#[test]
fn measurements_are_those_of_the_last_exchange() {
    let mut node = node();
    let mut slave = connected();
    let mut sent = None;
    for step in 0..5 {
        if let FrameOutcome::Answered(force) = node
            .handle_frame(&motion(step, 0.3 + 0.4 * step as f32))
            .unwrap()
        {
            sent = Some(force);
        }
    }
    let sent = sent.unwrap();
    let force = f32::from_bits(upload_word(
        &mut slave,
        &mut node,
        Measurement::ForceN.address(),
    ));
    let gas = f32::from_bits(upload_word(
        &mut slave,
        &mut node,
        Measurement::GasForceN.address(),
    ));
    // The Force frame carries the force in steps of its scaling; the measurement is exact.
    assert!(
        (force - sent.force_n).abs() <= 0.5,
        "{force} vs {}",
        sent.force_n
    );
    assert!(
        (gas - sent.gas_force_n).abs() <= 0.5,
        "{gas} vs {}",
        sent.gas_force_n
    );
    let dz = f32::from_bits(upload_word(
        &mut slave,
        &mut node,
        Measurement::RelativeVelocityMPerS.address(),
    ));
    assert!((dz - 1.9).abs() < 1e-3, "{dz}");
    assert_eq!(
        upload_word(&mut slave, &mut node, Measurement::Answered.address()),
        5
    );
    assert_eq!(
        upload_word(&mut slave, &mut node, Measurement::State.address()),
        1
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Any XCP traffic short of a calibration write leaves the exchange bit for bit as it was.
    #[test]
    fn xcp_traffic_does_not_disturb_the_exchange(
        commands in proptest::collection::vec(
            (prop::sample::select(damper_firmware::xcp::packet::command::SERVED.to_vec()),
             proptest::collection::vec(any::<u8>(), 0..8)),
            0..40),
    ) {
        let mut quiet = node();
        let mut busy = node();
        let mut slave = connected();
        for (step, chunk) in commands.chunks(2).enumerate() {
            for (code, rest) in chunk {
                if *code == 0xF0 {
                    continue; // DOWNLOAD calibrates: that is meant to change the exchange.
                }
                let mut packet = vec![*code];
                packet.extend_from_slice(rest);
                packet.truncate(8);
                let _ = slave.handle(&packet, &mut busy);
                slave.on_event(0, &busy, |_| {});
            }
            let a = quiet.handle_frame(&motion(step as u64, 0.2 * step as f32)).unwrap();
            let b = busy.handle_frame(&motion(step as u64, 0.2 * step as f32)).unwrap();
            prop_assert_eq!(a, b);
        }
        prop_assert_eq!(quiet.config(), busy.config());
    }
}
