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

impl Bus for SocketCanBus {
    fn poll(&mut self, _now: Cycles) -> Result<Option<Frame>, BusError> {
        if let Some(frame) = self.early.take() {
            return Ok(Some(frame));
        }
        loop {
            match self.socket.read_frame() {
                Ok(frame) => match from_socketcan(&frame) {
                    Some(frame) => return Ok(Some(frame)),
                    None => continue, // error frames are not bus traffic
                },
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(None),
                Err(e) => return Err(self.error(e)),
            }
        }
    }

    fn idle(&mut self, now: Cycles, until: Cycles) -> Result<Cycles, BusError> {
        if self.early.is_some() {
            return Ok(now);
        }
        loop {
            let elapsed = self.elapsed_cycles();
            if elapsed >= until {
                return Ok(until);
            }
            let wait = Duration::from_nanos(clock::to_ns(until - elapsed));
            match self.socket.read_frame_timeout(wait) {
                Ok(frame) => {
                    if let Some(frame) = from_socketcan(&frame) {
                        self.early = Some(frame);
                        return Ok(self.elapsed_cycles().clamp(now, until));
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
                Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(now),
                Err(e) => return Err(self.error(e)),
            }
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
}

impl ScriptedBus {
    /// Schedules `frame` to arrive at cycle `at` (after those already scheduled).
    pub fn push(&mut self, at: Cycles, frame: Frame) {
        self.incoming.push_back((at, frame));
    }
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
        Ok(())
    }
}
