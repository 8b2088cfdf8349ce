//! A whole XCP session through a node, frames in and out on a mock bus: the node's XCP
//! command id reaches its slave, responses and DAQ packets leave on its XCP response id;
//! uploads read what `ParamRequest` get reads, calibration writes meet the `ParamRequest`
//! gate, and DAQ on the "exchange" event follows every Force frame with that exchange's values.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use damper_firmware::node::{DropReason, FrameOutcome, Node};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::xcp::map::{a2l_name, parameter_address, Measurement};
use damper_protocol::fd::any::{AnyFrame, FrameFormat};
use damper_protocol::fd::e2e::counter_for_step;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::frame::CanFdFrame;
use damper_protocol::fd::motion::MotionFd;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{
    Command, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, FrameId, NodeId};
use support::{front_node_on as node, AnyPort};

type XcpNode = Node<AnyPort, RecordingValve, RecordingPin>;

const FORCE_ID: u16 = 0x180;
const XCP_RESPONSE_ID: u16 = 0x280;
const OK: u8 = 0xFF;
const ERR: u8 = 0xFE;
const ERR_OUT_OF_RANGE: u8 = 0x22;
const ERR_WRITE_PROTECTED: u8 = 0x23;

fn format_of(node: &XcpNode) -> FrameFormat {
    node.config().format
}

/// The Motion of `step` in the node's frame set.
fn motion(node: &XcpNode, step: u64, dz: f32, z: f32) -> AnyFrame {
    let id = FrameId::Motion(NodeId::FRONT).raw();
    match format_of(node) {
        FrameFormat::Classic => {
            let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, z).emit(NodeId::FRONT);
            AnyFrame::new_standard(id, &bytes).unwrap()
        }
        FrameFormat::Fd => {
            let (bytes, _) = MotionFd::new(counter_for_step(step), dz, z).emit(NodeId::FRONT);
            AnyFrame::new_fd(id, &bytes).unwrap()
        }
    }
}

/// An XCP command frame for `target` in `format` (FD frames padded to an FD length).
fn command_frame(format: FrameFormat, target: NodeId, bytes: &[u8]) -> AnyFrame {
    let id = FrameId::XcpCommand(target).raw();
    match format {
        FrameFormat::Classic => AnyFrame::new_standard(id, bytes).unwrap(),
        FrameFormat::Fd => AnyFrame::Fd(CanFdFrame::padded(id, bytes).unwrap()),
    }
}

/// The frames the node sent on `id` since the bus was last cleared.
fn sent_on(node: &mut XcpNode, id: u16) -> Vec<Vec<u8>> {
    let tx = &node.bus().tx;
    tx.iter()
        .filter(|f| f.raw_id() == id)
        .map(|f| f.bytes().to_vec())
        .collect()
}

/// Sends one XCP command; its response (`None`: the slave stayed silent).
fn try_xcp(node: &mut XcpNode, bytes: &[u8]) -> Option<Vec<u8>> {
    node.bus().tx.clear();
    let frame = command_frame(format_of(node), NodeId::FRONT, bytes);
    assert_eq!(
        node.handle_frame_as(&frame, format_of(node)),
        Ok(FrameOutcome::Xcp)
    );
    let mut responses = sent_on(node, XCP_RESPONSE_ID);
    assert!(responses.len() <= 1, "{responses:02x?}");
    assert_eq!(node.bus().tx.len(), responses.len(), "only XCP frames");
    responses.pop()
}

fn xcp(node: &mut XcpNode, bytes: &[u8]) -> Vec<u8> {
    try_xcp(node, bytes).unwrap_or_else(|| panic!("no response to {bytes:02x?}"))
}

fn connected(format: FrameFormat) -> XcpNode {
    let mut node = node(format);
    assert_eq!(xcp(&mut node, &[0xFF, 0])[0], OK);
    node
}

fn set_mta(node: &mut XcpNode, address: u32) {
    let a = address.to_le_bytes();
    assert_eq!(xcp(node, &[0xF6, 0, 0, 0, a[0], a[1], a[2], a[3]]), [OK]);
}

fn download_word(node: &mut XcpNode, address: u32, raw: u32) -> Vec<u8> {
    set_mta(node, address);
    let v = raw.to_le_bytes();
    xcp(node, &[0xF0, 4, v[0], v[1], v[2], v[3]])
}

fn upload_word(node: &mut XcpNode, address: u32) -> u32 {
    let a = address.to_le_bytes();
    let r = xcp(node, &[0xF4, 4, 0, 0, a[0], a[1], a[2], a[3]]);
    assert_eq!(r[0], OK, "{r:02x?}");
    u32::from_le_bytes([r[1], r[2], r[3], r[4]])
}

fn param_request(
    node: &mut XcpNode,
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
    node.bus().tx.clear();
    let frame = AnyFrame::new_of(
        format_of(node),
        FrameId::ParamRequest(NodeId::FRONT).raw(),
        &bytes,
    )
    .unwrap();
    let format = format_of(node);
    assert_eq!(
        node.handle_frame_as(&frame, format),
        Ok(FrameOutcome::Parameter)
    );
    let ack = node.bus().tx.pop().unwrap();
    ParamAck::parse(NodeId::FRONT, ack.bytes()).unwrap()
}

fn raw(value: ParamValue) -> u32 {
    match value {
        ParamValue::Float(v) => v.to_bits(),
        ParamValue::Count(n) => n,
    }
}

/// What the node answered a Motion with: (force, gas force) of its Force frame.
fn exchange(node: &mut XcpNode, step: u64, dz: f32) -> (f32, f32) {
    node.bus().tx.clear();
    let frame = motion(node, step, dz, 0.01);
    let format = format_of(node);
    match node.handle_frame_as(&frame, format).unwrap() {
        FrameOutcome::Answered(f) => (f.force_n, f.gas_force_n),
        FrameOutcome::AnsweredFd(f) => (f.force_n, f.gas_force_n),
        other => panic!("not answered: {other:?}"),
    }
}

#[test]
fn a_session_connects_identifies_and_uploads_every_characteristic_as_a_parameter_get() {
    let mut node = node(FrameFormat::Classic);
    assert_eq!(try_xcp(&mut node, &[0xFD]), None, "silent before CONNECT");
    assert_eq!(
        xcp(&mut node, &[0xFF, 0]),
        [OK, 0x05, 0x80, 8, 8, 0, 0x01, 0x01]
    );
    let id = xcp(&mut node, &[0xFA, 1]);
    assert_eq!(id[..4], [OK, 0, 0, 0]);
    let length = u32::from_le_bytes([id[4], id[5], id[6], id[7]]) as usize;
    let mut name = Vec::new();
    while name.len() < length {
        let chunk = (length - name.len()).min(7) as u8;
        let r = xcp(&mut node, &[0xF5, chunk]);
        assert_eq!(r[0], OK);
        name.extend_from_slice(&r[1..]);
    }
    assert_eq!(name, a2l_name(NodeId::FRONT).as_bytes());
    for step in 0..20 {
        exchange(&mut node, step, 0.1 * step as f32);
    }
    for param in ParamId::ALL {
        let ack = param_request(&mut node, Command::Get, param, ParamValue::Count(0));
        assert_eq!(
            upload_word(&mut node, parameter_address(param)),
            raw(ack.value),
            "{param:?}"
        );
    }
    assert_eq!(upload_word(&mut node, Measurement::Answered.address()), 20);
    assert_eq!(upload_word(&mut node, Measurement::State.address()), 1);
}

#[test]
fn a_downloaded_relief_pressure_caps_the_next_force() {
    let mut node = connected(FrameFormat::Classic);
    let (before, gas) = exchange(&mut node, 0, 3.0);
    let old_cap = f32::from_bits(upload_word(
        &mut node,
        parameter_address(ParamId::ForceCapN),
    ));
    assert!(
        (before - gas - old_cap).abs() < 1.0,
        "{before} {gas} {old_cap}"
    );
    let pressure = f32::from_bits(upload_word(
        &mut node,
        parameter_address(ParamId::ReliefPressurePa),
    ));
    let lower = 0.5 * pressure;
    assert_eq!(
        download_word(
            &mut node,
            parameter_address(ParamId::ReliefPressurePa),
            lower.to_bits()
        ),
        [OK]
    );
    let new_cap = f32::from_bits(upload_word(
        &mut node,
        parameter_address(ParamId::ForceCapN),
    ));
    assert!(
        (new_cap - 0.5 * old_cap).abs() < 0.01 * old_cap,
        "{new_cap} {old_cap}"
    );
    let (after, gas) = exchange(&mut node, 1, 3.0);
    assert!(
        (after - gas - new_cap).abs() < 1.0,
        "{after} {gas} {new_cap}"
    );
    let ack = param_request(
        &mut node,
        Command::Get,
        ParamId::ReliefPressurePa,
        ParamValue::Count(0),
    );
    assert_eq!(ack.value, ParamValue::Float(lower));
}

#[test]
fn a_refused_value_is_err_out_of_range_and_changes_nothing() {
    let mut node = connected(FrameFormat::Classic);
    exchange(&mut node, 0, 0.5);
    let config = *node.config();
    for (param, value) in [
        (ParamId::ReliefPressurePa, -1.0f32),
        (ParamId::ReliefPressurePa, f32::NAN),
        (ParamId::ValveReseatRatio, 1.5),
        (ParamId::ValveTimeConstantS, 11.0),
    ] {
        assert_eq!(
            download_word(&mut node, parameter_address(param), value.to_bits()),
            [ERR, ERR_OUT_OF_RANGE],
            "{param:?} = {value}"
        );
    }
    assert_eq!(
        download_word(&mut node, parameter_address(ParamId::WatchdogPeriods), 0),
        [ERR, ERR_OUT_OF_RANGE]
    );
    assert_eq!(
        download_word(
            &mut node,
            parameter_address(ParamId::ForceCapN),
            1.0f32.to_bits()
        ),
        [ERR, ERR_WRITE_PROTECTED]
    );
    assert_eq!(
        download_word(&mut node, Measurement::ForceN.address(), 0),
        [ERR, ERR_WRITE_PROTECTED]
    );
    assert_eq!(*node.config(), config);
    // Every value the gate refused; a measurement's word never reaches the gate.
    assert_eq!(node.counters().rejected_params, 6);
}

/// A value's XCP answer against the `ParamRequest` set's acknowledge, on two fresh nodes.
#[test]
fn a_calibration_write_meets_the_same_gate_as_a_parameter_request() {
    let floats = [
        -1.0f32,
        0.0,
        1e-45,
        0.5,
        1.0,
        1.0001,
        9.99,
        10.0,
        10.01,
        2.5e6,
        f32::NAN,
    ];
    let counts = [0u32, 1, 60_000, 60_001, u32::MAX];
    let values: Vec<u32> = floats.iter().map(|f| f.to_bits()).chain(counts).collect();
    for param in ParamId::ALL {
        for &value in &values {
            let mut by_request = node(FrameFormat::Classic);
            let typed = if param.is_count() {
                ParamValue::Count(value)
            } else {
                ParamValue::Float(f32::from_bits(value))
            };
            let ack = param_request(&mut by_request, Command::Set, param, typed);
            let mut by_xcp = connected(FrameFormat::Classic);
            let response = download_word(&mut by_xcp, parameter_address(param), value);
            let want = match ack.result {
                Ok(()) => vec![OK],
                Err(RejectReason::ReadOnly) => vec![ERR, ERR_WRITE_PROTECTED],
                Err(_) => vec![ERR, ERR_OUT_OF_RANGE],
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

/// Configures DAQ list 0 on the exchange event: force and valve opening, in one ODT where a
/// packet holds both (FD), else one ODT each (classic: 7 data bytes per packet).
fn start_daq_of_force_and_opening(node: &mut XcpNode) -> usize {
    let force = Measurement::ForceN.address().to_le_bytes();
    let opening = Measurement::ValveOpening.address().to_le_bytes();
    let entry = |a: [u8; 4]| vec![0xE1, 0xFF, 4, 0, a[0], a[1], a[2], a[3]];
    let odts: u8 = match format_of(node) {
        FrameFormat::Classic => 2,
        FrameFormat::Fd => 1,
    };
    let mut commands = vec![vec![0xD6], vec![0xD5, 0, 1, 0], vec![0xD4, 0, 0, 0, odts]];
    if odts == 2 {
        commands.extend([
            vec![0xD3, 0, 0, 0, 0, 1],
            vec![0xD3, 0, 0, 0, 1, 1],
            vec![0xE2, 0, 0, 0, 0, 0],
            entry(force),
            vec![0xE2, 0, 0, 0, 1, 0],
            entry(opening),
        ]);
    } else {
        commands.extend([
            vec![0xD3, 0, 0, 0, 0, 2],
            vec![0xE2, 0, 0, 0, 0, 0],
            entry(force),
            entry(opening),
        ]);
    }
    commands.push(vec![0xE0, 0, 0, 0, 0, 0, 1, 0]);
    for command in &commands {
        assert_eq!(xcp(node, command), [OK], "{command:02x?}");
    }
    assert_eq!(xcp(node, &[0xDE, 1, 0, 0]), [OK, 0]);
    usize::from(odts)
}

/// The f32s of a run of DAQ packets (PID first, then the entries' bytes).
fn daq_values(packets: &[Vec<u8>]) -> Vec<f32> {
    packets
        .iter()
        .flat_map(|p| {
            p[1..]
                .chunks_exact(4)
                .map(|w| f32::from_le_bytes([w[0], w[1], w[2], w[3]]))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The drive of exchange `k`: through the relief valve's range, with 12 silent periods at
/// k = 1000 that trip the watchdog (failsafe, then recovery).
fn drive(k: u64) -> (f32, f32) {
    let phase = k as f32 * core::f32::consts::TAU / 250.0;
    (1.6 * phase.sin(), 0.02 * phase.cos())
}

fn daq_follows_every_force_frame(format: FrameFormat) {
    let mut node = connected(format);
    let odts = start_daq_of_force_and_opening(&mut node);
    let mut samples = 0;
    for k in 0..2000u64 {
        if k == 1000 {
            for _ in 0..12 {
                node.tick().unwrap();
            }
        }
        node.bus().tx.clear();
        let (dz, z) = drive(k);
        let frame = motion(&node, k, dz, z);
        node.handle_frame_as(&frame, format).unwrap();
        let sent: Vec<AnyFrame> = node.bus().tx.clone();
        assert_eq!(sent[0].raw_id(), FORCE_ID, "the Force goes first");
        assert!(sent[1..].iter().all(|f| f.raw_id() == XCP_RESPONSE_ID));
        let packets: Vec<Vec<u8>> = sent[1..].iter().map(|f| f.bytes().to_vec()).collect();
        assert_eq!(packets.len(), odts, "exchange {k}: one packet per ODT");
        let pids: Vec<u8> = packets.iter().map(|p| p[0]).collect();
        assert_eq!(pids, (0..odts as u8).collect::<Vec<_>>());
        let values = daq_values(&packets);
        let (force, opening) = (values[0], values[1]);
        match format {
            FrameFormat::Fd => {
                let sent = ForceFd::parse(NodeId::FRONT, sent[0].bytes()).unwrap();
                assert_eq!(force.to_bits(), sent.force_n.to_bits(), "exchange {k}");
                assert_eq!(
                    opening.to_bits(),
                    sent.valve_opening.to_bits(),
                    "exchange {k}"
                );
            }
            FrameFormat::Classic => {
                // The classic Force carries the force in 0.01 N: the DAQ value, sent in a
                // Force frame, gives the same bytes. The opening is the actuator's duty.
                let sent = Force::parse(NodeId::FRONT, sent[0].bytes()).unwrap();
                let (again, _) = Force {
                    force_n: force,
                    ..sent
                }
                .emit(NodeId::FRONT);
                assert_eq!(again[2..5], node.bus().tx[0].bytes()[2..5], "exchange {k}");
                let duty = (opening * 1000.0 + 0.5) as u16;
                assert_eq!(duty, node.valve().duty, "exchange {k}");
            }
        }
        samples += 1;
        node.tick().unwrap();
    }
    assert_eq!(samples, 2000);
    assert_eq!(node.counters().answered, 2000);
    assert_eq!(node.counters().watchdog_trips, 1);
    assert_eq!(node.counters().xcp_dropped, 0);
}

#[test]
fn daq_on_the_exchange_event_equals_every_classic_force_frame() {
    daq_follows_every_force_frame(FrameFormat::Classic);
}

#[test]
fn daq_on_the_exchange_event_equals_every_fd_force_frame() {
    daq_follows_every_force_frame(FrameFormat::Fd);
}

#[test]
fn an_fd_node_announces_and_carries_64_byte_packets() {
    let mut node = node(FrameFormat::Fd);
    assert_eq!(
        xcp(&mut node, &[0xFF, 0]),
        [OK, 0x05, 0x80, 64, 64, 0, 0x01, 0x01]
    );
    xcp(&mut node, &[0xFA, 1]);
    // 15 name bytes in one response of 16: an FD length, no padding needed.
    let r = xcp(&mut node, &[0xF5, 15]);
    assert_eq!(&r[1..], a2l_name(NodeId::FRONT).as_bytes());
    // 40 bytes of the parameter block: a response of 41, sent padded to 48.
    set_mta(&mut node, parameter_address(ParamId::Mode));
    let r = xcp(&mut node, &[0xF5, 40]);
    assert_eq!(r.len(), 48);
    assert_eq!(r[0], OK);
    assert!(r[41..].iter().all(|b| *b == 0));
}

#[test]
fn disconnect_mid_daq_stops_it_and_the_exchange_goes_on_as_without_xcp() {
    let mut quiet = node(FrameFormat::Classic);
    let mut busy = connected(FrameFormat::Classic);
    quiet.bus().tx.clear();
    let odts = start_daq_of_force_and_opening(&mut busy);
    for k in 0..40u64 {
        if k == 20 {
            assert_eq!(xcp(&mut busy, &[0xFE]), [OK]);
            assert!(!busy.xcp().connected() && !busy.xcp().daq_running());
            assert_eq!(try_xcp(&mut busy, &[0xFD]), None, "silent again");
        }
        let (dz, z) = drive(k * 7);
        busy.bus().tx.clear();
        quiet.bus().tx.clear();
        for n in [&mut quiet, &mut busy] {
            let frame = motion(n, k, dz, z);
            n.handle_frame_as(&frame, FrameFormat::Classic).unwrap();
            n.tick().unwrap();
        }
        let daq = sent_on(&mut busy, XCP_RESPONSE_ID).len();
        assert_eq!(daq, if k < 20 { odts } else { 0 }, "exchange {k}");
        assert_eq!(sent_on(&mut busy, FORCE_ID), sent_on(&mut quiet, FORCE_ID));
    }
    assert_eq!(xcp(&mut busy, &[0xFF, 0])[0], OK);
    assert_eq!(xcp(&mut busy, &[0xFD]), [OK, 0, 0, 0, 0, 0], "DAQ freed");
}

#[test]
fn a_full_transmit_queue_counts_each_refused_packet_and_the_exchange_goes_on() {
    let mut node = connected(FrameFormat::Classic);
    let odts = start_daq_of_force_and_opening(&mut node);
    node.bus().refused_id = Some(XCP_RESPONSE_ID);
    for k in 0..10u64 {
        let (force, _) = exchange(&mut node, k, 0.5);
        assert!(force > 0.0);
        assert_eq!(sent_on(&mut node, FORCE_ID).len(), 1);
        assert!(sent_on(&mut node, XCP_RESPONSE_ID).is_empty());
    }
    assert_eq!(node.counters().answered, 10);
    assert_eq!(node.counters().xcp_dropped, 10 * odts as u32);
    assert_eq!(node.counters().transmit_dropped, 10 * odts as u32);
    // A refused response is counted too; the next command is served as usual.
    node.bus().tx.clear();
    let frame = command_frame(FrameFormat::Classic, NodeId::FRONT, &[0xFD]);
    assert_eq!(node.handle_frame(&frame), Ok(FrameOutcome::Xcp));
    assert_eq!(node.counters().xcp_dropped, 10 * odts as u32 + 1);
    node.bus().refused_id = None;
    assert_eq!(xcp(&mut node, &[0xFD]), [OK, 0x40, 0, 0, 0, 0]);
}

#[test]
fn another_nodes_xcp_command_is_not_ours_and_the_other_format_is_refused() {
    let mut node = node(FrameFormat::Classic);
    let rear = command_frame(FrameFormat::Classic, NodeId::REAR, &[0xFF, 0]);
    assert_eq!(node.handle_frame(&rear), Ok(FrameOutcome::NotForUs));
    assert_eq!(node.counters().foreign_frames, 1);
    let fd = command_frame(FrameFormat::Fd, NodeId::FRONT, &[0xFF, 0]);
    assert_eq!(
        node.handle_frame_as(&fd, FrameFormat::Fd),
        Ok(FrameOutcome::Dropped(DropReason::WrongFormat))
    );
    assert!(node.bus().tx.is_empty());
    assert!(!node.xcp().connected());
}

#[test]
fn a_tick_list_samples_once_per_tick_after_the_heartbeat() {
    let mut node = connected(FrameFormat::Classic);
    let state = Measurement::State.address().to_le_bytes();
    for command in [
        vec![0xD6],
        vec![0xD5, 0, 1, 0],
        vec![0xD4, 0, 0, 0, 1],
        vec![0xD3, 0, 0, 0, 0, 1],
        vec![0xE2, 0, 0, 0, 0, 0],
        vec![0xE1, 0xFF, 4, 0, state[0], state[1], state[2], state[3]],
        vec![0xE0, 0, 0, 0, 1, 0, 1, 0],
    ] {
        assert_eq!(xcp(&mut node, &command), [OK]);
    }
    assert_eq!(xcp(&mut node, &[0xDE, 1, 0, 0]), [OK, 0]);
    node.bus().tx.clear();
    exchange(&mut node, 0, 0.2);
    assert!(
        sent_on(&mut node, XCP_RESPONSE_ID).is_empty(),
        "not on the exchange"
    );
    for _ in 0..100 {
        node.tick().unwrap();
    }
    let ids: Vec<u16> = node.bus().tx.iter().map(AnyFrame::raw_id).collect();
    assert_eq!(ids.iter().filter(|id| **id == XCP_RESPONSE_ID).count(), 100);
    let heartbeat = ids.iter().position(|id| *id == 0x700).unwrap();
    assert_eq!(ids[heartbeat + 1], XCP_RESPONSE_ID);
    assert_eq!(sent_on(&mut node, XCP_RESPONSE_ID)[0], [0, 1, 0, 0, 0]);
}
