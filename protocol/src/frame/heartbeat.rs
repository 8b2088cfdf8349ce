//! Heartbeat (0x700 + node, node -> host): the node's state and its fault counters, sent
//! periodically (like CANopen's heartbeat).
//!
//! | byte | content |
//! | --- | --- |
//! | 0 | E2E CRC-8 |
//! | 1 | bits 0-3 alive counter; bits 4-7 state (0 init, 1 run, 2 failsafe) |
//! | 2 | Motion frames that failed E2E (CRC, counter range, length), u8 saturating |
//! | 3 | Motion frames lost (counter gaps), u8 saturating |
//! | 4 | Motion frames repeated, u8 saturating |
//! | 5 | wrong-sequence events, u8 saturating |
//! | 6 | watchdog trips (entries into failsafe), u8 saturating |
//! | 7 | parameter requests rejected, u8 saturating |

use super::{open, seal, write_bytes, FrameError};
use crate::e2e::AliveCounter;
use crate::id::{FrameId, NodeId};

/// The node's state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NodeState {
    /// Powered up, no valid Motion yet; valve in failsafe state.
    #[default]
    Init,
    /// Answering Motion frames.
    Run,
    /// Watchdog expired: valve in failsafe state until valid Motion frames return.
    Failsafe,
}

impl NodeState {
    /// The code on the wire.
    pub fn code(self) -> u8 {
        match self {
            Self::Init => 0,
            Self::Run => 1,
            Self::Failsafe => 2,
        }
    }

    /// Its name, as the DBC's value table gives it: `init`, `run`, `failsafe`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Init => "init",
            Self::Run => "run",
            Self::Failsafe => "failsafe",
        }
    }
}

/// Fault counters, each saturating at 255.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultCounters {
    /// Motion frames that failed E2E.
    pub corrupt: u8,
    /// Motion frames lost.
    pub lost: u8,
    /// Motion frames repeated.
    pub repeated: u8,
    /// Wrong-sequence events.
    pub wrong_sequence: u8,
    /// Watchdog trips.
    pub watchdog_trips: u8,
    /// Rejected parameter requests.
    pub rejected_params: u8,
}

/// A heartbeat's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    /// Alive counter.
    pub counter: AliveCounter,
    /// Node state.
    pub state: NodeState,
    /// Fault counters.
    pub faults: FaultCounters,
}

impl Heartbeat {
    /// The payload for `node`.
    pub fn emit(&self, node: NodeId) -> [u8; 8] {
        let f = &self.faults;
        let mut bytes = [0u8; 8];
        write_bytes(
            &mut bytes,
            2,
            &[
                f.corrupt,
                f.lost,
                f.repeated,
                f.wrong_sequence,
                f.watchdog_trips,
                f.rejected_params,
            ],
        );
        seal(
            FrameId::Heartbeat(node),
            bytes,
            self.counter,
            self.state.code(),
        )
    }

    /// Reads a payload received from `node`.
    pub fn parse(node: NodeId, payload: &[u8]) -> Result<Self, FrameError> {
        let id = FrameId::Heartbeat(node);
        let (bytes, counter, flags) = open(id, payload)?;
        let state = match flags {
            0 => NodeState::Init,
            1 => NodeState::Run,
            2 => NodeState::Failsafe,
            raw => {
                return Err(FrameError::BadField {
                    id: id.raw(),
                    field: "state",
                    raw: u32::from(raw),
                })
            }
        };
        let b = |i: usize| bytes.get(i).copied().unwrap_or(0);
        Ok(Self {
            counter,
            state,
            faults: FaultCounters {
                corrupt: b(2),
                lost: b(3),
                repeated: b(4),
                wrong_sequence: b(5),
                watchdog_trips: b(6),
                rejected_params: b(7),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Node 0, counter 5, state run, counters 1..=6.
    const FRAME: [u8; 8] = [0x0c, 0x15, 1, 2, 3, 4, 5, 6];

    fn heartbeat() -> Heartbeat {
        Heartbeat {
            counter: AliveCounter::new(5).unwrap(),
            state: NodeState::Run,
            faults: FaultCounters {
                corrupt: 1,
                lost: 2,
                repeated: 3,
                wrong_sequence: 4,
                watchdog_trips: 5,
                rejected_params: 6,
            },
        }
    }

    #[test]
    fn deconstruct() {
        assert_eq!(Heartbeat::parse(NodeId::FRONT, &FRAME), Ok(heartbeat()));
    }

    #[test]
    fn construct() {
        assert_eq!(heartbeat().emit(NodeId::FRONT), FRAME);
    }

    #[test]
    fn undefined_state_is_an_error() {
        let bytes = seal(
            FrameId::Heartbeat(NodeId::FRONT),
            [0; 8],
            AliveCounter::default(),
            7,
        );
        assert!(matches!(
            Heartbeat::parse(NodeId::FRONT, &bytes),
            Err(FrameError::BadField {
                field: "state",
                raw: 7,
                ..
            })
        ));
    }
}
