//! What a node counts: traffic and every fault class, saturating.

use damper_protocol::frame::heartbeat::FaultCounters;

/// Counters of a node since power-up (u32, saturating in the heartbeat's u8 fields).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeCounters {
    /// Motion frames answered with a Force frame.
    pub answered: u32,
    /// Motion frames that failed length, CRC or counter range.
    pub corrupt: u32,
    /// Motion frames lost (counter gaps within the accepted delta).
    pub lost: u32,
    /// Motion frames repeated.
    pub repeated: u32,
    /// Wrong-sequence events (counter jumps beyond the accepted delta).
    pub wrong_sequence: u32,
    /// Motion frames flagged invalid (NaN at the sender): stepped as missing samples.
    pub invalid_samples: u32,
    /// Entries into failsafe.
    pub watchdog_trips: u32,
    /// Parameter requests rejected.
    pub rejected_params: u32,
    /// Parameter requests that failed E2E.
    pub corrupt_params: u32,
    /// Frames on other ids (other nodes' or foreign traffic).
    pub foreign_frames: u32,
    /// Frames the controller had no room for.
    pub transmit_dropped: u32,
    /// Frames on this node's ids in the format it does not speak (a classic Motion to an FD
    /// node, an FD frame to a classic node): refused. Not in the heartbeat, whose 8 bytes are
    /// all taken; `damper-node` prints it in its summary line.
    pub wrong_format: u32,
    /// XCP packets the controller refused (busy, or a bus error). Not in the heartbeat.
    pub xcp_dropped: u32,
}

fn saturate(value: u32) -> u8 {
    u8::try_from(value).unwrap_or(u8::MAX)
}

impl NodeCounters {
    /// The heartbeat's view of the fault counters.
    pub fn heartbeat(&self) -> FaultCounters {
        FaultCounters {
            corrupt: saturate(self.corrupt.saturating_add(self.corrupt_params)),
            lost: saturate(self.lost),
            repeated: saturate(self.repeated),
            wrong_sequence: saturate(self.wrong_sequence),
            watchdog_trips: saturate(self.watchdog_trips),
            rejected_params: saturate(self.rejected_params),
        }
    }
}
