//! Behaviour checks that run unchanged on the host and on an emulated Cortex-M4
//! (`firmware/qemu`), so that the two can be compared bit for bit: each check returns
//! whether it passed and a digest (FNV-1a) of every f32 and byte it computed.
//!
//! A crate of its own, so that the firmware library carries no test code; no allocation, no
//! std. `firmware/qemu` runs the checks on the target, `tests/on_the_host.rs` on the host.
#![cfg_attr(not(test), no_std)]

use damper_firmware::integrator::{DamperCore, MotionSample};
use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::xcp::map::{a2l_name, parameter_address, Measurement};
use damper_firmware::{DamperGeometry, ReliefTuning, Strut, StrutConfig, ValveDynamics};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::NodeState;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{Command, ParamId, ParamRequest, ParamValue};
use damper_protocol::{AliveCounter, CanFrame, FrameId, NodeId};
use embedded_can::Frame;

/// The outcome of one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// Whether every assertion of the check held.
    pub passed: bool,
    /// FNV-1a digest of everything the check computed.
    pub digest: u32,
}

/// A named check.
pub type Check = (&'static str, fn() -> Outcome);

/// Every check, in a fixed order.
pub const CHECKS: [Check; 10] = [
    ("paper_constants", paper_constants),
    ("constant_orifice_force", constant_orifice_force),
    ("relief_cap_holds", relief_cap_holds),
    ("valve_lag_and_hysteresis", valve_lag_and_hysteresis),
    ("integrator_trapezoid", integrator_trapezoid),
    ("motion_frame_answered", motion_frame_answered),
    ("corrupt_and_repeated_dropped", corrupt_and_repeated_dropped),
    ("failsafe_and_recovery", failsafe_and_recovery),
    ("live_tuning", live_tuning),
    ("xcp_session", xcp_session),
];

#[derive(Debug, Clone, Copy)]
struct Digest {
    hash: u32,
    passed: bool,
}

impl Digest {
    fn new() -> Self {
        Self {
            hash: 0x811c_9dc5,
            passed: true,
        }
    }
    fn bytes(&mut self, bytes: &[u8]) {
        for byte in bytes {
            self.hash = (self.hash ^ u32::from(*byte)).wrapping_mul(0x0100_0193);
        }
    }
    fn f32(&mut self, value: f32) {
        self.bytes(&value.to_bits().to_le_bytes());
    }
    fn check(&mut self, condition: bool) {
        self.passed &= condition;
    }
    fn outcome(self) -> Outcome {
        Outcome {
            passed: self.passed,
            digest: self.hash,
        }
    }
}

fn close(actual: f32, expected: f32, relative: f32) -> bool {
    ((actual - expected) / expected).abs() < relative
}

fn paper_constants() -> Outcome {
    let mut d = Digest::new();
    let g = DamperGeometry::PAPER;
    let tuning = ReliefTuning::PAPER;
    let values = [
        (g.orifice_coefficient(), 4.5828e6),
        (g.pressure_ratio(), 0.015624),
        (g.effective_area_m2(), 2.02878e-3),
        (g.gas_stiffness_at_rest_n_per_m(), 161.97),
        (tuning.relief_pressure_pa(1.0, 4000.0, &g), 1.21147e5),
        (tuning.relief_pressure_pa(1.0, 19960.0, &g), 6.04524e5),
        (tuning.relief_pressure_pa(1.0, 17550.0, &g), 5.31533e5),
    ];
    for (actual, expected) in values {
        d.f32(actual);
        d.check(close(actual, expected, 5e-5));
    }
    d.outcome()
}

fn sweep(strut: &Strut, d: &mut Digest) -> f32 {
    let mut largest = 0.0f32;
    for i in -200i16..=200 {
        let dz = f32::from(i) * 0.02;
        let z = f32::from(i) * 2.0e-4;
        let out = strut.evaluate_ideal(z, dz);
        d.f32(out.force_n);
        d.f32(out.slope_n_s_per_m);
        largest = largest.max((out.force_n - out.gas_force_n).abs());
    }
    largest
}

fn constant_orifice_force() -> Outcome {
    let mut d = Digest::new();
    match Strut::new(&StrutConfig::constant_orifice()) {
        Ok(strut) => {
            sweep(&strut, &mut d);
            let f = strut.evaluate_ideal(0.0, 0.1).force_n;
            d.check((f - 92.974).abs() < 0.01);
        }
        Err(_) => d.check(false),
    }
    d.outcome()
}

fn relief_cap_holds() -> Outcome {
    let mut d = Digest::new();
    match Strut::new(&StrutConfig::sequential(6.04524e5)) {
        Ok(strut) => {
            let largest = sweep(&strut, &mut d);
            d.check(largest <= strut.force_cap_n());
            d.check((strut.force_cap_n() - 1226.4).abs() < 0.1);
        }
        Err(_) => d.check(false),
    }
    d.outcome()
}

fn valve_lag_and_hysteresis() -> Outcome {
    let mut d = Digest::new();
    let config = StrutConfig {
        valve: ValveDynamics {
            time_constant_s: 0.005,
            reseat_ratio: 0.8,
        },
        ..StrutConfig::sequential(1.21147e5)
    };
    let Ok(mut core) = DamperCore::new(&config, 1.0e-3) else {
        d.check(false);
        return d.outcome();
    };
    let cap = core.strut().force_cap_n();
    let mut last = 0.0;
    for step in 0..60u16 {
        let dz = if step < 40 { 1.0 } else { 0.155 };
        let (out, _) = core.step(Some(MotionSample {
            relative_velocity_m_s: dz,
            relative_displacement_m: Some(0.0),
        }));
        d.f32(out.force_n);
        d.f32(core.valve().opening());
        if step == 0 {
            d.check(out.force_n > 2.0 * cap);
        }
        last = out.force_n;
        if step == 39 {
            // Open and held at the reseat pressure.
            d.check((out.force_n - 0.8 * cap).abs() < 5.0);
        }
    }
    // 0.155 m/s is below cracking (0.163 m/s) but above reseat (0.145 m/s): stays open.
    d.check(core.valve().is_open());
    d.f32(last);
    d.outcome()
}

fn integrator_trapezoid() -> Outcome {
    let mut d = Digest::new();
    let Ok(mut core) = DamperCore::new(&StrutConfig::constant_orifice(), 1.0e-3) else {
        d.check(false);
        return d.outcome();
    };
    core.step(Some(MotionSample {
        relative_velocity_m_s: 0.0,
        relative_displacement_m: Some(0.01),
    }));
    for step in 0..100u16 {
        let dz = f32::from(step) * 0.001;
        core.step(Some(MotionSample {
            relative_velocity_m_s: dz,
            relative_displacement_m: None,
        }));
        d.f32(core.relative_displacement_m());
    }
    // Z = 0.01 + sum over k of (dZ_(k-1) + dZ_k) T / 2 = 0.01 + 0.5e-6 (1 + 3 + ... + 197).
    d.check((core.relative_displacement_m() - 0.014_900_5).abs() < 1e-6);
    core.step(None);
    d.f32(core.relative_displacement_m());
    d.outcome()
}

/// A mock CAN port: remembers the last two frames transmitted and how many.
#[derive(Debug, Default)]
pub struct TestBus {
    /// The last frame transmitted.
    pub last: Option<CanFrame>,
    /// The frame transmitted before the last.
    pub previous: Option<CanFrame>,
    /// Frames transmitted.
    pub sent: u32,
}

impl embedded_can::nb::Can for TestBus {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        self.previous = self.last.replace(*frame);
        self.sent += 1;
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        Err(nb::Error::WouldBlock)
    }
}

/// The node the frame checks (and the cycle benchmark of `firmware/qemu`) run.
pub type TestNode = Node<TestBus, RecordingValve, RecordingPin>;

/// A front node on mock peripherals, started. Never inlined: the node is built and moved in
/// this function's frame, which is gone before the check that called it steps the node.
#[inline(never)]
pub fn test_node() -> Option<TestNode> {
    let mut node = Node::new(
        NodeConfig::paper(NodeId::FRONT),
        TestBus::default(),
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .ok()?;
    node.start().ok()?;
    Some(node)
}

/// A Motion frame for the front node at `step` (for the cycle benchmark).
pub fn motion_test_frame(step: u64, dz: f32, z: f32) -> CanFrame {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, z).emit(NodeId::FRONT);
    CanFrame::of(FrameId::Motion(NodeId::FRONT), &bytes)
}

/// Feeds one Motion frame to the node and returns the Force it answered, if any (with a DAQ
/// list of one ODT on the exchange event running, too).
pub fn exchange(node: &mut TestNode, step: u64, dz: f32, z: f32) -> Option<Force> {
    let (bytes, _) = Motion::new(AliveCounter::for_step(step), dz, z).emit(NodeId::FRONT);
    let before = node.bus().sent;
    node.handle_frame(&CanFrame::of(FrameId::Motion(NodeId::FRONT), &bytes))
        .ok()?;
    if node.bus().sent == before {
        return None;
    }
    // The Force, or the Force before the DAQ packet that followed it.
    let bus = node.bus();
    let force = FrameId::Force(NodeId::FRONT).raw();
    let sent = [bus.last, bus.previous]
        .into_iter()
        .flatten()
        .find(|f| f.raw_id() == force)?;
    Force::parse(NodeId::FRONT, sent.data()).ok()
}

fn digest_force(d: &mut Digest, force: &Option<Force>) {
    match force {
        Some(f) => {
            d.f32(f.force_n);
            d.f32(f.slope_n_s_per_m);
            d.f32(f.gas_force_n);
            d.bytes(&[
                u8::from(f.relief_open),
                u8::from(f.failsafe),
                u8::from(f.fault),
            ]);
        }
        None => d.bytes(&[0xff]),
    }
}

fn motion_frame_answered() -> Outcome {
    let mut d = Digest::new();
    // The node stays in its `Option`: one copy on the stack, not two.
    let mut built = test_node();
    let Some(node) = built.as_mut() else {
        d.check(false);
        return d.outcome();
    };
    for step in 0..50u16 {
        let dz = 0.04 * f32::from(step) - 1.0;
        let force = exchange(node, u64::from(step), dz, 0.001 * f32::from(step));
        d.check(force.is_some_and(|f| f.counter == AliveCounter::for_step(u64::from(step))));
        digest_force(&mut d, &force);
    }
    d.check(node.state() == NodeState::Run && node.core().steps() == 50);
    d.outcome()
}

fn corrupt_and_repeated_dropped() -> Outcome {
    let mut d = Digest::new();
    // The node stays in its `Option`: one copy on the stack, not two.
    let mut built = test_node();
    let Some(node) = built.as_mut() else {
        d.check(false);
        return d.outcome();
    };
    d.check(exchange(node, 0, 0.3, 0.0).is_some());
    d.check(exchange(node, 0, 0.3, 0.0).is_none());
    let (mut bytes, _) = Motion::new(AliveCounter::for_step(1), 0.3, 0.0).emit(NodeId::FRONT);
    if let Some(byte) = bytes.get_mut(4) {
        *byte ^= 0x01;
    }
    d.check(
        node.handle_frame(&CanFrame::of(FrameId::Motion(NodeId::FRONT), &bytes))
            .is_ok(),
    );
    let c = *node.counters();
    d.check(c.repeated == 1 && c.corrupt == 1 && c.answered == 1);
    d.bytes(&c.repeated.to_le_bytes());
    d.bytes(&c.corrupt.to_le_bytes());
    d.outcome()
}

fn failsafe_and_recovery() -> Outcome {
    let mut d = Digest::new();
    // The node stays in its `Option`: one copy on the stack, not two.
    let mut built = test_node();
    let Some(node) = built.as_mut() else {
        d.check(false);
        return d.outcome();
    };
    exchange(node, 0, 1.0, 0.0);
    for _ in 0..11 {
        let _ = node.tick();
    }
    d.check(node.state() == NodeState::Failsafe && node.valve().duty == 1000);
    for step in 20..23u64 {
        let force = exchange(node, step, 1.0, 0.0);
        digest_force(&mut d, &force);
        d.check(force.is_some_and(|f| f.failsafe == (step < 22)));
    }
    d.check(node.state() == NodeState::Run);
    d.outcome()
}

fn live_tuning() -> Outcome {
    let mut d = Digest::new();
    // The node stays in its `Option`: one copy on the stack, not two.
    let mut built = test_node();
    let Some(node) = built.as_mut() else {
        d.check(false);
        return d.outcome();
    };
    let before = exchange(node, 0, 2.0, 0.0);
    let request = ParamRequest {
        counter: AliveCounter::default(),
        command: Command::Set,
        param: ParamId::TuningFactor,
        value: ParamValue::Float(1.5),
        sequence: 1,
    }
    .emit(NodeId::FRONT);
    d.check(
        node.handle_frame(&CanFrame::of(
            FrameId::ParamRequest(NodeId::FRONT),
            &request,
        ))
        .is_ok(),
    );
    let after = exchange(node, 1, 2.0, 0.0);
    digest_force(&mut d, &before);
    digest_force(&mut d, &after);
    if let (Some(b), Some(a)) = (before, after) {
        let ratio = (a.force_n - a.gas_force_n) / (b.force_n - b.gas_force_n);
        d.check((ratio - 1.5).abs() < 1e-3);
    } else {
        d.check(false);
    }
    d.outcome()
}

/// Sends an XCP command to the front node: the bytes of its one response, if it sent one.
fn xcp(node: &mut TestNode, command: &[u8]) -> Option<[u8; 8]> {
    let frame = CanFrame::new_standard(FrameId::XcpCommand(NodeId::FRONT).raw(), command)?;
    let before = node.bus().sent;
    node.handle_frame(&frame).ok()?;
    let last = node.bus().last.filter(|_| node.bus().sent == before + 1)?;
    if last.raw_id() != FrameId::XcpResponse(NodeId::FRONT).raw() {
        return None;
    }
    let mut bytes = [0u8; 8];
    for (slot, byte) in bytes.iter_mut().zip(last.data()) {
        *slot = *byte;
    }
    Some(bytes)
}

/// The positive response to `command` (its bytes after the PID), recorded in the digest.
fn xcp_ok(d: &mut Digest, node: &mut TestNode, command: &[u8]) -> [u8; 8] {
    let response = xcp(node, command).unwrap_or([0xFE; 8]);
    d.bytes(&response);
    d.check(response[0] == 0xFF);
    response
}

fn address_command(code: u8, count: u8, address: u32) -> [u8; 8] {
    let a = address.to_le_bytes();
    [code, count, 0, 0, a[0], a[1], a[2], a[3]]
}

/// One XCP session through the node on the mock bus: CONNECT, GET_ID and its name, an
/// upload and a download of the relief pressure, a refused download, DAQ of the force on the
/// exchange event (each packet right after its Force frame, with its force), DISCONNECT.
fn xcp_session() -> Outcome {
    let mut d = Digest::new();
    // The node stays in its `Option`: one copy on the stack, not two.
    let mut built = test_node();
    let Some(node) = built.as_mut() else {
        d.check(false);
        return d.outcome();
    };
    let connect = xcp_ok(&mut d, node, &[0xFF, 0]);
    d.check(connect == [0xFF, 0x05, 0x80, 8, 8, 0, 1, 1]);
    let id = xcp_ok(&mut d, node, &[0xFA, 1]);
    d.check(id[4] == 15);
    let name = a2l_name(NodeId::FRONT).as_bytes();
    for chunk in name.chunks(7) {
        let count = chunk.len() as u8;
        let r = xcp_ok(&mut d, node, &[0xF5, count]);
        d.check(r.get(1..=chunk.len()) == Some(chunk));
    }
    let relief = parameter_address(ParamId::ReliefPressurePa);
    let r = xcp_ok(&mut d, node, &address_command(0xF4, 4, relief));
    let pressure = f32::from_le_bytes([r[1], r[2], r[3], r[4]]);
    d.check(pressure == node.config().strut.relief_pressure_pa);
    xcp_ok(&mut d, node, &address_command(0xF6, 0, relief));
    let lower = (0.5 * pressure).to_le_bytes();
    xcp_ok(
        &mut d,
        node,
        &[0xF0, 4, lower[0], lower[1], lower[2], lower[3]],
    );
    let cap = node.core().strut().force_cap_n();
    xcp_ok(&mut d, node, &address_command(0xF6, 0, relief));
    let refused = xcp(node, &[0xF0, 4, 0, 0, 0x80, 0xBF]);
    d.check(refused.is_some_and(|r| r[..2] == [0xFE, 0x22]));
    d.check(node.config().strut.relief_pressure_pa == 0.5 * pressure);
    let force = Measurement::ForceN.address().to_le_bytes();
    for command in [
        &[0xD6][..],
        &[0xD5, 0, 1, 0],
        &[0xD4, 0, 0, 0, 1],
        &[0xD3, 0, 0, 0, 0, 1],
        &[0xE2, 0, 0, 0, 0, 0],
        &[0xE1, 0xFF, 4, 0, force[0], force[1], force[2], force[3]],
        &[0xE0, 0, 0, 0, 0, 0, 1, 0],
        &[0xDE, 1, 0, 0],
    ] {
        xcp_ok(&mut d, node, command);
    }
    for step in 0..20u64 {
        let sent = exchange(node, step, 3.0, 0.0);
        digest_force(&mut d, &sent);
        let (previous, last) = (node.bus().previous, node.bus().last);
        let daq = last.filter(|f| f.raw_id() == FrameId::XcpResponse(NodeId::FRONT).raw());
        let answer = previous.and_then(|f| Force::parse(NodeId::FRONT, f.data()).ok());
        let sampled = daq
            .filter(|f| f.data().len() == 5)
            .and_then(|f| <[u8; 4]>::try_from(f.data().get(1..5)?).ok())
            .map(f32::from_le_bytes);
        match (sampled, answer, sent) {
            (Some(sampled), Some(answer), Some(sent)) => {
                d.f32(sampled);
                d.check(answer == sent && (sampled - sent.force_n).abs() <= 0.005);
                d.check((sent.force_n - sent.gas_force_n - cap).abs() < 1.0);
            }
            _ => d.check(false),
        }
    }
    xcp_ok(&mut d, node, &[0xFE]);
    let after = exchange(node, 20, 3.0, 0.0);
    d.check(after.is_some() && xcp(node, &[0xFD]).is_none());
    d.outcome()
}
