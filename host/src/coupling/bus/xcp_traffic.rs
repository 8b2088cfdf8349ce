//! The frames an XCP master adds to the bus (docs/design.md §6.3-6.4): a command and its
//! response per poll on each node's XCP ids (`damper_protocol::FrameId::XcpCommand` 0x200+n,
//! `XcpResponse` 0x280+n, both below every Motion and Force in priority), and the DAQ packets
//! each node sends on its response id at every "exchange" event.
//!
//! A DAQ list of `daq_words_per_node` measurement words (4 bytes each, the memory map's
//! `WORD_BYTES`) is packed into ODTs of at most the packet size less the identifier byte:
//! one word an ODT on classic CAN (8-byte packets), 15 on CAN FD (64-byte packets); each ODT
//! is one data packet. A poll's command and response are counted as 8-byte frames (a
//! SHORT_UPLOAD or GET_STATUS and its answer, as a calibration tool polls), and the longest
//! frame a master may send (the packet size: a DOWNLOAD filling it) as a frame that can block
//! the exchange once.

use damper_firmware::xcp::map::WORD_BYTES;
use damper_firmware::xcp::packet::{CLASSIC_MAX_PACKET_BYTES, MAX_PACKET_BYTES};

use super::budget::BusFormat;

/// The default DAQ list of a node: its force and its valve opening, on "exchange".
pub const DEFAULT_DAQ_WORDS_PER_NODE: u32 = 2;

/// Bytes of a poll's command and of its response on the bus.
pub const POLL_FRAME_BYTES: u32 = 8;

/// The default poll rate of a calibration master: one command and its response per node
/// every 100 ms [Hz].
pub const DEFAULT_POLL_RATE_HZ: f64 = 10.0;

/// An XCP master's traffic on each node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XcpTraffic {
    /// Command-response pairs per second on each node [Hz] (0: no polling).
    pub poll_rate_hz: f64,
    /// Measurement words each node samples on every exchange (0: no DAQ).
    pub daq_words_per_node: u32,
}

impl XcpTraffic {
    /// No XCP master on the bus.
    pub const NONE: Self = Self {
        poll_rate_hz: 0.0,
        daq_words_per_node: 0,
    };

    /// A master polling at [`DEFAULT_POLL_RATE_HZ`] with the default DAQ list running.
    pub const DEFAULT: Self = Self {
        poll_rate_hz: DEFAULT_POLL_RATE_HZ,
        daq_words_per_node: DEFAULT_DAQ_WORDS_PER_NODE,
    };

    /// Whether any XCP frame is on the bus.
    pub fn is_active(&self) -> bool {
        self.polls() || self.daq_words_per_node > 0
    }

    /// Whether the master polls.
    pub fn polls(&self) -> bool {
        self.poll_rate_hz > 0.0
    }

    /// The same traffic without DAQ.
    pub fn without_daq(&self) -> Self {
        Self {
            daq_words_per_node: 0,
            ..*self
        }
    }

    /// Bytes of the longest command or response packet: the longest the format carries.
    pub fn packet_bytes(format: BusFormat) -> u32 {
        match format {
            BusFormat::Classic => CLASSIC_MAX_PACKET_BYTES as u32,
            BusFormat::Fd { .. } => MAX_PACKET_BYTES as u32,
        }
    }

    /// Measurement words one DAQ packet carries (after its identifier byte).
    fn words_per_packet(format: BusFormat) -> u32 {
        (Self::packet_bytes(format) - 1) / WORD_BYTES
    }

    /// DAQ packets each node sends per exchange.
    pub fn daq_packets_per_event(&self, format: BusFormat) -> u32 {
        self.daq_words_per_node
            .div_ceil(Self::words_per_packet(format))
    }

    /// Bytes of the longest DAQ packet: the identifier and the words of a full ODT (0 when
    /// there is no DAQ).
    pub fn daq_packet_bytes(&self, format: BusFormat) -> u32 {
        if self.daq_words_per_node == 0 {
            return 0;
        }
        1 + WORD_BYTES * self.daq_words_per_node.min(Self::words_per_packet(format))
    }

    /// One line for reports.
    pub fn describe(&self, format: BusFormat) -> String {
        let poll = if self.polls() {
            format!(
                "a command and its response per node at {} Hz ({POLL_FRAME_BYTES} bytes each; \
                 the longest XCP frame {} bytes)",
                self.poll_rate_hz,
                Self::packet_bytes(format)
            )
        } else {
            "no polling".to_string()
        };
        let daq = if self.daq_words_per_node > 0 {
            format!(
                "DAQ of {} words per node on \"exchange\": {} packet(s) of up to {} bytes per node per exchange",
                self.daq_words_per_node,
                self.daq_packets_per_event(format),
                self.daq_packet_bytes(format)
            )
        } else {
            "no DAQ".to_string()
        };
        format!("XCP: {poll}; {daq}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FD: BusFormat = BusFormat::Fd {
        data_bitrate: 5_000_000,
    };

    #[test]
    fn the_default_daq_list_is_two_classic_packets_or_one_fd_packet() {
        let daq = XcpTraffic::DEFAULT;
        assert_eq!(daq.daq_packets_per_event(BusFormat::Classic), 2);
        assert_eq!(daq.daq_packet_bytes(BusFormat::Classic), 5);
        assert_eq!(daq.daq_packets_per_event(FD), 1);
        assert_eq!(daq.daq_packet_bytes(FD), 9);
    }

    #[test]
    fn words_are_packed_whole_into_odts() {
        let daq = |words| XcpTraffic {
            poll_rate_hz: 0.0,
            daq_words_per_node: words,
        };
        // 15 words fill one FD packet (61 bytes), the 16th opens a second.
        assert_eq!(daq(15).daq_packets_per_event(FD), 1);
        assert_eq!(daq(15).daq_packet_bytes(FD), 61);
        assert_eq!(daq(16).daq_packets_per_event(FD), 2);
        assert_eq!(daq(3).daq_packets_per_event(BusFormat::Classic), 3);
        assert_eq!(daq(0).daq_packets_per_event(FD), 0);
        assert_eq!(daq(0).daq_packet_bytes(FD), 0);
        assert!(!XcpTraffic::NONE.is_active());
        assert!(daq(1).is_active());
    }
}
