//! What both DBCs tell a reader beyond the bit layout: a comment on every message and every
//! signal, the E2E rule (CRC and counter) in the comments of the CRC and counter signals, a
//! `GenMsgCycleTime` for every message; and the frames the two DBCs share (parameters,
//! heartbeats) defined alike in both, so that a log of either frame set decodes with its one
//! DBC.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use can_dbc::{AttributeValue, AttributeValuedForObjectType, MessageId, DBC};
use damper_protocol::{FrameId, NodeId};

fn parse(name: &str) -> DBC {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    let text = std::fs::read_to_string(path).unwrap();
    DBC::try_from(text.as_str()).unwrap_or_else(|_| panic!("{name} does not parse"))
}

const DBCS: [&str; 2] = ["damper.dbc", "damper_fd.dbc"];

fn cycle_time_ms(dbc: &DBC, id: MessageId) -> Option<u64> {
    dbc.attribute_values().iter().find_map(|a| {
        match (a.attribute_name().as_str(), a.attribute_value()) {
            (
                "GenMsgCycleTime",
                AttributeValuedForObjectType::MessageDefinitionAttributeValue(m, Some(value)),
            ) if *m == id => match value {
                AttributeValue::AttributeValueU64(v) => Some(*v),
                AttributeValue::AttributeValueI64(v) => u64::try_from(*v).ok(),
                AttributeValue::AttributeValueF64(v) => Some(*v as u64),
                AttributeValue::AttributeValueCharString(_) => None,
            },
            _ => None,
        }
    })
}

#[test]
fn every_message_and_signal_is_commented_and_every_message_has_a_cycle_time() {
    for name in DBCS {
        let dbc = parse(name);
        for message in dbc.messages() {
            let id = *message.message_id();
            assert!(
                dbc.message_comment(id).is_some(),
                "{name}: {id:?} uncommented"
            );
            for signal in message.signals() {
                let comment = dbc.signal_comment(id, signal.name());
                assert!(
                    comment.is_some_and(|c| !c.is_empty()),
                    "{name}: {id:?} {} uncommented",
                    signal.name()
                );
            }
            assert!(
                cycle_time_ms(&dbc, id).is_some(),
                "{name}: {id:?} no cycle time"
            );
        }
    }
}

#[test]
fn the_cycle_times_are_the_exchange_and_the_heartbeat_periods() {
    for name in DBCS {
        let dbc = parse(name);
        for n in [NodeId::FRONT, NodeId::REAR] {
            let cycle = |id: FrameId| cycle_time_ms(&dbc, MessageId::Standard(id.raw()));
            assert_eq!(cycle(FrameId::Motion(n)), Some(1), "{name}: 1 kHz default");
            assert_eq!(cycle(FrameId::Force(n)), Some(1), "{name}");
            assert_eq!(cycle(FrameId::Heartbeat(n)), Some(100), "{name}: 10 Hz");
            assert_eq!(
                cycle(FrameId::ParamRequest(n)),
                Some(0),
                "{name}: on request"
            );
        }
    }
}

#[test]
fn the_crc_and_counter_comments_state_the_e2e_rule() {
    for name in DBCS {
        let dbc = parse(name);
        for message in dbc.messages() {
            let id = *message.message_id();
            let fd_exchange = name == "damper_fd.dbc" && *message.message_size() > 8;
            let crc = dbc.signal_comment(id, "CRC").unwrap();
            let counter = dbc.signal_comment(id, "Counter").unwrap();
            if fd_exchange {
                assert!(
                    crc.contains("CRC-16/CCITT-FALSE") && crc.contains("0x1021"),
                    "{crc}"
                );
                assert!(counter.contains("0-255"), "{counter}");
            } else {
                assert!(crc.contains("CRC-8") && crc.contains("0x1D"), "{crc}");
                assert!(counter.contains("0-14"), "{counter}");
            }
            assert!(crc.contains("Data ID"), "{crc}");
        }
    }
}

#[test]
fn the_frames_both_dbcs_hold_are_defined_alike() {
    let [classic, fd] = DBCS.map(parse);
    let mut shared = 0;
    for message in fd.messages() {
        let Some(twin) = classic
            .messages()
            .iter()
            .find(|m| m.message_name() == message.message_name())
        else {
            continue;
        };
        shared += 1;
        assert_eq!(message, twin, "{} differs", message.message_name());
        for signal in message.signals() {
            let id = *message.message_id();
            assert_eq!(
                fd.value_descriptions_for_signal(id, signal.name()),
                classic.value_descriptions_for_signal(id, signal.name()),
                "{}: {}",
                message.message_name(),
                signal.name()
            );
            assert_eq!(
                fd.extended_value_type_for_signal(id, signal.name()),
                classic.extended_value_type_for_signal(id, signal.name())
            );
        }
    }
    assert_eq!(
        shared, 6,
        "the parameter frames and heartbeats of both nodes"
    );
}
