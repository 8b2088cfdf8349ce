//! What the emulator reports: the events log (`--events`, JSON lines) and the statistics
//! written at exit (`--stats`), gathered by one [`Recorder`] as the machine runs.

use std::collections::{HashMap, VecDeque};
use std::io::Write;

use serde_json::{json, Value};

use crate::bxcan::{Frame, Reception};
use crate::clock::{self, Cycles};

const MOTION_BASE: u32 = 0x100;
const FORCE_BASE: u32 = 0x180;
const PARAM_REQUEST_BASE: u32 = 0x600;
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

/// Percentiles of a set of cycle counts.
fn summary(values: &[Cycles]) -> Value {
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    let at = |q: f64| -> Value {
        if sorted.is_empty() {
            return Value::Null;
        }
        let index = ((sorted.len() as f64 * q).ceil() as usize).clamp(1, sorted.len()) - 1;
        json!(sorted[index])
    };
    json!({"p50": at(0.5), "p99": at(0.99), "max": sorted.last(), "count": sorted.len()})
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
    passed_by_id: HashMap<u32, u64>,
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
    pub response_cycles: Vec<Cycles>,
    /// Cycles the CAN1_RX0 activation that answered a Motion took, entry included.
    pub cycles_per_exchange: Vec<Cycles>,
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
            passed_by_id: HashMap::new(),
            fifo_overruns: 0,
            frames_sent: 0,
            force_frames_sent: 0,
            iwdg_resets: 0,
            motion_arrivals: VecDeque::new(),
            response_cycles: Vec::new(),
            cycles_per_exchange: Vec::new(),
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
                *self.passed_by_id.entry(frame.id).or_default() += 1;
                if !frame.extended && (MOTION_BASE..MOTION_BASE + 0x40).contains(&frame.id) {
                    self.motion_arrivals.push_back((frame.id, at));
                }
            }
            Reception::Overrun { .. } => {
                *self.passed_by_id.entry(frame.id).or_default() += 1;
                self.fifo_overruns += 1;
            }
            Reception::NotListening | Reception::Rejected => {}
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
        self.response_cycles.push(at - rx_cycles);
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
                    .push((at - entered) / u64::from(forces));
            }
        }
    }

    /// A reset: Motion frames in flight are lost with the FIFO.
    pub fn reset(&mut self) {
        self.motion_arrivals.clear();
        self.rx_handler = None;
    }

    /// Frames accepted into a FIFO whose id the node does not own.
    pub fn foreign_passed(&self) -> u64 {
        let owned = |id: u32| match self.node {
            Some(node) => id == MOTION_BASE + node || id == PARAM_REQUEST_BASE + node,
            None => false,
        };
        self.passed_by_id
            .iter()
            .filter(|(&id, _)| !owned(id))
            .map(|(_, n)| n)
            .sum()
    }

    /// Frames accepted into a FIFO.
    pub fn passed_filters(&self) -> u64 {
        self.passed_by_id.values().sum()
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
        let mut per_exchange = summary(&self.cycles_per_exchange);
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
            "response_cycles": summary(&self.response_cycles),
            "cycles_per_exchange": per_exchange,
            "unmodelled_access": self.unmodelled_access,
        })
    }
}
