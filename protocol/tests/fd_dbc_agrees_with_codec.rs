//! `protocol/damper_fd.dbc` and the FD codec describe the same frames: every signal the DBC
//! defines, decoded from many encoded frames with the DBC's own bit positions, scale and
//! offset (parsed by `can-dbc`), equals what the codec reads; the messages are FD frames with
//! bit-rate switching and the codec's lengths. (`protocol/check_fd_dbc.py` does the same with
//! cantools.) The parameter and heartbeat frames an FD run also carries are in the same DBC,
//! as FD frames with the classic payload: `dbc_agrees_with_codec.rs` decodes them with both
//! DBCs.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::collections::HashMap;

use can_dbc::{AttributeValue, AttributeValuedForObjectType, MessageId, DBC};
use common::{decode, flag, node, parse, signal};
use damper_protocol::fd::force::{self, ForceFd};
use damper_protocol::fd::motion::{self, MotionFd};
use damper_protocol::{FrameId, NodeId};
use proptest::prelude::*;

fn dbc() -> DBC {
    parse("damper_fd.dbc")
}

/// The DBC's value of signal `name` is the codec's `expected` exactly (FD carries f32 values
/// unscaled; NaN equals NaN here).
fn assert_signal(values: &HashMap<String, f64>, name: &str, expected: f64) {
    let actual = signal(values, name);
    assert!(
        actual == expected || (actual.is_nan() && expected.is_nan()),
        "{name}: DBC {actual} vs codec {expected}"
    );
}

/// The message attribute `name` of message `id`, as an integer (enum index or number).
fn message_attribute(dbc: &DBC, id: u16, name: &str) -> Option<i64> {
    dbc.attribute_values().iter().find_map(|a| {
        if a.attribute_name() != name {
            return None;
        }
        match a.attribute_value() {
            AttributeValuedForObjectType::MessageDefinitionAttributeValue(
                MessageId::Standard(m),
                Some(value),
            ) if *m == id => match value {
                AttributeValue::AttributeValueU64(v) => Some(*v as i64),
                AttributeValue::AttributeValueI64(v) => Some(*v),
                AttributeValue::AttributeValueF64(v) => Some(*v as i64),
                AttributeValue::AttributeValueCharString(_) => None,
            },
            _ => None,
        }
    })
}

#[test]
fn dbc_lists_every_frame_of_an_fd_run_with_the_codec_lengths_as_fd_with_brs() {
    let dbc = dbc();
    assert_eq!(dbc.messages().len(), 10);
    for n in [NodeId::FRONT, NodeId::REAR] {
        for (id, len) in [
            (FrameId::Motion(n), motion::LEN),
            (FrameId::Force(n), force::LEN),
            (FrameId::ParamRequest(n), 8),
            (FrameId::ParamAck(n), 8),
            (FrameId::Heartbeat(n), 8),
        ] {
            let message = dbc
                .messages()
                .iter()
                .find(|m| *m.message_id() == MessageId::Standard(id.raw()))
                .unwrap_or_else(|| panic!("0x{:03X} missing", id.raw()));
            assert_eq!(*message.message_size() as usize, len);
            // VFrameFormat 14 = StandardCAN_FD (the enum's 15th value), CANFD_BRS 1.
            assert_eq!(
                message_attribute(&dbc, id.raw(), "VFrameFormat"),
                Some(14),
                "0x{:03X}",
                id.raw()
            );
            assert_eq!(message_attribute(&dbc, id.raw(), "CANFD_BRS"), Some(1));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn motion_signals_agree(n in 0u8..2, counter in any::<u8>(), dz in any::<f32>(), z in any::<f32>()) {
        let dbc = dbc();
        let (bytes, _) = MotionFd::new(counter, dz, z).emit(node(n));
        let read = MotionFd::parse(node(n), &bytes).unwrap();
        let values = decode(&dbc, FrameId::Motion(node(n)).raw(), &bytes);
        assert_signal(&values, "CRC", f64::from(u16::from_le_bytes([bytes[0], bytes[1]])));
        assert_signal(&values, "Counter", f64::from(read.counter));
        assert_signal(&values, "Invalid", flag(read.invalid));
        assert_signal(&values, "RelativeVelocity", f64::from(read.relative_velocity_m_s));
        assert_signal(&values, "RelativeDisplacement", f64::from(read.relative_displacement_m));
    }

    #[test]
    fn force_signals_agree(n in 0u8..2, counter in any::<u8>(), f in any::<f32>(), slope in any::<f32>(),
                           gas in any::<f32>(), u in 0.0f32..=1.0, cap in any::<f32>(),
                           relief_open in any::<bool>(), failsafe in any::<bool>(), fault in any::<bool>()) {
        let dbc = dbc();
        let sent = ForceFd { counter, force_n: f, slope_n_s_per_m: slope, gas_force_n: gas,
                             valve_opening: u, force_cap_n: cap, relief_open, failsafe, fault };
        let (bytes, _) = sent.emit(node(n));
        let read = ForceFd::parse(node(n), &bytes).unwrap();
        let values = decode(&dbc, FrameId::Force(node(n)).raw(), &bytes);
        assert_signal(&values, "Counter", f64::from(read.counter));
        assert_signal(&values, "ReliefOpen", flag(read.relief_open));
        assert_signal(&values, "Failsafe", flag(read.failsafe));
        assert_signal(&values, "Fault", flag(read.fault));
        assert_signal(&values, "DamperForce", f64::from(read.force_n));
        assert_signal(&values, "ForceSlope", f64::from(read.slope_n_s_per_m));
        assert_signal(&values, "GasForce", f64::from(read.gas_force_n));
        assert_signal(&values, "ValveOpening", f64::from(read.valve_opening));
        assert_signal(&values, "ForceCap", f64::from(read.force_cap_n));
    }
}
