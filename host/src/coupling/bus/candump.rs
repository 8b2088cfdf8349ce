//! Bus traffic in can-utils' candump log format, `(sec.usec) iface ID#DATA`, which
//! `canplayer`, SavvyCAN, python-can and cantools read. CAN FD frames are written as candump
//! writes them, `ID##<flags>DATA`, the flags one hex digit of `struct canfd_frame`'s flags
//! (1: bit-rate switch, as every FD frame of ours is sent; 2: error state indicator; 4: FD
//! format, which Linux 6.1 sets on every FD frame it delivers): `5`, as candump 2020.11 on
//! Linux 6.1 writes our frames (the VM's FD test compares the two logs line by line).

use std::fmt::Write as _;
use std::time::{SystemTime, UNIX_EPOCH};

use super::BusFrame;

/// The candump flags digit of our FD frames: FD format and bit-rate switching
/// (`CANFD_FDF | CANFD_BRS`).
const FD_FLAGS: u8 = 0x04 | 0x01;

/// One log line (without the newline) for a frame seen at `at` on `interface`.
pub fn log_line(at: SystemTime, interface: &str, frame: &BusFrame) -> String {
    let since = at.duration_since(UNIX_EPOCH).unwrap_or_default();
    let mut line = format!(
        "({}.{:06}) {} {:03X}#",
        since.as_secs(),
        since.subsec_micros(),
        interface,
        frame.raw_id()
    );
    if frame.is_fd() {
        let _ = write!(line, "#{FD_FLAGS:X}");
    }
    for byte in frame.bytes() {
        let _ = write!(line, "{byte:02X}");
    }
    line
}

/// Parses a log line back into its time [s], interface and frame; `None` if malformed.
pub fn parse_line(line: &str) -> Option<(f64, String, BusFrame)> {
    let rest = line.trim().strip_prefix('(')?;
    let (time, rest) = rest.split_once(") ")?;
    let (interface, frame) = rest.split_once(' ')?;
    let (id, data) = frame.split_once('#')?;
    let id = u16::from_str_radix(id, 16).ok()?;
    // An FD frame: `##`, one flags digit, the data.
    let (fd, data) = match data.strip_prefix('#') {
        Some(rest) => (true, rest.get(1..)?),
        None => (false, data),
    };
    if data.len() % 2 != 0 {
        return None;
    }
    let bytes = (0..data.len() / 2)
        .map(|i| u8::from_str_radix(data.get(2 * i..2 * i + 2)?, 16).ok())
        .collect::<Option<Vec<u8>>>()?;
    let frame = if fd {
        BusFrame::new_fd(id, &bytes)?
    } else {
        BusFrame::new_standard(id, &bytes)?
    };
    Some((time.parse().ok()?, interface.to_string(), frame))
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn formats_like_candump_l() {
        let at = UNIX_EPOCH + Duration::from_micros(1_700_000_000_123_456);
        let frame = BusFrame::new_standard(0x181, &[0xde, 0xad, 0x01]).unwrap();
        assert_eq!(
            log_line(at, "vcan0", &frame),
            "(1700000000.123456) vcan0 181#DEAD01"
        );
    }

    #[test]
    fn parses_its_own_lines() {
        let frame = BusFrame::new_standard(0x100, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        let line = log_line(UNIX_EPOCH + Duration::from_secs(5), "can0", &frame);
        let (t, iface, parsed) = parse_line(&line).unwrap();
        assert_eq!((t, iface.as_str(), parsed), (5.0, "can0", frame));
        assert_eq!(parse_line("garbage"), None);
    }

    #[test]
    fn fd_frames_are_written_and_read_in_candumps_fd_format() {
        let at = UNIX_EPOCH + Duration::from_micros(1_700_000_000_123_456);
        let bytes: Vec<u8> = (0..12).collect();
        let frame = BusFrame::new_fd(0x101, &bytes).unwrap();
        let line = log_line(at, "vcan0", &frame);
        assert_eq!(
            line,
            "(1700000000.123456) vcan0 101##5000102030405060708090A0B"
        );
        assert_eq!(parse_line(&line).unwrap().2, frame);
        // An 8-byte FD frame stays FD; a classic line stays classic.
        let short = BusFrame::new_fd(0x701, &[7; 8]).unwrap();
        assert!(parse_line(&log_line(at, "vcan0", &short))
            .unwrap()
            .2
            .is_fd());
        assert!(!parse_line("(1.000000) vcan0 701#0707").unwrap().2.is_fd());
        // Not an FD length.
        assert_eq!(
            parse_line("(1.000000) vcan0 101##1000102030405060708"),
            None
        );
    }
}
