//! `protocol/damper.dbc` and the codec describe the same frames: every signal the DBC
//! defines, decoded from many encoded frames with the DBC's own bit positions, scale and
//! offset, equals what the codec reads. The parameter and heartbeat frames are checked with
//! `protocol/damper_fd.dbc` too, which carries them for an FD bus with the classic payload.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::collections::HashMap;

use can_dbc::{MessageId, MultiplexIndicator, SignalExtendedValueType, DBC};
use common::{decode, flag, node, parse, signal};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::{FaultCounters, Heartbeat, NodeState};
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{
    Command, DamperMode, ParamAck, ParamId, ParamRequest, ParamValue, RejectReason,
};
use damper_protocol::{AliveCounter, FrameId, NodeId};
use proptest::prelude::*;

fn dbc() -> DBC {
    parse("damper.dbc")
}

/// Both DBCs: the parameter and heartbeat frames are the same in each.
fn both_dbcs() -> [DBC; 2] {
    [parse("damper.dbc"), parse("damper_fd.dbc")]
}

/// The DBC's value of signal `name` is the codec's `expected`, to a millionth of it (at least
/// of 1: the DBC's factors are decimal, the codec's scaling is in f32).
fn assert_signal(values: &HashMap<String, f64>, name: &str, expected: f64) {
    let actual = signal(values, name);
    let tolerance = 1e-6 * expected.abs().max(1.0);
    assert!(
        (actual - expected).abs() <= tolerance,
        "{name}: DBC {actual} vs codec {expected}"
    );
}

#[test]
fn dbc_lists_every_frame_of_both_nodes() {
    let dbc = dbc();
    for n in [NodeId::FRONT, NodeId::REAR] {
        for id in [
            FrameId::Motion(n),
            FrameId::Force(n),
            FrameId::ParamRequest(n),
            FrameId::ParamAck(n),
            FrameId::Heartbeat(n),
        ] {
            assert!(
                dbc.messages()
                    .iter()
                    .any(|m| *m.message_id() == MessageId::Standard(id.raw())),
                "0x{:03X} missing",
                id.raw()
            );
        }
    }
    assert_eq!(dbc.messages().len(), 10);
}

/// The codes of a signal's value table, sorted.
fn value_table(dbc: &DBC, id: FrameId, signal: &str) -> Vec<u8> {
    let table = dbc
        .value_descriptions_for_signal(MessageId::Standard(id.raw()), signal)
        .unwrap_or_else(|| panic!("0x{:03X}: no value table for {signal}", id.raw()));
    let mut codes: Vec<u8> = table.iter().map(|d| *d.a() as u8).collect();
    codes.sort_unstable();
    codes
}

fn parameter_frames() -> Vec<FrameId> {
    [NodeId::FRONT, NodeId::REAR]
        .into_iter()
        .flat_map(|n| [FrameId::ParamRequest(n), FrameId::ParamAck(n)])
        .collect()
}

/// Every parameter frame's value table of `signal` holds exactly `codes`.
fn assert_parameter_frames_list(signal: &str, mut codes: Vec<u8>) {
    let dbc = dbc();
    codes.sort_unstable();
    for id in parameter_frames() {
        let listed = value_table(&dbc, id, signal);
        assert_eq!(listed, codes, "0x{:03X} {signal}", id.raw());
    }
}

#[test]
fn dbc_parameter_table_lists_exactly_the_parameter_codes() {
    assert_parameter_frames_list("Parameter", ParamId::ALL.map(ParamId::code).to_vec());
}

#[test]
fn dbc_mode_table_lists_exactly_the_mode_codes() {
    assert_parameter_frames_list("Mode", DamperMode::ALL.map(DamperMode::code).to_vec());
}

#[test]
fn dbc_has_one_value_signal_per_parameter_with_its_type() {
    let dbc = dbc();
    for id in parameter_frames() {
        let message = dbc
            .messages()
            .iter()
            .find(|m| *m.message_id() == MessageId::Standard(id.raw()))
            .unwrap();
        for param in ParamId::ALL {
            let mux = u64::from(param.code());
            let signal = message
                .signals()
                .iter()
                .find(|s| *s.multiplexer_indicator() == MultiplexIndicator::MultiplexedSignal(mux))
                .unwrap_or_else(|| panic!("0x{:03X}: no signal for {param:?} (m{mux})", id.raw()));
            let is_float = matches!(
                dbc.extended_value_type_for_signal(*message.message_id(), signal.name()),
                Some(SignalExtendedValueType::IEEEfloat32Bit)
            );
            assert_eq!(
                is_float,
                !param.is_count(),
                "0x{:03X} {}",
                id.raw(),
                signal.name()
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn motion_signals_agree(n in 0u8..2, counter in 0u8..15, dz in -100.0f32..100.0, z in -10.0f32..10.0) {
        let dbc = dbc();
        let (bytes, _) = Motion::new(AliveCounter::new(counter).unwrap(), dz, z).emit(node(n));
        let codec = Motion::parse(node(n), &bytes).unwrap();
        let values = decode(&dbc, FrameId::Motion(node(n)).raw(), &bytes);
        assert_signal(&values, "CRC", f64::from(bytes[0]));
        assert_signal(&values, "Counter", f64::from(codec.counter.value()));
        assert_signal(&values, "Saturated", flag(codec.saturated));
        assert_signal(&values, "Invalid", flag(codec.invalid));
        assert_signal(&values, "RelativeVelocity", f64::from(codec.relative_velocity_m_s));
        assert_signal(&values, "RelativeDisplacement", f64::from(codec.relative_displacement_m));
    }

    #[test]
    fn force_signals_agree(
        n in 0u8..2, counter in 0u8..15, force in -9.0e4f32..9.0e4, slope in 0.0f32..1.4e5,
        gas in -200.0f32..200.0, relief_open: bool, failsafe: bool, fault: bool,
    ) {
        let dbc = dbc();
        let sent = Force {
            counter: AliveCounter::new(counter).unwrap(),
            force_n: force,
            slope_n_s_per_m: slope,
            gas_force_n: gas,
            relief_open,
            failsafe,
            fault,
            saturated: false,
        };
        let (bytes, _) = sent.emit(node(n));
        let codec = Force::parse(node(n), &bytes).unwrap();
        let values = decode(&dbc, FrameId::Force(node(n)).raw(), &bytes);
        assert_signal(&values, "Counter", f64::from(codec.counter.value()));
        assert_signal(&values, "ReliefOpen", flag(codec.relief_open));
        assert_signal(&values, "Failsafe", flag(codec.failsafe));
        assert_signal(&values, "Fault", flag(codec.fault));
        assert_signal(&values, "Saturated", flag(codec.saturated));
        assert_signal(&values, "DamperForce", f64::from(codec.force_n));
        assert_signal(&values, "ForceSlope", f64::from(codec.slope_n_s_per_m));
        assert_signal(&values, "GasForce", f64::from(codec.gas_force_n));
    }

    #[test]
    fn parameter_signals_agree(
        n in 0u8..2, counter in 0u8..15, param_index in 0usize..ParamId::ALL.len(), value in -1.0e6f32..1.0e6,
        count: u32, sequence: u8, set: bool, reject in 0u8..6,
    ) {
        for dbc in both_dbcs() {
        let param = ParamId::ALL[param_index];
        let value = if param.is_count() { ParamValue::Count(count) } else { ParamValue::Float(value) };
        let names = ["Mode", "ReliefPressure", "TuningFactor", "ValveTimeConstant", "ValveReseatRatio",
            "SpringStiffness", "WatchdogPeriods", "ForceCap", "StepCount", "Resync", "ExchangePeriod"];
        let request = ParamRequest {
            counter: AliveCounter::new(counter).unwrap(),
            command: if set { Command::Set } else { Command::Get },
            param,
            value,
            sequence,
        };
        let bytes = request.emit(node(n));
        let values = decode(&dbc, FrameId::ParamRequest(node(n)).raw(), &bytes);
        assert_signal(&values, "Command", if set { 1.0 } else { 2.0 });
        assert_signal(&values, "Parameter", f64::from(param.code()));
        assert_signal(&values, "Sequence", f64::from(sequence));
        let expected = match value {
            ParamValue::Float(v) => f64::from(v),
            ParamValue::Count(n) => f64::from(n),
        };
        assert_signal(&values, names[param_index], expected);

        let ack = ParamAck {
            counter: AliveCounter::new(counter).unwrap(),
            result: RejectReason::from_code(reject).map_or(Ok(()), Err),
            param_code: param.code(),
            value,
            sequence,
        };
        let bytes = ack.emit(node(n));
        let values = decode(&dbc, FrameId::ParamAck(node(n)).raw(), &bytes);
        assert_signal(&values, "Result", f64::from(reject));
        assert_signal(&values, "Parameter", f64::from(param.code()));
        assert_signal(&values, "Sequence", f64::from(sequence));
        }
    }

    #[test]
    fn dbc_decoding_takes_any_payload(index in 0usize..10, payload in any::<[u8; 8]>()) {
        let dbc = dbc();
        let id = match dbc.messages()[index].message_id() {
            MessageId::Standard(id) => *id,
            MessageId::Extended(_) => unreachable!("the DBC has 11-bit ids only"),
        };
        let values = decode(&dbc, id, &payload);
        prop_assert!(values.contains_key("CRC") && values.contains_key("Counter"));
    }

    #[test]
    fn heartbeat_signals_agree(n in 0u8..2, counter in 0u8..15, state in 0u8..3, c in any::<[u8; 6]>()) {
        for dbc in both_dbcs() {
        let heartbeat = Heartbeat {
            counter: AliveCounter::new(counter).unwrap(),
            state: [NodeState::Init, NodeState::Run, NodeState::Failsafe][usize::from(state)],
            faults: FaultCounters {
                corrupt: c[0], lost: c[1], repeated: c[2], wrong_sequence: c[3],
                watchdog_trips: c[4], rejected_params: c[5],
            },
        };
        let bytes = heartbeat.emit(node(n));
        let values = decode(&dbc, FrameId::Heartbeat(node(n)).raw(), &bytes);
        assert_signal(&values, "State", f64::from(state));
        for (name, count) in ["CorruptFrames", "LostFrames", "RepeatedFrames", "WrongSequence",
            "WatchdogTrips", "RejectedParams"].iter().zip(c) {
            assert_signal(&values, name, f64::from(count));
        }
        }
    }
}
