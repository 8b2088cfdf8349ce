//! Property tests standing in for fuzzing (cargo-fuzz needs a nightly toolchain, which these
//! machines cannot install): every decoder takes any payload of 0-16 bytes, with or without a
//! valid CRC, and answers with a value or an error, never a panic. Longer runs:
//! `PROPTEST_CASES=1000000 cargo test --release -p damper-protocol --test fuzz_decoders`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use damper_protocol::e2e::{protect, AliveCounter};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{ParamAck, ParamRequest};
use damper_protocol::{FrameError, FrameId, NodeId};
use proptest::prelude::*;

fn decode_all(node: NodeId, payload: &[u8]) {
    let _ = Motion::parse(node, payload);
    let _ = Force::parse(node, payload);
    let _ = ParamRequest::parse(node, payload);
    let _ = ParamAck::parse(node, payload);
    let _ = Heartbeat::parse(node, payload);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn any_payload_decodes_or_errs(node in 0u8..=63, payload in proptest::collection::vec(any::<u8>(), 0..16)) {
        decode_all(NodeId::new(node).unwrap(), &payload);
    }

    #[test]
    fn any_payload_with_a_valid_crc_decodes_or_errs(node in 0u8..=63, kind in 0usize..5, counter in 0u8..15,
                                                    flags in 0u8..16, mut body in any::<[u8; 8]>()) {
        let node = NodeId::new(node).unwrap();
        let id = [FrameId::Motion(node), FrameId::Force(node), FrameId::ParamRequest(node),
                  FrameId::ParamAck(node), FrameId::Heartbeat(node)][kind];
        protect(id.raw(), &mut body, AliveCounter::new(counter).unwrap(), flags);
        decode_all(node, &body);
    }

    #[test]
    fn wrong_lengths_are_reported_as_such(node in 0u8..=1, len in 0usize..16) {
        prop_assume!(len != 8);
        let payload = vec![0u8; len];
        let node = NodeId::new(node).unwrap();
        let wrong_length = matches!(Motion::parse(node, &payload), Err(FrameError::WrongLength { .. }));
        prop_assert!(wrong_length);
    }
}
