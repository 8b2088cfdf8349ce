//! Bus-time budget of the frame set (docs/design.md §6): whether the exchanges fit the
//! bitrate at the exchange rate, checked before a run starts.

/// Worst-case length of a classic CAN data frame with an 11-bit id and `data_bytes` bytes,
/// stuff bits included (Tindell/Davis): 34 + 8s + 13 + floor((34 + 8s - 1) / 4) bits.
pub fn frame_bits(data_bytes: u32) -> u32 {
    let stuffable = 34 + 8 * data_bytes;
    stuffable + 13 + (stuffable - 1) / 4
}

/// Heartbeats per second per node.
pub const HEARTBEAT_RATE_HZ: f64 = 10.0;

/// The budget of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Bitrate [bit/s].
    pub bitrate: u32,
    /// Exchange rate [Hz].
    pub rate_hz: f64,
    /// Number of nodes.
    pub nodes: u32,
    /// Bus time of one exchange step (a Motion and a Force per node) [s].
    pub step_bus_time_s: f64,
    /// Exchange period [s].
    pub period_s: f64,
    /// Share of the bus used, heartbeats included.
    pub utilisation: f64,
}

impl Budget {
    /// The budget of `nodes` nodes exchanging at `rate_hz` on a `bitrate` bus.
    pub fn new(bitrate: u32, rate_hz: f64, nodes: u32) -> Self {
        let frame_s = f64::from(frame_bits(8)) / f64::from(bitrate);
        let step_bus_time_s = f64::from(2 * nodes) * frame_s;
        let heartbeat_share = f64::from(nodes) * HEARTBEAT_RATE_HZ * frame_s;
        Self {
            bitrate,
            rate_hz,
            nodes,
            step_bus_time_s,
            period_s: 1.0 / rate_hz,
            utilisation: step_bus_time_s * rate_hz + heartbeat_share,
        }
    }

    /// Whether every step's frames fit inside its period.
    pub fn fits(&self) -> bool {
        self.utilisation <= 1.0
    }

    /// The highest exchange rate that fits [Hz].
    pub fn max_rate_hz(&self) -> f64 {
        let frame_s = f64::from(frame_bits(8)) / f64::from(self.bitrate);
        let heartbeat_share = f64::from(self.nodes) * HEARTBEAT_RATE_HZ * frame_s;
        (1.0 - heartbeat_share) / self.step_bus_time_s
    }

    /// A human-readable report.
    pub fn report(&self) -> String {
        format!(
            "frame: {} bits worst case ({:.0} us at {} bit/s); step: {} frames = {:.0} us of a {:.0} us period; \
             bus load {:.1} % incl. heartbeats; highest rate {:.0} Hz: {}",
            frame_bits(8),
            f64::from(frame_bits(8)) / f64::from(self.bitrate) * 1e6,
            self.bitrate,
            2 * self.nodes,
            self.step_bus_time_s * 1e6,
            self.period_s * 1e6,
            self.utilisation * 100.0,
            self.max_rate_hz(),
            if self.fits() { "fits" } else { "DOES NOT FIT" }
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
}
