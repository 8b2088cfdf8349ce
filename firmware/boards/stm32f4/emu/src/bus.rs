//! The bus the emulated bxCAN is a node on: a [`Bus`] trait with two implementations, a
//! SocketCAN interface paced against the monotonic clock ([`SocketCanBus`]) and a scripted
//! in-memory bus for tests ([`ScriptedBus`]) that delivers frames at given emulated times and
//! records what the board sends.

use std::collections::VecDeque;
use std::io::ErrorKind;
use std::time::{Duration, Instant};

use socketcan::{CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Id, Socket, StandardId};

use crate::bxcan::Frame;
use crate::clock::{self, Cycles};

/// A bus failure (the interface went away, a write failed).
#[derive(Debug, thiserror::Error)]
#[error("CAN interface {iface}: {source}")]
pub struct BusError {
    iface: String,
    source: std::io::Error,
}

/// A CAN bus as the emulator sees it.
pub trait Bus {
    /// A frame that has arrived by emulated cycle `now`, if any (does not wait).
    fn poll(&mut self, now: Cycles) -> Result<Option<Frame>, BusError>;
    /// The core sleeps from `now` to `until`: wait until then or until a frame arrives,
    /// whichever is first; returns the cycle to resume at (`now..=until`).
    fn idle(&mut self, now: Cycles, until: Cycles) -> Result<Cycles, BusError>;
    /// Puts `frame` on the bus at cycle `now`.
    fn send(&mut self, frame: &Frame, now: Cycles) -> Result<(), BusError>;
    /// The cycle the next frame arrives at, when the bus knows it in advance (a scripted bus;
    /// a real interface does not): execution stops there to deliver it on time.
    fn next_arrival(&self) -> Option<Cycles> {
        None
    }
}

/// A SocketCAN interface, classic frames. Emulated time never runs ahead of the monotonic
/// clock since [`SocketCanBus::open`]: idle periods are waited out in real time.
#[derive(Debug)]
pub struct SocketCanBus {
    iface: String,
    socket: CanSocket,
    start: Instant,
    early: Option<Frame>,
}

impl SocketCanBus {
    /// Opens interface `iface` (e.g. vcan0).
    pub fn open(iface: &str) -> Result<Self, BusError> {
        let fail = |source| BusError {
            iface: iface.to_string(),
            source,
        };
        let socket = CanSocket::open(iface).map_err(fail)?;
        socket.set_nonblocking(true).map_err(fail)?;
        Ok(Self {
            iface: iface.to_string(),
            socket,
            start: Instant::now(),
            early: None,
        })
    }

    fn error(&self, source: std::io::Error) -> BusError {
        BusError {
            iface: self.iface.clone(),
            source,
        }
    }

    fn elapsed_cycles(&self) -> Cycles {
        clock::from_ns(self.start.elapsed().as_nanos() as u64)
    }
}

fn from_socketcan(frame: &CanFrame) -> Option<Frame> {
    let (id, extended) = match frame.id() {
        Id::Standard(id) => (u32::from(id.as_raw()), false),
        Id::Extended(id) => (id.as_raw(), true),
    };
    match frame {
        CanFrame::Error(_) => None,
        _ => {
            let mut data = [0; 8];
            let payload = frame.data();
            data[..payload.len().min(8)].copy_from_slice(&payload[..payload.len().min(8)]);
            let dlc = frame.dlc().min(8) as u8;
            Some(Frame {
                id,
                extended,
                remote: frame.is_remote_frame(),
                dlc,
                data,
            })
        }
    }
}

fn to_socketcan(frame: &Frame) -> Option<CanFrame> {
    let id: Id = if frame.extended {
        ExtendedId::new(frame.id)?.into()
    } else {
        StandardId::new(frame.id as u16)?.into()
    };
    if frame.remote {
        CanFrame::new_remote(id, usize::from(frame.dlc))
    } else {
        CanFrame::new(id, frame.payload())
    }
}

impl SocketCanBus {
    /// Waits up to `timeout` for a frame (error frames are skipped); None when none came or
    /// a signal interrupted the wait.
    fn wait_for_frame(&mut self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        match self.socket.read_frame_timeout(timeout) {
            Ok(frame) => Ok(from_socketcan(&frame)),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(self.error(e)),
        }
    }
}

impl Bus for SocketCanBus {
    fn poll(&mut self, now: Cycles) -> Result<Option<Frame>, BusError> {
        if let Some(frame) = self.early.take() {
            return Ok(Some(frame));
        }
        // Never run ahead of the monotonic clock: wait for it (or for a frame) when ahead.
        let elapsed = self.elapsed_cycles();
        if now > elapsed {
            let ahead = Duration::from_nanos(clock::to_ns(now - elapsed));
            if let Some(frame) = self.wait_for_frame(ahead)? {
                return Ok(Some(frame));
            }
        }
        loop {
            match self.socket.read_frame() {
                Ok(frame) => match from_socketcan(&frame) {
                    Some(frame) => return Ok(Some(frame)),
                    None => continue, // error frames are not bus traffic
                },
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    return Ok(None)
                }
                Err(e) => return Err(self.error(e)),
            }
        }
    }

    fn idle(&mut self, now: Cycles, until: Cycles) -> Result<Cycles, BusError> {
        if self.early.is_some() {
            return Ok(now);
        }
        let elapsed = self.elapsed_cycles();
        if elapsed >= until {
            return Ok(until);
        }
        let wait = Duration::from_nanos(clock::to_ns(until - elapsed));
        match self.wait_for_frame(wait)? {
            Some(frame) => {
                self.early = Some(frame);
                Ok(self.elapsed_cycles().clamp(now, until))
            }
            // Timed out, or a signal: resume where the clock is (the loop looks at the signal).
            None => Ok(self.elapsed_cycles().clamp(now, until)),
        }
    }

    fn send(&mut self, frame: &Frame, _now: Cycles) -> Result<(), BusError> {
        let Some(frame) = to_socketcan(frame) else {
            return Ok(());
        };
        match self.socket.write_frame(&frame) {
            Ok(()) => Ok(()),
            // A full transmit queue on vcan: the frame is lost like an unacknowledged one.
            Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(self.error(e)),
        }
    }
}

/// An in-memory bus: frames to deliver at given emulated cycles, and a log of the frames the
/// board sent with the cycle they went out. Never waits in real time.
#[derive(Debug, Default)]
pub struct ScriptedBus {
    /// Frames still to deliver, in order of their arrival cycle.
    pub incoming: VecDeque<(Cycles, Frame)>,
    /// Frames the board put on the bus, with the cycle they went out.
    pub sent: Vec<(Cycles, Frame)>,
    /// Lockstep: frames delivered one per answer, each `delay` after the board's answer.
    lockstep: VecDeque<Frame>,
    lockstep_delay: Cycles,
}

impl ScriptedBus {
    /// Schedules `frame` to arrive at cycle `at` (after those already scheduled).
    pub fn push(&mut self, at: Cycles, frame: Frame) {
        self.incoming.push_back((at, frame));
    }

    /// A lockstep host: `frames[0]` arrives at `first`, each next one `delay` after the board
    /// sends an answer (a Force or a parameter ack, ids 0x180-0x1bf, 0x580-0x5bf).
    pub fn lockstep(first: Cycles, delay: Cycles, frames: impl IntoIterator<Item = Frame>) -> Self {
        let mut lockstep: VecDeque<Frame> = frames.into_iter().collect();
        let mut bus = Self {
            lockstep_delay: delay,
            ..Self::default()
        };
        if let Some(frame) = lockstep.pop_front() {
            bus.push(first, frame);
        }
        bus.lockstep = lockstep;
        bus
    }
}

fn is_answer(frame: &Frame) -> bool {
    !frame.extended && matches!(frame.id, 0x180..=0x1bf | 0x580..=0x5bf)
}

impl Bus for ScriptedBus {
    fn poll(&mut self, now: Cycles) -> Result<Option<Frame>, BusError> {
        match self.incoming.front() {
            Some(&(at, _)) if at <= now => Ok(self.incoming.pop_front().map(|(_, f)| f)),
            _ => Ok(None),
        }
    }

    fn idle(&mut self, now: Cycles, until: Cycles) -> Result<Cycles, BusError> {
        Ok(self
            .incoming
            .front()
            .map_or(until, |&(at, _)| at.clamp(now, until)))
    }

    fn send(&mut self, frame: &Frame, now: Cycles) -> Result<(), BusError> {
        self.sent.push((now, *frame));
        if is_answer(frame) {
            if let Some(next) = self.lockstep.pop_front() {
                self.push(now + self.lockstep_delay, next);
            }
        }
        Ok(())
    }

    fn next_arrival(&self) -> Option<Cycles> {
        self.incoming.front().map(|&(at, _)| at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_convert_to_socketcan_and_back_unchanged() {
        let frames = [
            Frame::standard(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]),
            Frame::standard(0x7ff, &[]),
            Frame {
                id: 0x1234_5678,
                extended: true,
                ..Frame::standard(0, &[9])
            },
            Frame {
                remote: true,
                dlc: 4,
                ..Frame::standard(0x100, &[])
            },
        ];
        for frame in frames {
            let converted = to_socketcan(&frame).expect("valid frame");
            assert_eq!(from_socketcan(&converted), Some(frame));
        }
    }

    #[test]
    fn scripted_bus_delivers_at_the_scheduled_cycle_and_wakes_the_idle_core() {
        let mut bus = ScriptedBus::default();
        bus.push(1000, Frame::standard(0x100, &[1]));
        assert_eq!(bus.poll(999).unwrap(), None);
        assert_eq!(bus.idle(10, 5000).unwrap(), 1000);
        assert_eq!(bus.poll(1000).unwrap(), Some(Frame::standard(0x100, &[1])));
        assert_eq!(bus.idle(1000, 5000).unwrap(), 5000);
    }
}
