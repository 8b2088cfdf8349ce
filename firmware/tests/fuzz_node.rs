//! Property tests standing in for fuzzing the node: any frame (any id, any 0-8 byte payload,
//! valid CRC or not) is handled without a panic; every well-formed parameter request gets
//! exactly one acknowledge, and a rejected one leaves the configuration unchanged.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_protocol::e2e::{protect, AliveCounter};
use damper_protocol::frame::param::ParamAck;
use damper_protocol::NodeId;
use embedded_can::{Frame, Id, StandardId};
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct F {
    id: u16,
    data: Vec<u8>,
}

impl Frame for F {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(s) if data.len() <= 8 => Some(Self {
                id: s.as_raw(),
                data: data.to_vec(),
            }),
            _ => None,
        }
    }
    fn new_remote(_: impl Into<Id>, _: usize) -> Option<Self> {
        None
    }
    fn is_extended(&self) -> bool {
        false
    }
    fn is_remote_frame(&self) -> bool {
        false
    }
    fn id(&self) -> Id {
        Id::Standard(StandardId::new(self.id).unwrap())
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

#[derive(Debug, Default)]
struct Bus(Vec<F>);

impl embedded_can::nb::Can for Bus {
    type Frame = F;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, frame: &F) -> nb::Result<Option<F>, Self::Error> {
        self.0.push(frame.clone());
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<F, Self::Error> {
        Err(nb::Error::WouldBlock)
    }
}

fn node() -> Node<Bus, RecordingValve, RecordingPin> {
    let mut node = Node::new(
        NodeConfig::paper(NodeId::FRONT),
        Bus::default(),
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .unwrap();
    node.start().unwrap();
    node
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn any_frame_is_handled_without_panic(frames in proptest::collection::vec(
        (0u16..0x800, proptest::collection::vec(any::<u8>(), 0..=8), any::<bool>()), 1..20)) {
        let mut node = node();
        for (id, mut data, seal) in frames {
            if seal && data.len() == 8 {
                let flags = data[1] >> 4;
                protect(id, &mut data, AliveCounter::default(), flags);
            }
            let _ = node.handle_frame(&F { id, data });
            let _ = node.tick();
        }
        let state = node.state();
        prop_assert!(matches!(state, damper_protocol::frame::heartbeat::NodeState::Init
            | damper_protocol::frame::heartbeat::NodeState::Run
            | damper_protocol::frame::heartbeat::NodeState::Failsafe));
    }

    #[test]
    fn every_parameter_request_gets_one_acknowledge(command in 0u8..16, param in any::<u8>(),
                                                     value in any::<u32>(), sequence in any::<u8>()) {
        let mut node = node();
        let before = *node.config();
        let mut data = [0u8; 8];
        data[2] = param;
        data[3..7].copy_from_slice(&value.to_le_bytes());
        data[7] = sequence;
        protect(0x600, &mut data, AliveCounter::default(), command);
        node.handle_frame(&F { id: 0x600, data: data.to_vec() }).unwrap();
        let acks: Vec<ParamAck> = node.bus().0.iter().filter(|f| f.id == 0x580)
            .map(|f| ParamAck::parse(NodeId::FRONT, &f.data).unwrap()).collect();
        prop_assert_eq!(acks.len(), 1);
        prop_assert_eq!(acks[0].sequence, sequence);
        if acks[0].result.is_err() {
            prop_assert_eq!(*node.config(), before);
        }
    }
}
