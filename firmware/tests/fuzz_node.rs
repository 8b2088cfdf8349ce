//! Property tests standing in for fuzzing the node. Frames are biased towards the node's own
//! ids (its Motion, parameter-request and XCP command ids, the other node's, the node-to-host
//! ids) with
//! well-formed payloads, well-formed ones with one bit flipped or cut short, and random ones,
//! interleaved with ticks; a model of the node kept by the fuzzer predicts what each frame
//! leads to (answered, parameter served, XCP command taken, corrupt, repeated, wrong sequence,
//! not for us) and the
//! node's state, its counters and the frames it sent must agree with the model's tally. Every
//! well-formed parameter request gets exactly one acknowledge, and a rejected one leaves the
//! configuration unchanged.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use std::sync::atomic::{AtomicU64, Ordering};

use damper_firmware::node::{DropReason, FrameOutcome, NodeConfig, NodeCounters};
use damper_protocol::e2e::{protect, AliveCounter};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::NodeState;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{Command, ParamAck, ParamId, ParamRequest, ParsedRequest};
use damper_protocol::{CanFrame, NodeId};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

use support::front_node as node;

const MOTION_ID: u16 = 0x100;
const PARAM_ID: u16 = 0x600;
/// The node's XCP command id: taken and handed to its XCP slave.
const XCP_COMMAND_ID: u16 = 0x200;
const XCP_RESPONSE_ID: u16 = 0x280;

/// What the fuzzer sends next.
#[derive(Debug, Clone)]
enum Action {
    /// A well-formed Motion whose counter is `delta` after the last one the node took (0:
    /// repeated, 1: the next, 2-3: frames lost, more: a wrong sequence).
    Motion {
        delta: u8,
        dz: f32,
        z: f32,
        nan: bool,
    },
    /// The same, one of its 64 bits flipped.
    MotionBitFlipped { delta: u8, bit: u8 },
    /// The same, cut to `len` bytes.
    MotionCut { delta: u8, len: u8 },
    /// An E2E-valid parameter request: any command nibble and parameter code, any value.
    Param {
        command: u8,
        param: u8,
        value: u32,
        sequence: u8,
        counter: u8,
    },
    /// The same, one bit flipped.
    ParamBitFlipped { param: u8, value: u32, bit: u8 },
    /// Any id (mostly the protocol's), any 0-8 byte payload, sealed with a valid CRC or not.
    Random { id: u16, data: Vec<u8>, seal: bool },
    /// `n` exchange periods pass.
    Ticks(u8),
}

fn action() -> impl Strategy<Value = Action> {
    let delta = prop_oneof![4 => Just(1u8), 1 => Just(0u8), 1 => 2u8..=3, 1 => 4u8..15];
    let id = prop_oneof![
        3 => Just(MOTION_ID),
        2 => Just(PARAM_ID),
        3 => prop::sample::select(vec![0x101u16, 0x13f, 0x140, 0x180, 0x181, 0x200, 0x201, 0x280, 0x580, 0x601, 0x700]),
        2 => 0u16..0x800,
    ];
    prop_oneof![
        6 => (delta.clone(), -5.0f32..5.0, -0.05f32..0.05, prop::bool::weighted(0.05))
            .prop_map(|(delta, dz, z, nan)| Action::Motion { delta, dz, z, nan }),
        2 => (delta.clone(), 0u8..64).prop_map(|(delta, bit)| Action::MotionBitFlipped { delta, bit }),
        1 => (delta, 0u8..8).prop_map(|(delta, len)| Action::MotionCut { delta, len }),
        2 => (prop_oneof![3 => 1u8..=2, 1 => 0u8..16], 0u8..12, any::<u32>(), any::<u8>(), 0u8..15)
            .prop_map(|(command, param, value, sequence, counter)| Action::Param {
                command, param, value, sequence, counter
            }),
        1 => (0u8..12, any::<u32>(), 0u8..64)
            .prop_map(|(param, value, bit)| Action::ParamBitFlipped { param, value, bit }),
        3 => (id, proptest::collection::vec(any::<u8>(), 0..=8), any::<bool>())
            .prop_map(|(id, data, seal)| Action::Random { id, data, seal }),
        2 => (1u8..=40).prop_map(Action::Ticks),
    ]
}

/// What the model expects a frame to lead to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expected {
    Answered {
        counter: AliveCounter,
        failsafe: bool,
        invalid: bool,
    },
    Parameter {
        sequence: u8,
    },
    Corrupt,
    Repeated,
    WrongSequence,
    Xcp,
    NotForUs,
}

/// The fuzzer's own model of the node (its state machine, watchdog and E2E receiver), and its
/// tally of what the node must have counted and sent.
#[derive(Debug, Default, Clone, Copy)]
struct Model {
    last: Option<AliveCounter>,
    failsafe_or_init: Option<NodeState>,
    good_streak: u32,
    ticks_since_motion: u32,
    ticks_since_heartbeat: u32,
    frames: u64,
    ticks: u64,
    counters: NodeCounters,
    params_served: u32,
    xcp_commands: u32,
    heartbeats: u32,
}

impl Model {
    fn state(&self) -> NodeState {
        self.failsafe_or_init.unwrap_or(NodeState::Run)
    }

    fn motion(&mut self, payload: &[u8], config: &NodeConfig) -> Expected {
        let Ok(motion) = Motion::parse(NodeId::FRONT, payload) else {
            self.counters.corrupt += 1;
            return Expected::Corrupt;
        };
        if let Some(last) = self.last {
            match motion.counter.delta_from(last) {
                0 => {
                    self.counters.repeated += 1;
                    return Expected::Repeated;
                }
                1 => {}
                d if d <= 3 => self.counters.lost += u32::from(d - 1),
                _ => {
                    self.counters.wrong_sequence += 1;
                    self.last = Some(motion.counter);
                    return Expected::WrongSequence;
                }
            }
        }
        self.last = Some(motion.counter);
        self.ticks_since_motion = 0;
        match self.state() {
            NodeState::Init => self.failsafe_or_init = None,
            NodeState::Failsafe => {
                self.good_streak += 1;
                if self.good_streak >= config.recovery_frames {
                    self.failsafe_or_init = None;
                    self.good_streak = 0;
                }
            }
            NodeState::Run => {}
        }
        if motion.invalid {
            self.counters.invalid_samples += 1;
        }
        self.counters.answered += 1;
        Expected::Answered {
            counter: motion.counter,
            failsafe: self.state() != NodeState::Run,
            invalid: motion.invalid,
        }
    }

    fn param(&mut self, payload: &[u8]) -> Expected {
        match ParamRequest::parse(NodeId::FRONT, payload) {
            Err(_) => {
                self.counters.corrupt_params += 1;
                Expected::Corrupt
            }
            Ok(parsed) => {
                let sequence = match parsed {
                    ParsedRequest::Request(request) => {
                        if request.command == Command::Set && request.param == ParamId::Resync {
                            self.last = None;
                        }
                        request.sequence
                    }
                    ParsedRequest::Undefined { sequence, .. } => sequence,
                };
                self.params_served += 1;
                Expected::Parameter { sequence }
            }
        }
    }

    fn frame(&mut self, id: u16, payload: &[u8], config: &NodeConfig) -> Expected {
        self.frames += 1;
        match id {
            MOTION_ID => self.motion(payload, config),
            PARAM_ID => self.param(payload),
            XCP_COMMAND_ID => {
                self.xcp_commands += 1;
                Expected::Xcp
            }
            _ => {
                self.counters.foreign_frames += 1;
                Expected::NotForUs
            }
        }
    }

    fn tick(&mut self, config: &NodeConfig) {
        self.ticks += 1;
        self.ticks_since_motion += 1;
        if self.state() == NodeState::Run && self.ticks_since_motion > config.watchdog_periods {
            self.failsafe_or_init = Some(NodeState::Failsafe);
            self.good_streak = 0;
            self.counters.watchdog_trips += 1;
            self.last = None;
        }
        self.ticks_since_heartbeat += 1;
        if self.ticks_since_heartbeat >= config.heartbeat_period_ticks {
            self.ticks_since_heartbeat = 0;
            self.heartbeats += 1;
        }
    }

    /// The counter of a Motion `delta` after the last one accepted.
    fn counter_after(&self, delta: u8) -> AliveCounter {
        let last = self.last.map_or(0, |c| u64::from(c.value()));
        AliveCounter::for_step(last + u64::from(delta))
    }
}

fn motion_payload(counter: AliveCounter, dz: f32, z: f32) -> [u8; 8] {
    Motion::new(counter, dz, z).emit(NodeId::FRONT).0
}

fn param_payload(command: u8, param: u8, value: u32, sequence: u8, counter: u8) -> [u8; 8] {
    let mut data = [0u8; 8];
    data[2] = param;
    data[3..7].copy_from_slice(&value.to_le_bytes());
    data[7] = sequence;
    protect(
        PARAM_ID,
        &mut data,
        AliveCounter::new(counter).unwrap(),
        command,
    );
    data
}

fn flip(mut data: [u8; 8], bit: u8) -> Vec<u8> {
    data[usize::from(bit / 8)] ^= 1 << (bit % 8);
    data.to_vec()
}

/// Totals over every case of a run, printed at the end.
static TOTALS: [AtomicU64; 10] = [const { AtomicU64::new(0) }; 10];
const TOTAL_NAMES: [&str; 10] = [
    "frames",
    "ticks",
    "answered",
    "corrupt",
    "repeated",
    "wrong_sequence",
    "lost",
    "parameters served",
    "corrupt_params",
    "watchdog_trips",
];

/// Runs one sequence of actions against a node and the model; checks every outcome and, at
/// the end, the node's state, counters and transmitted frames against the model's tally.
fn run_against_the_model(actions: &[Action]) -> Result<(), TestCaseError> {
    let mut node = node();
    let mut model = Model {
        failsafe_or_init: Some(NodeState::Init),
        ..Model::default()
    };
    for action in actions {
        let (id, data) = match action {
            Action::Ticks(n) => {
                for _ in 0..*n {
                    let config = *node.config();
                    model.tick(&config);
                    node.tick().unwrap();
                }
                continue;
            }
            Action::Motion { delta, dz, z, nan } => {
                let dz = if *nan { f32::NAN } else { *dz };
                (
                    MOTION_ID,
                    motion_payload(model.counter_after(*delta), dz, *z).to_vec(),
                )
            }
            Action::MotionBitFlipped { delta, bit } => (
                MOTION_ID,
                flip(motion_payload(model.counter_after(*delta), 0.1, 0.0), *bit),
            ),
            Action::MotionCut { delta, len } => {
                let data = motion_payload(model.counter_after(*delta), 0.1, 0.0);
                (MOTION_ID, data[..usize::from(*len)].to_vec())
            }
            Action::Param {
                command,
                param,
                value,
                sequence,
                counter,
            } => (
                PARAM_ID,
                param_payload(*command, *param, *value, *sequence, *counter).to_vec(),
            ),
            Action::ParamBitFlipped { param, value, bit } => {
                (PARAM_ID, flip(param_payload(2, *param, *value, 0, 0), *bit))
            }
            Action::Random { id, data, seal } => {
                let mut data = data.clone();
                if *seal && data.len() == 8 {
                    let (counter, flags) = (data[1] & 0x0f, data[1] >> 4);
                    protect(
                        *id,
                        &mut data,
                        AliveCounter::new(counter % 15).unwrap(),
                        flags,
                    );
                }
                (*id, data)
            }
        };
        let config = *node.config();
        let expected = model.frame(id, &data, &config);
        let sent_before = node.bus().tx.len();
        let outcome = node
            .handle_frame(&CanFrame::new_standard(id, &data).unwrap())
            .unwrap();
        let sent = &node.bus().tx[sent_before..];
        match (expected, outcome) {
            (
                Expected::Answered {
                    counter,
                    failsafe,
                    invalid,
                },
                FrameOutcome::Answered(force),
            ) => {
                prop_assert_eq!(force.counter, counter);
                prop_assert_eq!(force.failsafe, failsafe);
                prop_assert!(
                    force.fault || !invalid,
                    "a NaN Motion is answered with fault"
                );
                prop_assert_eq!(sent.len(), 1);
                prop_assert_eq!(sent[0].raw_id(), 0x180);
                let on_the_bus = Force::parse(NodeId::FRONT, sent[0].bytes()).unwrap();
                prop_assert_eq!(on_the_bus, force);
            }
            (Expected::Parameter { sequence }, FrameOutcome::Parameter) => {
                prop_assert_eq!(sent.len(), 1);
                prop_assert_eq!(sent[0].raw_id(), 0x580);
                let ack = ParamAck::parse(NodeId::FRONT, sent[0].bytes()).unwrap();
                prop_assert_eq!(ack.sequence, sequence);
                if ack.result.is_err() {
                    model.counters.rejected_params += 1;
                }
            }
            (Expected::Corrupt, FrameOutcome::Dropped(DropReason::Corrupt(_)))
            | (Expected::Repeated, FrameOutcome::Dropped(DropReason::Repeated))
            | (Expected::WrongSequence, FrameOutcome::Dropped(DropReason::WrongSequence))
            | (Expected::NotForUs, FrameOutcome::NotForUs) => prop_assert!(sent.is_empty()),
            (Expected::Xcp, FrameOutcome::Xcp) => {
                // The slave's answer, if any (node_xcp.rs and fuzz_xcp.rs check what it says).
                prop_assert!(sent.len() <= 1);
                prop_assert!(sent.iter().all(|f| f.raw_id() == XCP_RESPONSE_ID));
            }
            (expected, outcome) => {
                return Err(TestCaseError::fail(format!(
                    "frame {id:#05x}: the model expected {expected:?}, the node gave {outcome:?}"
                )))
            }
        }
    }
    prop_assert_eq!(node.state(), model.state());
    prop_assert_eq!(*node.counters(), model.counters);
    // Every frame the fuzzer sent is in exactly one of the node's counters.
    let c = node.counters();
    let accounted = u64::from(
        c.answered
            + c.corrupt
            + c.repeated
            + c.wrong_sequence
            + c.corrupt_params
            + c.foreign_frames,
    ) + u64::from(model.params_served)
        + u64::from(model.xcp_commands);
    prop_assert_eq!(accounted, model.frames);
    // What the node sent: one Force per answer, one acknowledge per request served, the
    // heartbeats, at most one XCP response per XCP command, nothing else.
    let transmitted = node.bus().tx.clone();
    let count = |id: u16| transmitted.iter().filter(|f| f.raw_id() == id).count() as u32;
    prop_assert_eq!(count(0x180), model.counters.answered);
    prop_assert_eq!(count(0x580), model.params_served);
    prop_assert_eq!(count(0x700), model.heartbeats);
    prop_assert!(count(XCP_RESPONSE_ID) <= model.xcp_commands);
    prop_assert_eq!(
        transmitted.len() as u32,
        model.counters.answered + model.params_served + model.heartbeats + count(XCP_RESPONSE_ID)
    );
    let c = model.counters;
    let case = [
        model.frames,
        model.ticks,
        u64::from(c.answered),
        u64::from(c.corrupt),
        u64::from(c.repeated),
        u64::from(c.wrong_sequence),
        u64::from(c.lost),
        u64::from(model.params_served),
        u64::from(c.corrupt_params),
        u64::from(c.watchdog_trips),
    ];
    for (total, value) in TOTALS.iter().zip(case) {
        total.fetch_add(value, Ordering::Relaxed);
    }
    Ok(())
}

#[test]
fn every_frame_leads_to_what_a_model_of_the_node_predicts_and_the_counters_add_up() {
    // 2,000 cases, or PROPTEST_CASES for a longer run.
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let mut runner = TestRunner::new(Config {
        failure_persistence: None,
        ..Config::with_cases(cases)
    });
    let actions = proptest::collection::vec(action(), 1..80);
    let result = runner.run(&actions, |actions| run_against_the_model(&actions));
    let totals: Vec<u64> = TOTALS.iter().map(|t| t.load(Ordering::Relaxed)).collect();
    println!(
        "fuzzer totals over {cases} cases (shrinking included): {}",
        TOTAL_NAMES
            .iter()
            .zip(&totals)
            .map(|(name, value)| format!("{name} {value}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    result.unwrap();
    // The frames reached every decision of the node, not only the id filter.
    for (name, total) in TOTAL_NAMES.iter().zip(&totals) {
        assert!(*total > 0, "no {name} in {cases} cases");
    }
    assert!(
        totals[2] * 5 > totals[0],
        "answered {} of {} frames",
        totals[2],
        totals[0]
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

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
        node.handle_frame(&CanFrame::new_standard(0x600, &data).unwrap()).unwrap();
        let acks: Vec<ParamAck> = node.bus().tx.iter().filter(|f| f.raw_id() == 0x580)
            .map(|f| ParamAck::parse(NodeId::FRONT, f.bytes()).unwrap()).collect();
        prop_assert_eq!(acks.len(), 1);
        prop_assert_eq!(acks[0].sequence, sequence);
        if acks[0].result.is_err() {
            prop_assert_eq!(*node.config(), before);
        }
    }
}
