//! Build-time configuration: node id and CAN bitrate from the environment of `cargo build`
//! (`DAMPER_NODE_ID=0|1`, `DAMPER_CAN_BITRATE=1000000|500000|250000`), checked at compile
//! time, so that one source tree flashes either strut without edits.

use damper_protocol::NodeId;

const fn parse_u32(text: &str) -> u32 {
    let bytes = text.as_bytes();
    let mut value = 0u32;
    let mut i = 0;
    while i < bytes.len() {
        let digit = bytes[i];
        assert!(digit >= b'0' && digit <= b'9', "not a decimal number");
        value = value * 10 + (digit - b'0') as u32;
        i += 1;
    }
    value
}

const NODE_ID_RAW: u32 = match option_env!("DAMPER_NODE_ID") {
    Some(text) => parse_u32(text),
    None => 0,
};
const _: () = assert!(
    matches!(NODE_ID_RAW, 0 | 1),
    "DAMPER_NODE_ID must be 0 (front) or 1 (rear)"
);

/// This board's node (strut): 0 = front, 1 = rear.
pub const NODE_ID: NodeId = match NodeId::new(NODE_ID_RAW as u8) {
    Some(id) => id,
    None => NodeId::FRONT,
};

/// The other strut's node (used only by the test-only `fault-foreign-filter` build).
#[cfg(feature = "fault-foreign-filter")]
pub const OTHER_NODE_ID: NodeId = match NodeId::new(1 - NODE_ID_RAW as u8) {
    Some(id) => id,
    None => NodeId::REAR,
};

/// CAN bitrate [bit/s].
pub const BITRATE: u32 = match option_env!("DAMPER_CAN_BITRATE") {
    Some(text) => parse_u32(text),
    None => 1_000_000,
};

/// bxCAN bit timing register (BTR) for [`BITRATE`] with PCLK1 = 42 MHz: 14 time quanta per
/// bit (sync 1 + BS1 11 + BS2 2, sample point 85.7 %, SJW 1), prescaler 42 MHz / (14 x rate):
/// 3 for 1 Mbit/s, 6 for 500 kbit/s, 12 for 250 kbit/s.
pub const CAN_BTR: u32 = {
    let prescaler = match BITRATE {
        1_000_000 => 3,
        500_000 => 6,
        250_000 => 12,
        _ => panic!("DAMPER_CAN_BITRATE must be 1000000, 500000 or 250000"),
    };
    let (bs1, bs2, sjw) = (11u32, 2u32, 1u32);
    ((sjw - 1) << 24) | ((bs2 - 1) << 20) | ((bs1 - 1) << 16) | (prescaler - 1)
};

const _: () = assert!(CAN_BTR == 0x001a_0002 || BITRATE != 1_000_000);

/// Exchange period of the node [us] (the tick timer).
pub const PERIOD_US: u32 = 1000;

/// Independent watchdog timeout [ms]: the tick interrupt feeds it; if it stops, the MCU
/// resets and comes up in init with the valve in its failsafe state.
pub const WATCHDOG_MS: u32 = 20;
