//! Bus-time budget of the frame set (docs/design.md §6): whether the exchanges fit the
//! bitrate at the exchange rate, checked before a run starts. Classic CAN, or CAN FD with
//! bit-rate switching ([`BusFormat`]).

use damper_protocol::fd;

use super::xcp_traffic::{XcpTraffic, POLL_FRAME_BYTES};

/// Worst-case length of a classic CAN data frame with an 11-bit id and `data_bytes` bytes,
/// stuff bits included (Tindell/Davis): 34 + 8s + 13 + floor((34 + 8s - 1) / 4) bits.
pub fn frame_bits(data_bytes: u32) -> u32 {
    let stuffable = 34 + 8 * data_bytes;
    stuffable + 13 + (stuffable - 1) / 4
}

/// The frame format of a bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusFormat {
    /// Classic CAN: 8-byte frames at one bitrate.
    Classic,
    /// CAN FD with bit-rate switching: the arbitration phase at the nominal bitrate, the data
    /// phase at `data_bitrate`; the exchange's frames are the FD set (`damper_protocol::fd`),
    /// parameter frames and heartbeats their 8-byte payloads in FD frames.
    Fd {
        /// Data-phase bitrate [bit/s].
        data_bitrate: u32,
    },
}

/// Bits of a worst-case CAN FD data frame with an 11-bit id, by the rate they are sent at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FdFrameBits {
    /// Data bytes on the wire (the payload rounded up to a DLC length).
    pub data_bytes: u32,
    /// Bits at the nominal bitrate: the arbitration phase and the frame's end.
    pub nominal: u32,
    /// Bits at the data bitrate.
    pub data: u32,
}

impl FdFrameBits {
    /// All bits of the frame.
    pub fn total(&self) -> u32 {
        self.nominal + self.data
    }
}

/// Bits before the data field that take part in dynamic stuffing in an FD frame with an
/// 11-bit id: SOF, id (11), RRS, IDE, FDF, res, BRS, ESI, DLC (4).
const FD_HEADER_BITS: u32 = 22;
/// The part of [`FD_HEADER_BITS`] sent at the nominal bitrate: SOF to BRS.
const FD_ARBITRATION_BITS: u32 = 17;
/// The end of a frame at the nominal bitrate: CRC delimiter, ACK slot, ACK delimiter, EOF (7),
/// intermission (3).
const FD_END_BITS: u32 = 13;

/// Worst-case bits of a CAN FD data frame with an 11-bit id, bit-rate switching on and
/// `payload_bytes` bytes (rounded up to the next DLC length: 12, 16, 20, 24, 32, 48, 64; more
/// than 64 counts as 64), after the frame format of ISO 11898-1:2015 as the Linux kernel's
/// `include/linux/can/length.h` counts it (`can_frame_bits`):
///
/// - dynamic stuffing over the 22 header bits and the data, SOF to the end of the data field:
///   at most one stuff bit every 4 bits after the first, ⌊(22 + 8s − 1) / 4⌋;
/// - the CRC field, fixed stuffing: the stuff count (3-bit count and parity, 4), the CRC (17
///   bits up to 16 data bytes, else 21) and a fixed stuff bit before the stuff count and after
///   every 4 bits (6 with CRC-17, 7 with CRC-21);
/// - the CRC delimiter, ACK slot and delimiter, EOF and intermission, 13 bits.
///
/// The arbitration phase (SOF to BRS, 17 bits and at most ⌊(17 − 1) / 4⌋ = 4 of the stuff
/// bits) and the frame's end (from the CRC delimiter, 13 bits) are at the nominal bitrate, the
/// rest at the data bitrate. The CRC delimiter, whose sample point switches the rate back, is
/// counted whole at the nominal rate: a bound. 64 bytes give 712 bits, the kernel's
/// `CANFD_FRAME_LEN_MAX_BITS_STUFFING`.
pub fn fd_frame_bits(payload_bytes: u32) -> FdFrameBits {
    let data_bytes =
        fd::frame::padded_len(payload_bytes as usize).unwrap_or(fd::frame::MAX_PAYLOAD_LEN) as u32;
    let stuffed = FD_HEADER_BITS + 8 * data_bytes;
    let dynamic_stuff = (stuffed - 1) / 4;
    let arbitration_stuff = (FD_ARBITRATION_BITS - 1) / 4;
    let (crc, fixed_stuff) = if data_bytes <= 16 { (17, 6) } else { (21, 7) };
    FdFrameBits {
        data_bytes,
        nominal: FD_ARBITRATION_BITS + arbitration_stuff + FD_END_BITS,
        data: (stuffed - FD_ARBITRATION_BITS)
            + (dynamic_stuff - arbitration_stuff)
            + 4
            + crc
            + fixed_stuff,
    }
}

/// Worst-case time of a data frame of `data_bytes` bytes on a bus of this format at the
/// nominal `bitrate`, rounded up [ns] (a zero bitrate gives `u64::MAX`).
pub fn frame_time_ns(format: BusFormat, data_bytes: u32, bitrate: u32) -> u64 {
    let ns = |bits: u32, rate: u32| -> u64 {
        if rate == 0 {
            return u64::MAX;
        }
        (u64::from(bits) * 1_000_000_000).div_ceil(u64::from(rate))
    };
    match format {
        BusFormat::Classic => ns(frame_bits(data_bytes), bitrate),
        BusFormat::Fd { data_bitrate } => {
            let bits = fd_frame_bits(data_bytes);
            // Each phase rounded up on its own: the sum can only be later than exact.
            ns(bits.nominal, bitrate).saturating_add(ns(bits.data, data_bitrate))
        }
    }
}

impl BusFormat {
    /// Data bytes of a Motion frame.
    pub fn motion_bytes(self) -> u32 {
        match self {
            Self::Classic => damper_protocol::PAYLOAD_LEN as u32,
            Self::Fd { .. } => fd::motion::LEN as u32,
        }
    }

    /// Data bytes of a Force frame.
    pub fn force_bytes(self) -> u32 {
        match self {
            Self::Classic => damper_protocol::PAYLOAD_LEN as u32,
            Self::Fd { .. } => fd::force::LEN as u32,
        }
    }

    /// Data bytes of every other frame (parameter frames, heartbeats): 8 in both formats.
    pub fn other_bytes(self) -> u32 {
        damper_protocol::PAYLOAD_LEN as u32
    }
}

/// Heartbeats per second per node.
pub const HEARTBEAT_RATE_HZ: f64 = 10.0;

/// The budget of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Frame format.
    pub format: BusFormat,
    /// Bitrate [bit/s] (the nominal one on CAN FD).
    pub bitrate: u32,
    /// Exchange rate [Hz].
    pub rate_hz: f64,
    /// Number of nodes.
    pub nodes: u32,
    /// Bus time of one exchange step (a Motion and a Force per node) [s].
    pub step_bus_time_s: f64,
    /// Exchange period [s].
    pub period_s: f64,
    /// Share of the bus used, heartbeats and XCP included.
    pub utilisation: f64,
    /// The XCP master's traffic counted.
    pub xcp: XcpTraffic,
    /// Share of the bus the XCP commands and responses take.
    pub xcp_poll_share: f64,
    /// Share of the bus the DAQ packets take.
    pub daq_share: f64,
}

impl Budget {
    /// The budget of `nodes` nodes exchanging at `rate_hz` on a classic `bitrate` bus.
    pub fn new(bitrate: u32, rate_hz: f64, nodes: u32) -> Self {
        Self::with_format(BusFormat::Classic, bitrate, rate_hz, nodes)
    }

    /// The budget of `nodes` nodes exchanging at `rate_hz` on a bus of `format` at the
    /// (nominal) `bitrate`.
    pub fn with_format(format: BusFormat, bitrate: u32, rate_hz: f64, nodes: u32) -> Self {
        Self::with_xcp(format, bitrate, rate_hz, nodes, XcpTraffic::NONE)
    }

    /// The same with an XCP master's traffic on each node ([`XcpTraffic`]).
    pub fn with_xcp(
        format: BusFormat,
        bitrate: u32,
        rate_hz: f64,
        nodes: u32,
        xcp: XcpTraffic,
    ) -> Self {
        let seconds = |bytes: u32| frame_time_ns(format, bytes, bitrate) as f64 / 1e9;
        let step_bus_time_s = match format {
            // (The classic figure as it always was: 2N frames of the same length.)
            BusFormat::Classic => f64::from(2 * nodes) * seconds(8),
            BusFormat::Fd { .. } => {
                f64::from(nodes) * (seconds(format.motion_bytes()) + seconds(format.force_bytes()))
            }
        };
        let mut budget = Self {
            format,
            bitrate,
            rate_hz,
            nodes,
            step_bus_time_s,
            period_s: 1.0 / rate_hz,
            utilisation: 0.0,
            xcp,
            xcp_poll_share: 0.0,
            daq_share: 0.0,
        };
        budget.xcp_poll_share = budget.poll_share();
        budget.daq_share = budget.daq_event_time_s() * rate_hz;
        budget.utilisation = step_bus_time_s * rate_hz
            + budget.heartbeat_share()
            + budget.xcp_poll_share
            + budget.daq_share;
        budget
    }

    /// Seconds of one frame of `bytes` data bytes on this bus.
    fn frame_s(&self, bytes: u32) -> f64 {
        frame_time_ns(self.format, bytes, self.bitrate) as f64 / 1e9
    }

    /// Share of the bus the XCP commands and their responses take.
    fn poll_share(&self) -> f64 {
        if !self.xcp.polls() {
            return 0.0;
        }
        let pair_s = 2.0 * self.frame_s(POLL_FRAME_BYTES);
        f64::from(self.nodes) * self.xcp.poll_rate_hz * pair_s
    }

    /// Bus time of every node's DAQ packets of one exchange [s].
    fn daq_event_time_s(&self) -> f64 {
        let packets = self.xcp.daq_packets_per_event(self.format);
        if packets == 0 {
            return 0.0;
        }
        f64::from(self.nodes * packets) * self.frame_s(self.xcp.daq_packet_bytes(self.format))
    }

    /// The share of the bus without the DAQ packets.
    pub fn utilisation_without_daq(&self) -> f64 {
        self.utilisation - self.daq_share
    }

    /// Share of the bus the heartbeats take.
    fn heartbeat_share(&self) -> f64 {
        let frame_s = match self.format {
            BusFormat::Classic => f64::from(frame_bits(8)) / f64::from(self.bitrate),
            BusFormat::Fd { .. } => {
                frame_time_ns(self.format, self.format.other_bytes(), self.bitrate) as f64 / 1e9
            }
        };
        f64::from(self.nodes) * HEARTBEAT_RATE_HZ * frame_s
    }

    /// Whether every step's frames fit inside its period.
    pub fn fits(&self) -> bool {
        self.utilisation <= 1.0
    }

    /// The highest exchange rate that fits [Hz] (the DAQ packets grow with the rate).
    pub fn max_rate_hz(&self) -> f64 {
        (1.0 - self.heartbeat_share() - self.xcp_poll_share)
            / (self.step_bus_time_s + self.daq_event_time_s())
    }

    /// A human-readable report.
    pub fn report(&self) -> String {
        let BusFormat::Fd { data_bitrate } = self.format else {
            return format!(
                "frame: {} bits worst case ({:.0} us at {} bit/s); step: {} frames = {:.0} us of a {:.0} us period; \
                 {}; highest rate within the bus-load limit {:.0} Hz: {}",
                frame_bits(8),
                f64::from(frame_bits(8)) / f64::from(self.bitrate) * 1e6,
                self.bitrate,
                2 * self.nodes,
                self.step_bus_time_s * 1e6,
                self.period_s * 1e6,
                self.load_text(),
                self.max_rate_hz(),
                if self.fits() { "fits" } else { "DOES NOT FIT" }
            );
        };
        let frame = |name: &str, bytes: u32| {
            let bits = fd_frame_bits(bytes);
            format!(
                "{name} {} bytes: {} + {} = {} bits, {:.1} us",
                bits.data_bytes,
                bits.nominal,
                bits.data,
                bits.total(),
                frame_time_ns(self.format, bytes, self.bitrate) as f64 / 1e3
            )
        };
        format!(
            "CAN FD, arbitration {} bit/s, data {data_bitrate} bit/s; worst-case frames (nominal + data-phase bits): \
             {}, {}, {}; step: {} frames = {:.1} us of a {:.0} us period; {}; \
             highest rate within the bus-load limit {:.0} Hz: {}",
            self.bitrate,
            frame("Motion", self.format.motion_bytes()),
            frame("Force", self.format.force_bytes()),
            frame("parameter/heartbeat", self.format.other_bytes()),
            2 * self.nodes,
            self.step_bus_time_s * 1e6,
            self.period_s * 1e6,
            self.load_text(),
            self.max_rate_hz(),
            if self.fits() { "fits" } else { "DOES NOT FIT" }
        )
    }

    /// The bus load, and with an XCP master its parts: without DAQ and the DAQ's share.
    fn load_text(&self) -> String {
        if !self.xcp.is_active() {
            return format!(
                "bus load {:.1} % incl. heartbeats",
                self.utilisation * 100.0
            );
        }
        format!(
            "bus load {:.1} % incl. heartbeats and XCP (without DAQ {:.1} %, of it XCP commands \
             and responses {:.1} %; DAQ {:.1} %)",
            self.utilisation * 100.0,
            self.utilisation_without_daq() * 100.0,
            self.xcp_poll_share * 100.0,
            self.daq_share * 100.0
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_byte_frame_is_135_bits() {
        assert_eq!(frame_bits(8), 135);
        assert_eq!(frame_bits(0), 34 + 13 + 8);
    }

    #[test]
    fn two_nodes_fit_1_khz_but_not_2_khz_at_1_mbit() {
        let one = Budget::new(1_000_000, 1000.0, 2);
        assert!((one.step_bus_time_s - 540e-6).abs() < 1e-9);
        assert!(one.fits());
        assert!(!Budget::new(1_000_000, 2000.0, 2).fits());
    }

    #[test]
    fn even_1_khz_does_not_fit_at_500_kbit() {
        assert!(!Budget::new(500_000, 1000.0, 2).fits());
    }

    /// Worst cases counted by hand, field by field (ISO 11898-1:2015 frame format):
    /// nominal = SOF 1 + id 11 + RRS, IDE, FDF, res, BRS 5 + 4 stuff bits + CRC delimiter,
    /// ACK slot, ACK delimiter 3 + EOF 7 + intermission 3 = 34;
    /// data = ESI 1 + DLC 4 + 8s + (⌊(22 + 8s − 1) / 4⌋ − 4) dynamic stuff bits + stuff
    /// count 4 + CRC (17 | 21) + fixed stuff bits (6 | 7).
    #[test]
    fn fd_frames_have_the_hand_counted_worst_case_bits() {
        let cases = [
            // (payload, bytes on the wire, data-phase bits)
            (0, 0, 5 + (5 - 4) + 4 + 17 + 6),           // 33
            (8, 8, 5 + 64 + (21 - 4) + 4 + 17 + 6),     // 113
            (12, 12, 5 + 96 + (29 - 4) + 4 + 17 + 6),   // 153: our Motion
            (16, 16, 5 + 128 + (37 - 4) + 4 + 17 + 6),  // 193: the last with CRC-17
            (17, 20, 5 + 160 + (45 - 4) + 4 + 21 + 7),  // 238: rounded up to 20, CRC-21
            (24, 24, 5 + 192 + (53 - 4) + 4 + 21 + 7),  // 278: our Force
            (64, 64, 5 + 512 + (133 - 4) + 4 + 21 + 7), // 678
        ];
        for (payload, bytes, data) in cases {
            let bits = fd_frame_bits(payload);
            assert_eq!(
                (bits.data_bytes, bits.nominal, bits.data),
                (bytes, 34, data),
                "{payload} bytes"
            );
        }
        // The Linux kernel's CANFD_FRAME_LEN_MAX_BITS_STUFFING (11-bit id, 64 bytes).
        assert_eq!(fd_frame_bits(64).total(), 712);
        assert_eq!(fd_frame_bits(65), fd_frame_bits(64));
    }

    #[test]
    fn fd_frame_times_split_the_phases_between_the_bitrates() {
        let fd = BusFormat::Fd {
            data_bitrate: 5_000_000,
        };
        // 34 us of arbitration and end at 1 Mbit/s, 200 ns per data-phase bit.
        assert_eq!(frame_time_ns(fd, 12, 1_000_000), 34_000 + 153 * 200);
        assert_eq!(frame_time_ns(fd, 24, 1_000_000), 34_000 + 278 * 200);
        assert_eq!(frame_time_ns(fd, 8, 1_000_000), 34_000 + 113 * 200);
        // Without a faster data phase, FD frames are longer than classic ones (8 bytes).
        let slow = BusFormat::Fd {
            data_bitrate: 1_000_000,
        };
        assert_eq!(frame_time_ns(slow, 8, 1_000_000), 147_000);
        assert_eq!(frame_time_ns(BusFormat::Classic, 8, 1_000_000), 135_000);
    }

    #[test]
    fn fd_budget_of_two_nodes_at_1_and_5_mbit() {
        let fd = BusFormat::Fd {
            data_bitrate: 5_000_000,
        };
        let budget = Budget::with_format(fd, 1_000_000, 1000.0, 2);
        // 2 × (64.6 + 89.6) us per step; heartbeats 20 × 56.6 us per second.
        assert!((budget.step_bus_time_s - 308.4e-6).abs() < 1e-12);
        assert!((budget.utilisation - (0.3084 + 20.0 * 56.6e-6)).abs() < 1e-9);
        assert!((budget.max_rate_hz() - (1.0 - 20.0 * 56.6e-6) / 308.4e-6).abs() < 1e-6);
        assert!(budget.fits());
        assert!(!Budget::with_format(fd, 1_000_000, 4000.0, 2).fits());
    }
}
