//! The project's frame set, its per-frame analysis ([`super::analysis`]) and the
//! precedence-aware bound of one exchange.
//!
//! # The frame set
//!
//! [`ExchangeSpec::frame_set`] builds the damper bus for `N` nodes (ids from
//! `damper_protocol::id`, standard ids; on classic CAN all 8 data bytes, on CAN FD
//! ([`BusFormat::Fd`]) the FD Motion (12 bytes) and Force (24 bytes) and the other frames' 8
//! bytes, each at its worst-case FD length, [`crate::coupling::bus::budget::fd_frame_bits`]):
//!
//! | frame | id | period | jitter | deadline |
//! | --- | --- | --- | --- | --- |
//! | Motion n (host → node) | 0x100+n | T | 0 | 0.8 T |
//! | Force n (node → host) | 0x180+n | T | R(Motion n) + node execution | 0.8 T |
//! | ParamAck n | 0x580+n | [`PARAM_MIN_INTERARRIVAL_S`] | 0 | same |
//! | ParamRequest n | 0x600+n | [`PARAM_MIN_INTERARRIVAL_S`] | 0 | same |
//! | Heartbeat n | 0x700+n | 1 / `HEARTBEAT_RATE_HZ` | 0 | same |
//! | XcpCommand n (master → node) | 0x200+n | 1 / poll rate | 0 | same |
//! | XcpResponse n | 0x280+n | 1 / poll rate | R(XcpCommand n) + node execution | same |
//! | DAQ n.j, one per DAQ packet of an exchange | 0x280+n | T | as Force n | T |
//!
//! The XCP rows are there only with an XCP master ([`ExchangeSpec::xcp`], [`XcpTraffic`]):
//! commands and responses at the packet size (8 bytes classic, 64 FD), DAQ packets as long
//! as their ODTs. A node's response and DAQ packets share its response id, one FIFO queue
//! (each waits for the others, [`analyse`]). XCP frames are below Motion and Force, so for
//! the exchange they are lower frames like parameters and heartbeats: the longest of all
//! lower frames is the blocking `B` of the bound below.
//!
//! Jitters and deadlines of Motion and Force are relative to the exchange start (the instant
//! the host queues the Motions), so R(Force n) is the per-frame (Davis) bound of node n's
//! Motion-to-Force latency. The parameter frames are sporadic: the host sends one request per
//! node and waits for its acknowledge, and does so while configuring, not while exchanging;
//! modelling them as at most one of each per node every 10 ms is generous. Being lower priority
//! than Motion and Force they only block those. The node execution time is
//! [`NodeCost::MEASURED`] cycles at the node clock (the
//! measured figure of `firmware/exchange-cost.json`).
//!
//! # The exchange bound (precedence-aware)
//!
//! R(Force n) double-counts: its jitter already contains the Motions' interference, and Davis'
//! analysis then charges the Forces' interference on top as if the Motions could come again.
//! [`ExchangeSpec::exchange_bound`] uses the structure of one exchange instead. Assumptions:
//!
//! 1. At `t0` the host queues every node's Motion (its SocketCAN queue is FIFO, and it writes
//!    them in node order, which is also id order; it queues no parameter request during a run).
//!    Node n queues its Force `C_node` after Motion n has ended.
//! 2. The bus is non-preemptive fixed priority. Motion ids (0x100..0x13F) are above every Force
//!    id (0x180..), which are above every other frame (params and heartbeats, the "lower"
//!    frames, longest `B`).
//! 3. The previous exchange has ended before `t0` and the next one starts at `t0 + T`: checked,
//!    the bound must stay below T (else [`ExchangeVerdict::Infeasible`]).
//!
//! Argument. By 3, between `t0` and the end of the last Force no frame of another exchange
//! exists, so the bus carries only this exchange's 2N frames and lower frames. A lower frame can
//! start only when the bus is free and no exchange frame is pending. The Motions are pending from
//! `t0` until they are sent and outrank every Force, so the order is fixed: at most one lower
//! frame (started just before `t0`, blocking `b0 ≤ B`), then Motion 0..N−1 back to back, then the
//! Forces. Force n is released at `r_n = end(Motion n) + C_node`, in node order, and Force n
//! outranks Force n+1, so the Forces go in node order too. Before Force n the bus is either
//! still busy with an exchange frame (then Force n starts when it ends, no lower frame can get
//! in) or has gone free with Force n not yet queued; then a lower frame may start at any
//! instant up to `r_n`, and the worst is one starting just before `r_n`: Force n starts by
//! `r_n + B`. Hence `start(F_n) ≤ max(end(F_{n−1}), r_n + B)` when the bus can be free at
//! `r_n`, and `start(F_n) = end(F_{n−1})` when it cannot. Whether it can is decided on the
//! schedule without any blocking after `t0` (blocking only delays later frames, and `b0` shifts
//! every release and every end equally, so `end(F_{n−1}) − r_n` is smallest there). Every term
//! grows with `b0`, so `b0 = B`. The bound of node n is the end of Force n; each term is reached
//! by placing the lower frames just before `t0` and just before the `r_n` where the bus can be
//! free (within one bit time: the lower frame must start before the release). With 2 nodes at
//! 1 Mbit/s the bus never goes free before a Force is queued, so the bound is
//! `B + 4 C = 5 × 135 µs = 675 µs`, against R(Force 1) ≈ 1085 µs.
//!
//! Lower frames are assumed available at every such instant (their rates are not used), which
//! can only overestimate. Nothing in the argument needs the frames to be of one length, so it
//! holds on CAN FD as it stands, with C_Motion, C_Force and B each its own frame's time.

use damper_protocol::{FrameId, NodeId};

use super::analysis::{
    analyse, bit_time_ns, FrameResponse, Message, SetError, Verdict, BUSY_PERIOD_LIMIT_NS,
};
use super::daq_bound::DaqBound;
use crate::coupling::bus::budget::{frame_time_ns, BusFormat, HEARTBEAT_RATE_HZ};
use crate::coupling::bus::bus_link::LATE_AFTER_PERIOD_FRACTION;
use crate::coupling::bus::node_cost::NodeCost;
use crate::coupling::bus::xcp_traffic::{XcpTraffic, POLL_FRAME_BYTES};

/// Default node clock [Hz]: the STM32F405's 168 MHz.
pub const DEFAULT_NODE_CLOCK_HZ: f64 = 168e6;

/// Modelled minimum inter-arrival time of a node's ParamRequest and of its ParamAck [s].
pub const PARAM_MIN_INTERARRIVAL_S: f64 = 0.010;

/// Highest exchange rate [`highest_safe_rate_hz`] searches [Hz].
pub const MAX_SEARCHED_RATE_HZ: u32 = 1_000_000;

/// The bus and node configuration of one exchange rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExchangeSpec {
    /// Frame format (classic CAN or CAN FD with its data bitrate).
    pub format: BusFormat,
    /// Bitrate [bit/s] (the nominal one on CAN FD).
    pub bitrate: u32,
    /// Exchange rate [Hz].
    pub rate_hz: f64,
    /// Number of nodes (0..nodes).
    pub nodes: u32,
    /// Node core clock [Hz].
    pub node_clock_hz: f64,
    /// Node clock cycles per exchange (by default [`NodeCost::MEASURED`]).
    pub node_cycles_per_exchange: u32,
    /// An XCP master's traffic on each node (by default none).
    pub xcp: XcpTraffic,
}

/// Outcome of the exchange bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExchangeVerdict {
    /// Every Force ends within the late threshold (0.8 T).
    OnTime,
    /// Some Force may end after the late threshold, but within the period.
    Late,
    /// Some Force may end at or after the next exchange's start: the bound does not hold
    /// (the next exchange's Motions would interfere) and the rate cannot be carried.
    Infeasible,
}

/// The exchange bound of one node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeBound {
    /// Node index.
    pub node: u32,
    /// Latest end of the node's Motion, from the exchange start [ns].
    pub motion_end_ns: u64,
    /// Latest instant the node queues its Force [ns].
    pub force_queued_ns: u64,
    /// Latest end of the node's Force: its Motion-to-Force latency bound [ns].
    pub force_end_ns: u64,
    /// Whether a lower frame can block the Force again (the bus can be free when it is queued).
    pub blocked_again: bool,
}

/// The precedence-aware Motion-to-Force bound of one exchange.
#[derive(Debug, Clone, PartialEq)]
pub struct ExchangeBound {
    /// Per node, in node order.
    pub nodes: Vec<NodeBound>,
    /// Worst node's bound [ns].
    pub worst_ns: u64,
    /// Exchange period T [ns].
    pub period_ns: u64,
    /// Late threshold 0.8 T [ns].
    pub late_after_ns: u64,
    /// Blocking by a lower frame [ns].
    pub blocking_ns: u64,
    /// Node execution time per exchange [ns].
    pub node_execution_ns: u64,
    /// Outcome.
    pub verdict: ExchangeVerdict,
}

impl ExchangeBound {
    /// One line: the bound per node against 0.8 T.
    pub fn summary(&self) -> String {
        let per_node: Vec<String> = self
            .nodes
            .iter()
            .map(|n| format!("node {} {}", n.node, format_us(n.force_end_ns)))
            .collect();
        let verdict = match self.verdict {
            ExchangeVerdict::OnTime => "on time".to_string(),
            ExchangeVerdict::Late => "LATE".to_string(),
            ExchangeVerdict::Infeasible => format!(
                "INFEASIBLE (not below the {} period)",
                format_us(self.period_ns)
            ),
        };
        format!(
            "exchange bound (Motion queued to Force received, precedence-aware): {}; \
             late after {} (0.8 T): {verdict}",
            per_node.join(", "),
            format_us(self.late_after_ns),
        )
    }
}

/// `ns` as microseconds for reports ("675 us", "4.965 us").
pub fn format_us(ns: u64) -> String {
    if ns % 1000 == 0 {
        format!("{} us", ns / 1000)
    } else {
        let text = format!("{:.3}", ns as f64 / 1000.0);
        format!("{} us", text.trim_end_matches('0').trim_end_matches('.'))
    }
}

/// The full analysis of one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingAnalysis {
    /// Per-frame Davis analysis, priority order.
    pub frames: Vec<FrameResponse>,
    /// The precedence-aware exchange bound (the one decisions use).
    pub exchange: ExchangeBound,
    /// The precedence-aware end of each node's DAQ packets, with DAQ.
    pub daq: Option<DaqBound>,
}

impl TimingAnalysis {
    /// The per-frame (Davis) Motion-to-Force bound of each node: R of its Force, whose jitter
    /// holds R of its Motion and the node execution [ns]; `None` if unbounded.
    pub fn per_frame_bounds_ns(&self) -> Vec<Option<u64>> {
        (0..self.exchange.nodes.len())
            .map(|n| {
                let id = force_id(n as u32);
                self.frames
                    .iter()
                    .find(|f| f.message.id == id)
                    .and_then(|f| f.response_ns)
            })
            .collect()
    }

    /// The XCP frames' analyses (commands, responses, DAQ packets), priority order.
    pub fn xcp_frames(&self) -> impl Iterator<Item = &FrameResponse> {
        self.frames.iter().filter(|f| {
            matches!(
                FrameId::from_raw(f.message.id),
                Some(FrameId::XcpCommand(_) | FrameId::XcpResponse(_))
            )
        })
    }

    /// The poll frames' analyses (XCP commands and responses), priority order.
    pub fn poll_frames(&self) -> impl Iterator<Item = &FrameResponse> {
        self.xcp_frames()
            .filter(|f| !f.message.name.starts_with(DAQ_FRAME_NAME))
    }

    /// The poll frame with the least slack: `Some((R, D))`, `None` without polling; R is
    /// `None` when unbounded.
    pub fn poll_worst(&self) -> Option<(Option<u64>, u64)> {
        self.poll_frames()
            .map(|f| (f.response_ns, f.message.deadline_ns))
            .max_by_key(|&(r, d)| r.map_or(i128::MAX, |r| i128::from(r) - i128::from(d)))
    }

    /// Whether every poll frame meets its deadline (by the per-frame analysis) and every
    /// node's DAQ packets are sent within the exchange period (by the DAQ bound); true
    /// without XCP.
    pub fn xcp_on_time(&self) -> bool {
        self.poll_frames().all(|f| f.verdict == Verdict::Meets)
            && self.daq.as_ref().is_none_or(DaqBound::on_time)
    }
}

/// The name of a DAQ packet's row ("DAQ n.j").
pub const DAQ_FRAME_NAME: &str = "DAQ";

/// Queuing jitters of the frames that answer another, per node [ns].
#[derive(Debug, Default)]
struct Jitters {
    /// Of the Force and the DAQ packets: after the Motion.
    force_ns: Vec<u64>,
    /// Of the XCP response: after the XCP command.
    xcp_response_ns: Vec<u64>,
}

fn node_id(n: u32) -> NodeId {
    // The node count is checked against the id plan before this is called.
    u8::try_from(n)
        .ok()
        .and_then(NodeId::new)
        .unwrap_or(NodeId::FRONT)
}

fn motion_id(n: u32) -> u16 {
    FrameId::Motion(node_id(n)).raw()
}

fn force_id(n: u32) -> u16 {
    FrameId::Force(node_id(n)).raw()
}

fn period_of_rate_ns(rate_hz: f64) -> Option<u64> {
    let period = (1e9 / rate_hz).floor();
    (rate_hz.is_finite() && rate_hz > 0.0 && (1.0..1e18).contains(&period)).then_some(period as u64)
}

impl ExchangeSpec {
    /// The project defaults at this bitrate, rate and node count, on classic CAN.
    pub fn new(bitrate: u32, rate_hz: f64, nodes: u32) -> Self {
        Self {
            format: BusFormat::Classic,
            bitrate,
            rate_hz,
            nodes,
            node_clock_hz: DEFAULT_NODE_CLOCK_HZ,
            node_cycles_per_exchange: NodeCost::MEASURED.cycles_per_exchange,
            xcp: XcpTraffic::NONE,
        }
    }

    fn check(&self) -> Result<u64, SetError> {
        if self.nodes == 0 || self.nodes > u32::from(NodeId::MAX) + 1 {
            return Err(SetError::BadNodeCount(self.nodes));
        }
        if !(self.node_clock_hz.is_finite() && self.node_clock_hz > 0.0) {
            return Err(SetError::BadNodeClock(self.node_clock_hz));
        }
        if self.bitrate == 0 || matches!(self.format, BusFormat::Fd { data_bitrate: 0 }) {
            return Err(SetError::ZeroTime("bus (bitrate 0)".into()));
        }
        period_of_rate_ns(self.rate_hz).ok_or(SetError::BadRate(self.rate_hz))
    }

    /// Exchange period T [ns], rounded down.
    pub fn period_ns(&self) -> Result<u64, SetError> {
        self.check()
    }

    /// Node execution time per exchange, rounded up [ns].
    pub fn node_execution_ns(&self) -> u64 {
        let ns = (f64::from(self.node_cycles_per_exchange) * 1e9 / self.node_clock_hz).ceil();
        if (0.0..1e18).contains(&ns) {
            ns as u64
        } else {
            u64::MAX / 4
        }
    }

    /// Late threshold 0.8 T [ns], rounded down.
    fn late_after_ns(period_ns: u64) -> u64 {
        (period_ns as f64 * LATE_AFTER_PERIOD_FRACTION).floor() as u64
    }

    /// Worst-case time of a Motion frame [ns].
    pub fn motion_ns(&self) -> u64 {
        frame_time_ns(self.format, self.format.motion_bytes(), self.bitrate)
    }

    /// Worst-case time of a Force frame [ns].
    pub fn force_ns(&self) -> u64 {
        frame_time_ns(self.format, self.format.force_bytes(), self.bitrate)
    }

    /// Worst-case time of the longest lower frame [ns]: a parameter frame or heartbeat, or
    /// an XCP command, response or DAQ packet when there are any.
    pub fn lower_ns(&self) -> u64 {
        let mut bytes = self.format.other_bytes();
        if self.xcp.polls() {
            bytes = bytes.max(XcpTraffic::packet_bytes(self.format));
        }
        bytes = bytes.max(self.xcp.daq_packet_bytes(self.format));
        frame_time_ns(self.format, bytes, self.bitrate)
    }

    /// Worst-case time of a poll's XCP command or response [ns].
    pub(super) fn poll_frame_ns(&self) -> u64 {
        frame_time_ns(self.format, POLL_FRAME_BYTES, self.bitrate)
    }

    /// Worst-case time of a DAQ packet [ns].
    pub(super) fn daq_packet_ns(&self) -> u64 {
        frame_time_ns(
            self.format,
            self.xcp.daq_packet_bytes(self.format),
            self.bitrate,
        )
    }

    /// The master's poll period [ns] (at least 1 ns).
    pub(super) fn poll_period_ns(&self) -> u64 {
        period_of_rate_ns(self.xcp.poll_rate_hz).unwrap_or(1)
    }

    /// The frame set, with the Forces' (and DAQ packets') and the XCP responses' jitters
    /// given per node.
    fn frames_with_jitters(&self, period_ns: u64, jitters: &Jitters) -> Vec<Message> {
        let frame = |name: String,
                     id: u16,
                     transmission_ns: u64,
                     period_ns: u64,
                     jitter_ns: u64,
                     deadline_ns: u64| Message {
            name,
            id,
            transmission_ns,
            period_ns,
            jitter_ns,
            deadline_ns,
        };
        let (c_motion, c_force, c_lower) = (self.motion_ns(), self.force_ns(), self.lower_ns());
        let late = Self::late_after_ns(period_ns);
        let param_ns = (PARAM_MIN_INTERARRIVAL_S * 1e9) as u64;
        let heartbeat_ns = (1e9 / HEARTBEAT_RATE_HZ) as u64;
        let mut frames = Vec::new();
        for n in 0..self.nodes {
            let node = node_id(n);
            let jitter = jitters.force_ns.get(n as usize).copied().unwrap_or(0);
            frames.push(frame(
                format!("Motion {n}"),
                motion_id(n),
                c_motion,
                period_ns,
                0,
                late,
            ));
            frames.push(frame(
                format!("Force {n}"),
                force_id(n),
                c_force,
                period_ns,
                jitter,
                late,
            ));
            frames.push(frame(
                format!("ParamAck {n}"),
                FrameId::ParamAck(node).raw(),
                c_lower,
                param_ns,
                0,
                param_ns,
            ));
            frames.push(frame(
                format!("ParamRequest {n}"),
                FrameId::ParamRequest(node).raw(),
                c_lower,
                param_ns,
                0,
                param_ns,
            ));
            frames.push(frame(
                format!("Heartbeat {n}"),
                FrameId::Heartbeat(node).raw(),
                c_lower,
                heartbeat_ns,
                0,
                heartbeat_ns,
            ));
            let response_jitter = jitters.xcp_response_ns.get(n as usize).copied();
            frames.extend(self.xcp_frames(n, period_ns, jitter, response_jitter.unwrap_or(0)));
        }
        frames
    }

    /// Node `n`'s XCP frames: the master's command and the node's response once per poll
    /// period (the response queued `response_jitter_ns` after the poll), and the DAQ packets
    /// of every exchange, queued with the Force (`daq_jitter_ns` after the exchange start),
    /// due before the next exchange's.
    fn xcp_frames(
        &self,
        n: u32,
        period_ns: u64,
        daq_jitter_ns: u64,
        response_jitter_ns: u64,
    ) -> Vec<Message> {
        let node = node_id(n);
        let (command_id, response_id) = (
            FrameId::XcpCommand(node).raw(),
            FrameId::XcpResponse(node).raw(),
        );
        let mut frames = Vec::new();
        if self.xcp.polls() {
            let (c, poll) = (self.poll_frame_ns(), self.poll_period_ns());
            frames.push(Message {
                name: format!("XcpCommand {n}"),
                id: command_id,
                transmission_ns: c,
                period_ns: poll,
                jitter_ns: 0,
                deadline_ns: poll,
            });
            frames.push(Message {
                name: format!("XcpResponse {n}"),
                id: response_id,
                transmission_ns: c,
                period_ns: poll,
                jitter_ns: response_jitter_ns,
                deadline_ns: poll,
            });
        }
        let daq_ns = self.daq_packet_ns();
        for packet in 0..self.xcp.daq_packets_per_event(self.format) {
            frames.push(Message {
                name: format!("{DAQ_FRAME_NAME} {n}.{packet}"),
                id: response_id,
                transmission_ns: daq_ns,
                period_ns,
                jitter_ns: daq_jitter_ns,
                deadline_ns: period_ns,
            });
        }
        frames
    }

    /// The frame set with each Force's (and DAQ packet's) jitter = R(Motion n) + node
    /// execution, and each XCP response's = R(XCP command n) + node execution.
    pub fn frame_set(&self) -> Result<Vec<Message>, SetError> {
        let period_ns = self.check()?;
        let first = analyse(
            &self.frames_with_jitters(period_ns, &Jitters::default()),
            self.bit_time(),
        )?;
        let after = |id: u16| {
            let response = first
                .iter()
                .find(|f| f.message.id == id)
                .and_then(|f| f.response_ns);
            // An unbounded frame makes its answer unbounded: a jitter at the busy-period
            // limit does that.
            response.map_or(BUSY_PERIOD_LIMIT_NS, |r| {
                r.saturating_add(self.node_execution_ns())
            })
        };
        let jitters = Jitters {
            force_ns: (0..self.nodes).map(|n| after(motion_id(n))).collect(),
            xcp_response_ns: (0..self.nodes)
                .map(|n| after(FrameId::XcpCommand(node_id(n)).raw()))
                .collect(),
        };
        Ok(self.frames_with_jitters(period_ns, &jitters))
    }

    fn bit_time(&self) -> u64 {
        bit_time_ns(self.bitrate)
    }

    /// The precedence-aware exchange bound (see the module documentation).
    pub fn exchange_bound(&self) -> Result<ExchangeBound, SetError> {
        let period_ns = self.check()?;
        let c_motion = self.motion_ns();
        let c_force = self.force_ns();
        // The longest lower frame (param, heartbeat, XCP).
        let blocking = self.lower_ns();
        let c_node = self.node_execution_ns();

        // Motions back to back after the blocking at t0.
        let mut free = blocking;
        let mut motion_end = Vec::with_capacity(self.nodes as usize);
        for _ in 0..self.nodes {
            free = free.saturating_add(c_motion);
            motion_end.push(free);
        }
        // `free_min`: the schedule with no blocking after t0; `upper`: the bound.
        let mut free_min = free;
        let mut upper = free;
        let mut nodes = Vec::with_capacity(self.nodes as usize);
        for (n, &end) in (0..self.nodes).zip(&motion_end) {
            let queued = end.saturating_add(c_node);
            let blocked_again = queued >= free_min;
            free_min = free_min.max(queued).saturating_add(c_force);
            let start = if blocked_again {
                upper.max(queued.saturating_add(blocking))
            } else {
                upper
            };
            upper = start.saturating_add(c_force);
            nodes.push(NodeBound {
                node: n,
                motion_end_ns: end,
                force_queued_ns: queued,
                force_end_ns: upper,
                blocked_again,
            });
        }
        let worst_ns = nodes.iter().map(|n| n.force_end_ns).max().unwrap_or(0);
        let late_after_ns = Self::late_after_ns(period_ns);
        let verdict = if worst_ns >= period_ns {
            ExchangeVerdict::Infeasible
        } else if worst_ns > late_after_ns {
            ExchangeVerdict::Late
        } else {
            ExchangeVerdict::OnTime
        };
        Ok(ExchangeBound {
            nodes,
            worst_ns,
            period_ns,
            late_after_ns,
            blocking_ns: blocking,
            node_execution_ns: c_node,
            verdict,
        })
    }

    /// The analyses: per frame, the exchange bound and, with DAQ, the DAQ bound.
    pub fn analyse(&self) -> Result<TimingAnalysis, SetError> {
        let frames = analyse(&self.frame_set()?, self.bit_time())?;
        Ok(TimingAnalysis {
            frames,
            exchange: self.exchange_bound()?,
            daq: self.daq_bound()?,
        })
    }
}

/// The highest whole exchange rate [Hz] up to [`MAX_SEARCHED_RATE_HZ`] whose exchange bound is
/// on time (within 0.8 T), for `spec` with its rate replaced; `None` if not even 1 Hz is.
/// Bisection over a predicate that is monotone in the rate (the bound does not grow with it
/// while T shrinks), at most 21 steps.
pub fn highest_safe_rate_hz(spec: &ExchangeSpec) -> Option<u32> {
    highest_rate_hz(spec, |at| {
        at.exchange_bound()
            .is_ok_and(|b| b.verdict == ExchangeVerdict::OnTime)
    })
}

/// The highest whole rate [Hz] up to [`MAX_SEARCHED_RATE_HZ`] at which `on_time` holds for
/// `spec` with its rate replaced; `None` if not even at 1 Hz. Bisection, at most 21 steps:
/// `on_time` must be monotone in the rate (true up to some rate, false above).
pub fn highest_rate_hz(
    spec: &ExchangeSpec,
    on_time: impl Fn(&ExchangeSpec) -> bool,
) -> Option<u32> {
    let at = |rate: u32| {
        on_time(&ExchangeSpec {
            rate_hz: f64::from(rate),
            ..*spec
        })
    };
    if !at(1) {
        return None;
    }
    if at(MAX_SEARCHED_RATE_HZ) {
        return Some(MAX_SEARCHED_RATE_HZ);
    }
    let (mut good, mut bad) = (1u32, MAX_SEARCHED_RATE_HZ);
    while bad - good > 1 {
        let mid = good + (bad - good) / 2;
        if at(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    Some(good)
}

#[cfg(test)]
mod tests {
    use super::super::analysis::{Unbounded, Verdict};
    use super::super::simulator::{simulate, Job, Rng, MS, US};
    use super::*;

    #[test]
    fn bad_specs_are_errors() {
        assert!(spec_834(1_000_000, 0.0, 2).analyse().is_err());
        assert!(spec_834(1_000_000, 1e12, 2).analyse().is_err());
        assert!(spec_834(1_000_000, 1000.0, 0).analyse().is_err());
        assert!(spec_834(1_000_000, 1000.0, 65).analyse().is_err());
        let bad_clock = ExchangeSpec {
            node_clock_hz: f64::NAN,
            ..spec_834(1_000_000, 1000.0, 2)
        };
        assert!(bad_clock.analyse().is_err());
    }

    /// The project's frame set with the node taking 834 cycles an exchange (4.965 us at
    /// 168 MHz): a fixed figure, so that the expected times below do not move with each new
    /// measurement of the node.
    fn spec_834(bitrate: u32, rate_hz: f64, nodes: u32) -> ExchangeSpec {
        ExchangeSpec {
            node_cycles_per_exchange: 834,
            ..ExchangeSpec::new(bitrate, rate_hz, nodes)
        }
    }

    fn response(analysis: &TimingAnalysis, id: u16) -> &FrameResponse {
        analysis.frames.iter().find(|f| f.message.id == id).unwrap()
    }

    #[test]
    fn node_execution_is_the_measured_cost_at_168_mhz() {
        let spec = ExchangeSpec::new(1_000_000, 1000.0, 2);
        let cycles = u64::from(NodeCost::MEASURED.cycles_per_exchange);
        assert_eq!(spec.node_execution_ns(), (cycles * 1000).div_ceil(168));
        let given = ExchangeSpec {
            node_cycles_per_exchange: 834,
            ..spec
        };
        assert_eq!(given.node_execution_ns(), 4_965);
    }

    #[test]
    fn two_nodes_at_1_khz_1_mbit_bound_675_us_on_time_while_per_frame_sums_exceed_0_8_t() {
        let analysis = spec_834(1_000_000, 1000.0, 2).analyse().unwrap();
        let ids: Vec<u16> = analysis.frames.iter().map(|f| f.message.id).collect();
        assert_eq!(
            ids,
            [0x100, 0x101, 0x180, 0x181, 0x580, 0x581, 0x600, 0x601, 0x700, 0x701]
        );
        assert_eq!(response(&analysis, 0x100).response_ns, Some(270 * US));
        assert_eq!(response(&analysis, 0x101).response_ns, Some(405 * US));
        let force0 = response(&analysis, 0x180);
        assert_eq!(force0.message.jitter_ns, 270 * US + 4_965);
        assert_eq!(force0.response_ns, Some(814_965));
        assert_eq!(force0.verdict, Verdict::MissesDeadline);
        let force1 = response(&analysis, 0x181);
        assert_eq!(force1.message.jitter_ns, 405 * US + 4_965);
        assert_eq!(force1.response_ns, Some(1_084_965));
        assert_eq!(
            analysis.per_frame_bounds_ns(),
            [Some(814_965), Some(1_084_965)]
        );
        // The heartbeats, lowest, wait for everything but are far inside 100 ms.
        assert_eq!(response(&analysis, 0x701).verdict, Verdict::Meets);

        let exchange = &analysis.exchange;
        assert_eq!(exchange.blocking_ns, 135 * US);
        assert_eq!(exchange.nodes[0].force_end_ns, 540 * US);
        assert_eq!(exchange.nodes[1].force_end_ns, 675 * US);
        assert!(exchange.nodes.iter().all(|n| !n.blocked_again));
        assert_eq!(exchange.worst_ns, 675 * US);
        assert_eq!(exchange.late_after_ns, 800 * US);
        assert_eq!(exchange.verdict, ExchangeVerdict::OnTime);
    }

    #[test]
    fn two_nodes_at_2_khz_1_mbit_are_infeasible() {
        let analysis = spec_834(1_000_000, 2000.0, 2).analyse().unwrap();
        assert_eq!(analysis.exchange.worst_ns, 675 * US);
        assert_eq!(analysis.exchange.period_ns, 500 * US);
        assert_eq!(analysis.exchange.verdict, ExchangeVerdict::Infeasible);
        // Motions alone fit; with the Forces the level needs 108 % of the bus.
        assert_eq!(response(&analysis, 0x101).response_ns, Some(405 * US));
        assert!(matches!(
            response(&analysis, 0x181).verdict,
            Verdict::Unbounded(Unbounded::Overloaded { .. })
        ));
    }

    #[test]
    fn at_500_kbit_two_nodes_fit_neither_1_khz_nor_2_khz() {
        for rate in [1000.0, 2000.0] {
            let analysis = spec_834(500_000, rate, 2).analyse().unwrap();
            assert_eq!(analysis.exchange.blocking_ns, 270 * US);
            assert_eq!(analysis.exchange.worst_ns, 1_350 * US);
            assert_eq!(analysis.exchange.verdict, ExchangeVerdict::Infeasible);
        }
        let analysis = spec_834(500_000, 1000.0, 2).analyse().unwrap();
        assert_eq!(response(&analysis, 0x100).response_ns, Some(540 * US));
        assert_eq!(response(&analysis, 0x101).response_ns, Some(810 * US));
        assert!(matches!(
            response(&analysis, 0x181).verdict,
            Verdict::Unbounded(Unbounded::Overloaded { .. })
        ));
    }

    #[test]
    fn highest_safe_rates() {
        let rate = |bitrate, nodes| highest_safe_rate_hz(&spec_834(bitrate, 1.0, nodes));
        // 0.8 / 675 us, 0.8 / 1215 us, 0.8 / 1350 us.
        assert_eq!(rate(1_000_000, 2), Some(1185));
        assert_eq!(rate(1_000_000, 4), Some(658));
        assert_eq!(rate(500_000, 2), Some(592));
        let hopeless = ExchangeSpec {
            node_clock_hz: 1e-3,
            ..spec_834(1_000_000, 1.0, 2)
        };
        assert_eq!(highest_safe_rate_hz(&hopeless), None);
    }

    #[test]
    fn a_single_node_can_be_blocked_again_while_it_computes() {
        let exchange = spec_834(1_000_000, 1000.0, 1).exchange_bound().unwrap();
        assert!(exchange.nodes[0].blocked_again);
        assert_eq!(
            exchange.worst_ns,
            135 * US + 135 * US + 4_965 + 135 * US + 135 * US
        );
    }

    /// Simulates `exchanges` exchanges of `spec`: Motions queued at each t0, each Force queued
    /// `C_node` after its Motion ends, plus the lower frames `lower` (id, release). Returns
    /// the worst Force end − t0 per node.
    fn simulate_exchanges(spec: &ExchangeSpec, exchanges: u64, lower: Vec<(u16, u64)>) -> Vec<u64> {
        let period = spec.period_ns().unwrap();
        let (c_motion, c_force) = (spec.motion_ns(), spec.force_ns());
        let c_node = spec.node_execution_ns();
        let mut jobs: Vec<Job> = lower
            .into_iter()
            .map(|(id, release)| Job {
                release,
                id,
                transmission: spec.lower_ns(),
                origin: release,
            })
            .collect();
        for k in 0..exchanges {
            let t0 = k * period + 10 * MS;
            for n in 0..spec.nodes {
                jobs.push(Job {
                    release: t0,
                    id: motion_id(n),
                    transmission: c_motion,
                    origin: t0,
                });
            }
        }
        let sent = simulate(jobs, |done| {
            let id = done.job.id;
            if (0x100..0x140).contains(&id) {
                vec![Job {
                    release: done.end + c_node,
                    id: id - 0x100 + 0x180,
                    transmission: c_force,
                    origin: done.job.origin,
                }]
            } else {
                Vec::new()
            }
        });
        let mut worst = vec![0; spec.nodes as usize];
        for s in sent.iter().filter(|s| (0x180..0x1c0).contains(&s.job.id)) {
            let n = usize::from(s.job.id - 0x180);
            worst[n] = worst[n].max(s.end - s.job.origin);
        }
        worst
    }

    fn configurations() -> Vec<ExchangeSpec> {
        let slow_node = ExchangeSpec {
            node_clock_hz: 1e6,
            ..spec_834(1_000_000, 500.0, 2)
        };
        let mid_node = ExchangeSpec {
            node_clock_hz: 1.2e6,
            ..spec_834(500_000, 300.0, 3)
        };
        let fd = |data_bitrate: u32, rate_hz: f64, nodes: u32| ExchangeSpec {
            format: BusFormat::Fd { data_bitrate },
            ..spec_834(1_000_000, rate_hz, nodes)
        };
        vec![
            spec_834(1_000_000, 1000.0, 2),
            spec_834(1_000_000, 1000.0, 1),
            fd(5_000_000, 2000.0, 2),
            fd(5_000_000, 1000.0, 4),
            fd(2_000_000, 1000.0, 2),
            spec_834(1_000_000, 600.0, 4),
            spec_834(500_000, 500.0, 2),
            slow_node,
            mid_node,
        ]
    }

    #[test]
    fn simulated_exchanges_stay_within_both_bounds_over_random_phasings() {
        let mut rng = Rng(0x0dd_ba11_2024);
        for spec in configurations() {
            let analysis = spec.analyse().unwrap();
            assert_ne!(
                analysis.exchange.verdict,
                ExchangeVerdict::Infeasible,
                "{spec:?}"
            );
            let davis = analysis.per_frame_bounds_ns();
            let period = analysis.exchange.period_ns;
            let exchanges = 400;
            let horizon = exchanges * period + 20 * MS;
            for _ in 0..20 {
                let mut lower = Vec::new();
                for n in 0..spec.nodes {
                    let node = node_id(n);
                    let heartbeat = FrameId::Heartbeat(node).raw();
                    let mut at = rng.range(0, 100 * MS);
                    while at < horizon {
                        lower.push((heartbeat, at));
                        at += 100 * MS;
                    }
                    for id in [
                        FrameId::ParamAck(node).raw(),
                        FrameId::ParamRequest(node).raw(),
                    ] {
                        let mut at = rng.range(0, 10 * MS);
                        while at < horizon {
                            lower.push((id, at));
                            at += 10 * MS + rng.range(0, 2 * period);
                        }
                    }
                }
                let worst = simulate_exchanges(&spec, exchanges, lower);
                for (n, &simulated) in worst.iter().enumerate() {
                    let bound = analysis.exchange.nodes[n].force_end_ns;
                    assert!(
                        simulated <= bound,
                        "{spec:?} node {n}: {simulated} > {bound}"
                    );
                    if let Some(per_frame) = davis[n] {
                        assert!(
                            simulated <= per_frame,
                            "{spec:?} node {n}: {simulated} > Davis {per_frame}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_critical_instant_reaches_the_exchange_bound_within_one_bit() {
        for spec in configurations() {
            let exchange = spec.exchange_bound().unwrap();
            let (c_lower, c_motion) = (spec.lower_ns(), spec.motion_ns());
            let c_node = spec.node_execution_ns();
            let t0 = 10 * MS;
            // A lower frame queued just before t0, and one just before each Force that can
            // find the bus free. Their releases follow the simulated Motion ends, so the
            // scenario is built by running the bus once with Forces only.
            let motions_end: Vec<u64> = (0..u64::from(spec.nodes))
                .map(|n| t0 - 1 + c_lower + c_motion * (n + 1))
                .collect();
            let mut lower = vec![(0x7ff, t0 - 1)];
            for (n, node) in exchange.nodes.iter().enumerate() {
                if node.blocked_again {
                    lower.push((0x7fe - n as u16, motions_end[n] + c_node - 1));
                }
            }
            let worst = simulate_exchanges(&spec, 1, lower);
            let bit = bit_time_ns(spec.bitrate);
            for (n, &simulated) in worst.iter().enumerate() {
                let bound = exchange.nodes[n].force_end_ns;
                assert!(
                    simulated <= bound && bound - simulated <= bit,
                    "{spec:?} node {n}: simulated {simulated}, bound {bound}"
                );
            }
        }
    }

    fn fd(nodes: u32, rate_hz: f64) -> ExchangeSpec {
        ExchangeSpec {
            format: BusFormat::Fd {
                data_bitrate: 5_000_000,
            },
            ..spec_834(1_000_000, rate_hz, nodes)
        }
    }

    #[test]
    fn fd_two_nodes_at_1_khz_bound_365_us() {
        // B = 56.6 us (an 8-byte FD frame), Motions 64.6 us back to back (end 121.2, 185.8),
        // each node queues its Force 4.965 us after its Motion, while the bus is still busy:
        // Forces of 89.6 us end at 275.4 and 365.0 us.
        let spec = fd(2, 1000.0);
        assert_eq!(
            (spec.lower_ns(), spec.motion_ns(), spec.force_ns()),
            (56_600, 64_600, 89_600)
        );
        let exchange = spec.exchange_bound().unwrap();
        let ends: Vec<u64> = exchange.nodes.iter().map(|n| n.force_end_ns).collect();
        assert_eq!(ends, [275_400, 365_000]);
        assert!(exchange.nodes.iter().all(|n| !n.blocked_again));
        assert_eq!(exchange.verdict, ExchangeVerdict::OnTime);
    }

    #[test]
    fn fd_highest_safe_rates() {
        // 0.8 T >= 365.0 us: T >= 456.25 us; four nodes 56.6 + 4 × 64.6 + 4 × 89.6 = 673.4 us:
        // T >= 841.75 us.
        assert_eq!(highest_safe_rate_hz(&fd(2, 1000.0)), Some(2191));
        assert_eq!(highest_safe_rate_hz(&fd(4, 1000.0)), Some(1188));
        // Classic CAN for comparison: 1,185 and 658 Hz.
        assert_eq!(
            highest_safe_rate_hz(&spec_834(1_000_000, 1000.0, 2)),
            Some(1185)
        );
    }

    #[test]
    fn a_zero_data_bitrate_is_an_error() {
        let spec = ExchangeSpec {
            format: BusFormat::Fd { data_bitrate: 0 },
            ..spec_834(1_000_000, 1000.0, 2)
        };
        assert!(matches!(spec.exchange_bound(), Err(SetError::ZeroTime(_))));
    }

    #[test]
    fn microseconds_read_cleanly() {
        assert_eq!(format_us(675_000), "675 us");
        assert_eq!(format_us(4_965), "4.965 us");
        assert_eq!(format_us(814_960), "814.96 us");
    }
}
