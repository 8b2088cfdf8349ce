//! A fault-injecting transport, in the manner of smoltcp's fault injector: it wraps any
//! [`Transport`] and, by rates and a seed (ChaCha8, so the same seed gives the same faults),
//! drops, duplicates, delays, reorders and corrupts frames in both directions (bit flips,
//! wrong length, wrong id), adds foreign traffic, and drops bursts. It counts every fault it
//! injects, so that a run's counters can be reconciled against them.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use damper_protocol::fd::frame::{dlc_of_len, len_of_dlc};

use super::{BusFrame, FrameFormat, Received, Transport};
use crate::coupling::LinkError;

/// Probabilities of each fault per frame (0..1), and the burst length.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultRates {
    /// Frame lost.
    pub drop: f64,
    /// Frame delivered twice.
    pub duplicate: f64,
    /// Frame held back and delivered after the next receive wait (late).
    pub delay: f64,
    /// Frame swapped with the next one in the same direction.
    pub reorder: f64,
    /// One random bit of the payload flipped.
    pub bit_flip: f64,
    /// Payload cut to a random shorter length.
    pub wrong_length: f64,
    /// Identifier replaced by another of the protocol's ids.
    pub wrong_id: f64,
    /// A foreign frame (id 0x050, random payload) added after this one.
    pub foreign: f64,
    /// Start of a burst: this and the next `burst_length - 1` frames lost.
    pub burst: f64,
    /// Frames lost per burst.
    pub burst_length: u32,
}

/// What the injector did, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct InjectedFaults {
    /// Frames that passed through the injector (before faults).
    pub frames_in: u64,
    /// Frames it delivered (after faults, duplicates and foreign frames included).
    pub frames_out: u64,
    /// Frames dropped (single drops and bursts).
    pub dropped: u64,
    /// Frames duplicated.
    pub duplicated: u64,
    /// Frames delayed.
    pub delayed: u64,
    /// Frames reordered.
    pub reordered: u64,
    /// Frames with a bit flipped.
    pub bit_flips: u64,
    /// Frames cut short.
    pub wrong_length: u64,
    /// Frames with a wrong id.
    pub wrong_id: u64,
    /// Foreign frames added.
    pub foreign: u64,
    /// Bursts started.
    pub bursts: u64,
    /// Protocol frames (foreign ones not counted) delivered host -> nodes.
    pub delivered_to_nodes: u64,
    /// Protocol frames delivered nodes -> host.
    pub delivered_to_host: u64,
    /// Frames with a flipped bit or a wrong length delivered host -> nodes (copies counted).
    pub corrupted_to_nodes: u64,
    /// Frames with a flipped bit or a wrong length delivered nodes -> host (copies counted).
    pub corrupted_to_host: u64,
}

/// Ids a wrong-id fault picks from: every id of the protocol for nodes 0 and 1.
const PROTOCOL_IDS: [u16; 10] = [
    0x100, 0x101, 0x180, 0x181, 0x600, 0x601, 0x580, 0x581, 0x700, 0x701,
];
/// Id of injected foreign traffic (not one of the protocol's).
pub const FOREIGN_ID: u16 = 0x050;

/// A frame in flight and whether it was corrupted.
type Tagged = (BusFrame, bool);

#[derive(Debug)]
struct Direction {
    held: Option<Tagged>,
    delayed: VecDeque<Tagged>,
    burst_left: u32,
}

impl Direction {
    fn new() -> Self {
        Self {
            held: None,
            delayed: VecDeque::new(),
            burst_left: 0,
        }
    }
}

/// The faults of one link (both directions), drawn from a seeded stream: the engine behind
/// [`FaultInjector`] (in-process) and `damper-host faultproxy` (between two interfaces).
#[derive(Debug)]
pub struct Mangler {
    rates: FaultRates,
    rng: ChaCha8Rng,
    counts: InjectedFaults,
    outgoing: Direction,
    incoming: Direction,
}

impl Mangler {
    /// Faults following `rates`, drawn from a stream seeded with `seed`.
    pub fn new(rates: FaultRates, seed: u64) -> Self {
        Self {
            rates,
            rng: ChaCha8Rng::seed_from_u64(seed),
            counts: InjectedFaults::default(),
            outgoing: Direction::new(),
            incoming: Direction::new(),
        }
    }

    /// What was injected so far.
    pub fn injected(&self) -> &InjectedFaults {
        &self.counts
    }
    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && ((self.rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) < p
    }

    fn below(&mut self, n: u64) -> u64 {
        self.rng.next_u64() % n.max(1)
    }

    /// Applies the faults to one frame going toward the nodes (`outgoing`) or toward the
    /// host; returns the frames to deliver now, in order.
    pub fn mangle(&mut self, frame: BusFrame, outgoing: bool) -> Vec<BusFrame> {
        let tagged = self.mangle_tagged(frame, outgoing);
        self.deliver(tagged, outgoing)
    }

    /// Counts what is delivered and strips the tags.
    fn deliver(&mut self, frames: Vec<Tagged>, outgoing: bool) -> Vec<BusFrame> {
        self.counts.frames_out += frames.len() as u64;
        let corrupted = frames.iter().filter(|(_, c)| *c).count() as u64;
        let protocol = frames
            .iter()
            .filter(|(f, _)| f.raw_id() != FOREIGN_ID)
            .count() as u64;
        if outgoing {
            self.counts.corrupted_to_nodes += corrupted;
            self.counts.delivered_to_nodes += protocol;
        } else {
            self.counts.corrupted_to_host += corrupted;
            self.counts.delivered_to_host += protocol;
        }
        frames.into_iter().map(|(f, _)| f).collect()
    }

    /// The state of the direction toward the nodes (`outgoing`) or toward the host: the one
    /// place the direction flag is read.
    fn direction(&mut self, outgoing: bool) -> &mut Direction {
        if outgoing {
            &mut self.outgoing
        } else {
            &mut self.incoming
        }
    }

    /// The faults in the order they are drawn: burst loss, drop, corruption, delay, then
    /// reordering, duplication and foreign frames on what is delivered.
    fn mangle_tagged(&mut self, frame: BusFrame, outgoing: bool) -> Vec<Tagged> {
        self.counts.frames_in += 1;
        if self.lost_in_burst(outgoing) {
            self.counts.dropped += 1;
            return Vec::new();
        }
        if self.chance(self.rates.drop) {
            self.counts.dropped += 1;
            return Vec::new();
        }
        let tagged = self.corrupt(frame);
        if self.chance(self.rates.delay) {
            self.counts.delayed += 1;
            self.direction(outgoing).delayed.push_back(tagged);
            return Vec::new();
        }
        self.pass(tagged, outgoing)
    }

    /// Whether the frame is lost in a burst: one under way, or one starting with it.
    fn lost_in_burst(&mut self, outgoing: bool) -> bool {
        let direction = self.direction(outgoing);
        if direction.burst_left > 0 {
            direction.burst_left -= 1;
            return true;
        }
        let rates = self.rates;
        if self.chance(rates.burst) && rates.burst_length > 0 {
            self.counts.bursts += 1;
            self.direction(outgoing).burst_left = rates.burst_length - 1;
            return true;
        }
        false
    }

    /// The frame with a flipped bit, a cut payload and a wrong identifier, each by its own
    /// chance; tagged corrupted if its bytes changed.
    fn corrupt(&mut self, mut frame: BusFrame) -> Tagged {
        let rates = self.rates;
        let mut corrupted = false;
        if self.chance(rates.bit_flip) && !frame.bytes().is_empty() {
            let mut bytes = frame.bytes().to_vec();
            let bit = self.below(bytes.len() as u64 * 8) as usize;
            bytes[bit / 8] ^= 1 << (bit % 8);
            frame = BusFrame::new_of(frame.format(), frame.raw_id(), &bytes).unwrap_or(frame);
            self.counts.bit_flips += 1;
            corrupted = true;
        }
        if self.chance(rates.wrong_length) && !frame.bytes().is_empty() {
            // A shorter length the frame's format can code (an FD frame: a lower DLC's).
            let dlc = dlc_of_len(frame.bytes().len()).unwrap_or(0);
            let len = len_of_dlc(self.below(u64::from(dlc)) as u8).unwrap_or(0);
            let cut = &frame.bytes()[..len];
            frame = BusFrame::new_of(frame.format(), frame.raw_id(), cut).unwrap_or(frame);
            self.counts.wrong_length += 1;
            corrupted = true;
        }
        if self.chance(rates.wrong_id) {
            let choices: Vec<u16> = PROTOCOL_IDS
                .iter()
                .copied()
                .filter(|id| *id != frame.raw_id())
                .collect();
            let id = choices[self.below(choices.len() as u64) as usize];
            frame = BusFrame::new_of(frame.format(), id, frame.bytes()).unwrap_or(frame);
            self.counts.wrong_id += 1;
        }
        (frame, corrupted)
    }

    /// What passes now: the frame (or the one held back before it, if it is held back for a
    /// swap), a duplicate of the last, and a foreign frame, each by its own chance.
    fn pass(&mut self, tagged: Tagged, outgoing: bool) -> Vec<Tagged> {
        let rates = self.rates;
        let duplicate = self.chance(rates.duplicate);
        let reorder = self.chance(rates.reorder);
        let foreign = self.chance(rates.foreign);
        let mut out = Vec::with_capacity(2);
        let direction = self.direction(outgoing);
        if reorder && direction.held.is_none() {
            direction.held = Some(tagged);
            self.counts.reordered += 1;
        } else {
            out.push(tagged);
            out.extend(direction.held.take());
        }
        if duplicate {
            if let Some(last) = out.last().copied() {
                out.push(last);
                self.counts.duplicated += 1;
            }
        }
        if foreign {
            let mut bytes = [0u8; 8];
            for byte in &mut bytes {
                *byte = self.rng.next_u64() as u8;
            }
            if let Some(f) = BusFrame::new_standard(FOREIGN_ID, &bytes) {
                out.push((f, false));
                self.counts.foreign += 1;
            }
        }
        out
    }

    /// Delivers what was delayed or held back in a direction.
    pub fn release(&mut self, outgoing: bool) -> Vec<BusFrame> {
        let direction = self.direction(outgoing);
        let mut frames: Vec<Tagged> = direction.delayed.drain(..).collect();
        frames.extend(direction.held.take());
        self.deliver(frames, outgoing)
    }

    /// Frames held back or delayed and not yet delivered.
    pub fn in_flight(&self) -> u64 {
        let count = |d: &Direction| d.delayed.len() as u64 + u64::from(d.held.is_some());
        count(&self.outgoing) + count(&self.incoming)
    }
}

/// The fault injector around a transport (see the module docs).
#[derive(Debug)]
pub struct FaultInjector<T> {
    inner: T,
    faults: Mangler,
    /// Frames to hand over, with the time they count as arrived.
    ready: VecDeque<Received>,
}

impl<T: Transport> FaultInjector<T> {
    /// Wraps `inner`; faults follow `rates`, drawn from a stream seeded with `seed`.
    pub fn new(inner: T, rates: FaultRates, seed: u64) -> Self {
        Self {
            inner,
            faults: Mangler::new(rates, seed),
            ready: VecDeque::new(),
        }
    }

    /// What was injected so far.
    pub fn injected(&self) -> &InjectedFaults {
        self.faults.injected()
    }

    /// The wrapped transport.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// Frames held back or delayed and not yet delivered.
    pub fn in_flight(&self) -> u64 {
        self.faults.in_flight() + self.ready.len() as u64
    }
}

impl<T: Transport> Transport for FaultInjector<T> {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        for f in self.faults.mangle(*frame, true) {
            self.inner.send(&f)?;
        }
        Ok(())
    }

    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
        // After the wait ended once, what the wrapped transport still gives (answers to the
        // held-back frames just sent) arrives after the deadline too.
        let after_deadline = Instant::now().max(deadline) + Duration::from_nanos(1);
        let mut wait_ended = false;
        loop {
            if let Some(received) = self.ready.pop_front() {
                return Ok(Some(received));
            }
            match self.inner.receive_until(deadline)? {
                Some(received) => {
                    // What the frame turned into arrives when it did.
                    let frames = self.faults.mangle(received.frame, false);
                    let at = if wait_ended {
                        received.at.max(after_deadline)
                    } else {
                        received.at
                    };
                    self.ready
                        .extend(frames.into_iter().map(|frame| Received { frame, at }));
                }
                None => {
                    // The wait ended: what was delayed or held back now arrives, late; and
                    // outgoing frames held back are sent.
                    wait_ended = true;
                    let late_out = self.faults.release(true);
                    for f in late_out {
                        self.inner.send(&f)?;
                    }
                    let late_in = self.faults.release(false);
                    if late_in.is_empty() {
                        return Ok(None);
                    }
                    // They arrive after the wait's deadline, however soon the wrapped
                    // transport gave up (the loopback does at once): late whatever the
                    // machine's load, so that a seed gives the same run every time.
                    let at = Instant::now().max(after_deadline);
                    self.ready
                        .extend(late_in.into_iter().map(|frame| Received { frame, at }));
                }
            }
        }
    }

    fn format(&self) -> FrameFormat {
        self.inner.format()
    }
}
