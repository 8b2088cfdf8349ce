//! What the emulator reports: the events log (`--events`, JSON lines) and the statistics
//! written at exit (`--stats`), gathered by one [`Recorder`] as the machine runs.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Write;

use serde_json::{json, Value};

use crate::bxcan::{Frame, Reception};
use crate::clock::{self, Cycles};

const MOTION_BASE: u32 = 0x100;
const FORCE_BASE: u32 = 0x180;
const PARAM_REQUEST_BASE: u32 = 0x600;
const XCP_COMMAND_BASE: u32 = 0x200;
const HEARTBEAT_BASE: u32 = 0x700;

/// An event of the emulated board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// The reset vector was entered (power-on or IWDG reset).
    Boot,
    /// The independent watchdog reset the MCU.
    IwdgReset,
    /// TIM3 CH1 duty (the valve opening) changed.
    PwmDuty(f64),
    /// The status LED (PC1) changed.
    Led(bool),
    /// The bxCAN synchronised to the bus at this bit rate.
    CanSync(u32),
    /// A Motion frame was answered: its arrival in the FIFO and the Force's transmit request.
    #[allow(missing_docs)]
    Exchange {
        rx_cycles: Cycles,
        tx_cycles: Cycles,
    },
}

impl Event {
    fn to_json(self, at: Cycles) -> Value {
        let t_ns = clock::to_ns(at);
        match self {
            Event::Boot => json!({"t_ns": t_ns, "event": "boot"}),
            Event::IwdgReset => json!({"t_ns": t_ns, "event": "iwdg_reset"}),
            Event::PwmDuty(duty) => json!({"t_ns": t_ns, "event": "pwm_duty", "duty": duty}),
            Event::Led(on) => json!({"t_ns": t_ns, "event": "led", "on": on}),
            Event::CanSync(bitrate) => {
                json!({"t_ns": t_ns, "event": "can_sync", "bitrate": bitrate})
            }
            Event::Exchange {
                rx_cycles,
                tx_cycles,
            } => json!({
                "t_ns": t_ns, "event": "exchange", "rx_cycles": rx_cycles, "tx_cycles": tx_cycles
            }),
        }
    }
}

/// Cycle counts as a histogram: memory bounded by the distinct values, not by the run's length.
#[derive(Clone, Debug, Default)]
pub struct Histogram {
    counts: BTreeMap<Cycles, u64>,
    total: u64,
}

impl Histogram {
    /// Adds one value.
    pub fn add(&mut self, value: Cycles) {
        self.add_times(value, 1);
    }

    /// Adds `value` `times` times.
    pub fn add_times(&mut self, value: Cycles, times: u64) {
        *self.counts.entry(value).or_default() += times;
        self.total += times;
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The nearest-rank `q` quantile (0 < q <= 1), None when empty.
    pub fn quantile(&self, q: f64) -> Option<Cycles> {
        let rank = ((self.total as f64 * q).ceil() as u64).clamp(1, self.total.max(1));
        let mut seen = 0;
        self.counts.iter().find_map(|(&value, &n)| {
            seen += n;
            (seen >= rank).then_some(value)
        })
    }

    /// `{p50, p99, max, count}`.
    fn summary(&self) -> Value {
        json!({
            "p50": self.quantile(0.5), "p99": self.quantile(0.99),
            "max": self.counts.keys().next_back(), "count": self.total
        })
    }
}

/// Motion arrivals kept for pairing with their Force: more are never pending on a FIFO of 3.
const ARRIVALS_KEPT: usize = 64;
/// The bases of the ids a node owns (its Motion, parameter request and XCP command).
const OWNED_BASES: [u32; 3] = [MOTION_BASE, PARAM_REQUEST_BASE, XCP_COMMAND_BASE];

/// Ids a node may own: Motion, parameter request and XCP command of nodes 0..=63.
fn may_be_owned(id: u32) -> bool {
    OWNED_BASES
        .iter()
        .any(|base| (*base..*base + 0x40).contains(&id))
}

/// Collects events and statistics.
pub struct Recorder {
    events_out: Option<Box<dyn Write>>,
    /// Events kept in memory (tests read them), when enabled.
    pub kept: Option<Vec<(Cycles, Event)>>,
    /// Node id given on the command line; else inferred from the frames the board sends.
    pub node: Option<u32>,
    /// Frames read off the bus.
    pub bus_frames: u64,
    /// Frames accepted into a FIFO, and of them those on ids a node may own, by id.
    passed: u64,
    passed_ownable: HashMap<u32, u64>,
    /// Frames that overran a full FIFO.
    pub fifo_overruns: u64,
    /// Frames the board put on the bus.
    pub frames_sent: u64,
    /// Force frames among them.
    pub force_frames_sent: u64,
    /// Resets by the independent watchdog.
    pub iwdg_resets: u64,
    motion_arrivals: VecDeque<(u32, Cycles)>,
    /// Cycles from a Motion's arrival to its Force's transmit request, per exchange.
    pub response_cycles: Histogram,
    /// Per answered Motion: the cycles of the CAN1_RX0 activation that answered it, entry
    /// included, shared among the Motions it answered (one, unless frames queued up).
    pub cycles_per_exchange: Histogram,
    rx_handler: Option<(Cycles, u32)>,
    /// The unmodelled access that stopped the emulator.
    pub unmodelled_access: Option<String>,
    write_error: Option<std::io::Error>,
}

impl Recorder {
    /// A recorder writing events to `events_out` (if any), keeping them in memory if `keep`.
    pub fn new(events_out: Option<Box<dyn Write>>, keep: bool, node: Option<u32>) -> Self {
        Self {
            events_out,
            kept: keep.then(Vec::new),
            node,
            bus_frames: 0,
            passed: 0,
            passed_ownable: HashMap::new(),
            fifo_overruns: 0,
            frames_sent: 0,
            force_frames_sent: 0,
            iwdg_resets: 0,
            motion_arrivals: VecDeque::new(),
            response_cycles: Histogram::default(),
            cycles_per_exchange: Histogram::default(),
            rx_handler: None,
            unmodelled_access: None,
            write_error: None,
        }
    }

    /// Records `event` at cycle `at`.
    pub fn event(&mut self, at: Cycles, event: Event) {
        if let Some(out) = self.events_out.as_mut() {
            if let Err(e) = writeln!(out, "{}", event.to_json(at)) {
                self.write_error.get_or_insert(e);
            }
        }
        if let Some(kept) = self.kept.as_mut() {
            kept.push((at, event));
        }
    }

    /// A frame read off the bus and what the controller did with it.
    pub fn frame_received(&mut self, frame: &Frame, reception: Reception, at: Cycles) {
        self.bus_frames += 1;
        match reception {
            Reception::Stored { .. } => {
                self.count_passed(frame);
                if !frame.extended && (MOTION_BASE..MOTION_BASE + 0x40).contains(&frame.id) {
                    if self.motion_arrivals.len() == ARRIVALS_KEPT {
                        self.motion_arrivals.pop_front();
                    }
                    self.motion_arrivals.push_back((frame.id, at));
                }
            }
            Reception::Overrun { .. } => {
                self.count_passed(frame);
                self.fifo_overruns += 1;
            }
            Reception::NotListening | Reception::Rejected => {}
        }
    }

    fn count_passed(&mut self, frame: &Frame) {
        self.passed += 1;
        if !frame.extended && may_be_owned(frame.id) {
            *self.passed_ownable.entry(frame.id).or_default() += 1;
        }
    }

    /// A frame the board put on the bus.
    pub fn frame_sent(&mut self, frame: &Frame) {
        self.frames_sent += 1;
        let is_in = |base: u32| !frame.extended && (base..base + 0x40).contains(&frame.id);
        if is_in(FORCE_BASE) {
            self.force_frames_sent += 1;
        }
        for base in [FORCE_BASE, HEARTBEAT_BASE] {
            if is_in(base) && self.node.is_none() {
                self.node = Some(frame.id - base);
            }
        }
    }

    /// The firmware requested transmission of a frame with standard id `id` at cycle `at`.
    pub fn transmit_requested(&mut self, id: u32, at: Cycles) {
        if !(FORCE_BASE..FORCE_BASE + 0x40).contains(&id) {
            return;
        }
        let motion = id - FORCE_BASE + MOTION_BASE;
        let Some(index) = self.motion_arrivals.iter().position(|&(m, _)| m == motion) else {
            return;
        };
        let Some((_, rx_cycles)) = self.motion_arrivals.remove(index) else {
            return;
        };
        // Arrivals before this one that were never answered are dropped.
        self.motion_arrivals
            .retain(|&(m, at)| m != motion || at > rx_cycles);
        self.response_cycles.add(at - rx_cycles);
        self.event(
            at,
            Event::Exchange {
                rx_cycles,
                tx_cycles: at,
            },
        );
        if let Some((_, forces)) = self.rx_handler.as_mut() {
            *forces += 1;
        }
    }

    /// CAN1_RX0 was entered at cycle `at` (before the entry's own cycles).
    pub fn rx_handler_entered(&mut self, at: Cycles) {
        self.rx_handler = Some((at, 0));
    }

    /// CAN1_RX0 returned at cycle `at`.
    pub fn rx_handler_returned(&mut self, at: Cycles) {
        if let Some((entered, forces)) = self.rx_handler.take() {
            if forces > 0 {
                self.cycles_per_exchange
                    .add_times((at - entered) / u64::from(forces), u64::from(forces));
            }
        }
    }

    /// A reset: Motion frames in flight are lost with the FIFO.
    pub fn reset(&mut self) {
        self.motion_arrivals.clear();
        self.rx_handler = None;
    }

    /// Frames accepted into a FIFO whose id the node does not own (all, while the node is
    /// not known).
    pub fn foreign_passed(&self) -> u64 {
        let owned = |id: u32| self.passed_ownable.get(&id).copied().unwrap_or(0);
        let owned = self.node.map_or(0, |node| {
            OWNED_BASES.iter().map(|base| owned(base + node)).sum()
        });
        self.passed - owned
    }

    /// Frames accepted into a FIFO (an overrunning one included, stored or not).
    pub fn passed_filters(&self) -> u64 {
        self.passed
    }

    /// Flushes the events file; an earlier write error is returned.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if let Some(e) = self.write_error.take() {
            return Err(e);
        }
        self.events_out.as_mut().map_or(Ok(()), |out| out.flush())
    }

    /// The statistics object of `--stats`.
    pub fn stats(&self) -> Value {
        let mut per_exchange = self.cycles_per_exchange.summary();
        if let Value::Object(map) = &mut per_exchange {
            map.remove("p99");
        }
        json!({
            "node": self.node,
            "bus_frames": self.bus_frames,
            "passed_filters": self.passed_filters(),
            "foreign_passed": self.foreign_passed(),
            "fifo_overruns": self.fifo_overruns,
            "frames_sent": self.frames_sent,
            "force_frames_sent": self.force_frames_sent,
            "iwdg_resets": self.iwdg_resets,
            "response_cycles": self.response_cycles.summary(),
            "cycles_per_exchange": per_exchange,
            "unmodelled_access": self.unmodelled_access,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let mut histogram = Histogram::default();
        for value in (1..=200).rev() {
            histogram.add(value);
        }
        let s = histogram.summary();
        assert_eq!(
            (s["p50"].clone(), s["p99"].clone(), s["max"].clone()),
            (json!(100), json!(198), json!(200))
        );
        assert_eq!(Histogram::default().summary()["p50"], Value::Null);
    }

    #[test]
    fn a_force_request_pairs_with_its_nodes_oldest_motion() {
        let mut log = Recorder::new(None, true, None);
        let motion = |id| Frame::standard(id, &[0; 8]);
        let stored = Reception::Stored {
            fifo: 0,
            filter_index: 0,
        };
        log.frame_received(&motion(0x101), stored, 50);
        log.frame_received(&motion(0x100), stored, 100);
        log.transmit_requested(0x180, 1100);
        log.transmit_requested(0x181, 1200);
        log.transmit_requested(0x180, 1300); // no Motion left for node 0: not an exchange
        assert_eq!(log.response_cycles.count(), 2);
        assert_eq!(
            (
                log.response_cycles.quantile(0.5),
                log.response_cycles.quantile(1.0)
            ),
            (Some(1000), Some(1150))
        );
        let sent = Frame::standard(0x700, &[0; 8]);
        log.frame_sent(&sent);
        assert_eq!(log.node, Some(0), "node from the heartbeat's id");
        assert_eq!(
            log.foreign_passed(),
            1,
            "node 1's Motion is foreign to node 0"
        );
    }

    #[test]
    fn an_activation_that_answers_two_motions_counts_for_both() {
        let mut log = Recorder::new(None, false, Some(0));
        let stored = Reception::Stored {
            fifo: 0,
            filter_index: 0,
        };
        log.frame_received(&Frame::standard(0x100, &[0; 8]), stored, 100);
        log.rx_handler_entered(100);
        log.frame_received(&Frame::standard(0x100, &[1; 8]), stored, 600);
        log.transmit_requested(0x180, 1100);
        log.transmit_requested(0x180, 1900);
        log.rx_handler_returned(2100);
        assert_eq!(log.cycles_per_exchange.count(), 2);
        assert_eq!(
            log.cycles_per_exchange.quantile(1.0),
            Some(1000),
            "2,000 cycles shared by two"
        );
        assert_eq!(log.response_cycles.quantile(1.0), Some(1300));
    }
}
