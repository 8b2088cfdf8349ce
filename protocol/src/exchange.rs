//! The exchange's two frames in either frame set, behind one view: [`AnyMotion`] (a classic
//! Motion or a MotionFd) and [`AnyForce`] (a Force or a ForceFd). The node reads a Motion,
//! checks its counter and answers it, and the host sends a Motion and reads the answer, each
//! once for both formats; only the wire layouts (`crate::frame`, `crate::fd`) differ.

use crate::e2e::AliveCounter;
use crate::fd::any::FrameFormat;
use crate::fd::e2e::counter_for_step;
use crate::fd::force::{self as force_fd, ForceFd};
use crate::fd::motion::MotionFd;
use crate::fd::FdFrameError;
use crate::frame::force::Force;
use crate::frame::motion::Motion;
use crate::frame::FrameError;
use crate::id::NodeId;

/// Why an exchange frame could not be read, in the error type of its frame set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExchangeFrameError {
    /// A classic frame: wrong length, CRC or counter range.
    Classic(FrameError),
    /// An FD frame: wrong length, CRC or reserved flags.
    Fd(FdFrameError),
}

/// An exchange frame's payload as it goes on the wire: up to the longest of the four (the
/// 24-byte ForceFd).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExchangePayload {
    bytes: [u8; force_fd::LEN],
    len: usize,
}

impl ExchangePayload {
    fn of(payload: &[u8]) -> Self {
        let mut bytes = [0u8; force_fd::LEN];
        let len = payload.len().min(force_fd::LEN);
        for (slot, byte) in bytes.iter_mut().zip(payload) {
            *slot = *byte;
        }
        Self { bytes, len }
    }

    /// The payload bytes (8 for the classic frames, 12 for MotionFd, 24 for ForceFd).
    pub fn as_bytes(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or(&[])
    }
}

/// The counter of exchange `step` in `format`, as the Motion carries it and the Force echoes
/// it: step mod 15 on the classic set, step mod 256 on FD.
pub fn counter_of_step(format: FrameFormat, step: u64) -> u8 {
    match format {
        FrameFormat::Classic => AliveCounter::for_step(step).value(),
        FrameFormat::Fd => counter_for_step(step),
    }
}

/// A frame of the exchange as it is on the wire: what [`AnySet`] needs of each of the four.
pub trait ExchangeFrame: Sized + Copy {
    /// Reads a payload received for (or from) `node`.
    fn parse_for(node: NodeId, payload: &[u8]) -> Result<Self, ExchangeFrameError>;
    /// The payload for `node`, and the frame as its receiver will read it.
    fn emit_for(&self, node: NodeId) -> (ExchangePayload, Self);
}

/// Implements [`ExchangeFrame`] for a frame type over its own `parse` and `emit`.
macro_rules! exchange_frame {
    ($frame:ty, $error:ident) => {
        impl ExchangeFrame for $frame {
            fn parse_for(node: NodeId, payload: &[u8]) -> Result<Self, ExchangeFrameError> {
                <$frame>::parse(node, payload).map_err(ExchangeFrameError::$error)
            }
            fn emit_for(&self, node: NodeId) -> (ExchangePayload, Self) {
                let (bytes, sent) = self.emit(node);
                (ExchangePayload::of(&bytes), sent)
            }
        }
    };
}

exchange_frame!(Motion, Classic);
exchange_frame!(MotionFd, Fd);
exchange_frame!(Force, Classic);
exchange_frame!(ForceFd, Fd);

/// One of the exchange's frames in either frame set: `C` on the classic set, `F` on FD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnySet<C, F> {
    /// The classic frame (scaled integers, 4-bit counter).
    Classic(C),
    /// The FD frame (f32 signals, 8-bit counter).
    Fd(F),
}

/// A Motion of either frame set.
pub type AnyMotion = AnySet<Motion, MotionFd>;
/// A Force of either frame set.
pub type AnyForce = AnySet<Force, ForceFd>;

impl<C: ExchangeFrame, F: ExchangeFrame> AnySet<C, F> {
    /// Reads a payload of `format` received for (or from) `node`.
    pub fn parse(
        format: FrameFormat,
        node: NodeId,
        payload: &[u8],
    ) -> Result<Self, ExchangeFrameError> {
        match format {
            FrameFormat::Classic => C::parse_for(node, payload).map(Self::Classic),
            FrameFormat::Fd => F::parse_for(node, payload).map(Self::Fd),
        }
    }

    /// The payload for `node`, and the frame as its receiver will read it.
    pub fn emit(&self, node: NodeId) -> (ExchangePayload, Self) {
        match self {
            Self::Classic(frame) => {
                let (payload, sent) = frame.emit_for(node);
                (payload, Self::Classic(sent))
            }
            Self::Fd(frame) => {
                let (payload, sent) = frame.emit_for(node);
                (payload, Self::Fd(sent))
            }
        }
    }
}

impl AnyMotion {
    /// The Motion of exchange `step` in `format`, with relative velocity `dz` [m/s] and
    /// displacement `z` [m].
    pub fn for_step(format: FrameFormat, step: u64, dz: f32, z: f32) -> Self {
        match format {
            FrameFormat::Classic => Self::Classic(Motion::new(AliveCounter::for_step(step), dz, z)),
            FrameFormat::Fd => Self::Fd(MotionFd::new(counter_for_step(step), dz, z)),
        }
    }

    /// The counter's value (0..=14 classic, 0..=255 FD).
    pub fn counter(&self) -> u8 {
        match self {
            Self::Classic(motion) => motion.counter.value(),
            Self::Fd(motion) => motion.counter,
        }
    }

    /// The motion signals: relative velocity [m/s], relative displacement [m], and whether
    /// they are invalid (a value was NaN or not finite on the way; both are then 0).
    pub fn signals(&self) -> (f32, f32, bool) {
        match self {
            Self::Classic(m) => (
                m.relative_velocity_m_s,
                m.relative_displacement_m,
                m.invalid,
            ),
            Self::Fd(m) => (
                m.relative_velocity_m_s,
                m.relative_displacement_m,
                m.invalid,
            ),
        }
    }

    /// The Force that answers this Motion, in its frame set, echoing its counter. The classic
    /// Force carries neither the valve opening nor the cap (the host derives the cap).
    pub fn answer(&self, signals: &ForceSignals) -> AnyForce {
        match self {
            Self::Classic(motion) => AnyForce::Classic(Force {
                counter: motion.counter,
                force_n: signals.force_n,
                slope_n_s_per_m: signals.slope_n_s_per_m,
                gas_force_n: signals.gas_force_n,
                relief_open: signals.relief_open,
                failsafe: signals.failsafe,
                fault: signals.fault,
                saturated: false,
            }),
            Self::Fd(motion) => AnyForce::Fd(ForceFd {
                counter: motion.counter,
                force_n: signals.force_n,
                slope_n_s_per_m: signals.slope_n_s_per_m,
                gas_force_n: signals.gas_force_n,
                valve_opening: signals.valve_opening,
                force_cap_n: signals.force_cap_n.unwrap_or(f32::INFINITY),
                relief_open: signals.relief_open,
                failsafe: signals.failsafe,
                fault: signals.fault,
            }),
        }
    }
}

/// What a Force says, in either frame set: the node's answer before it is encoded, the host's
/// reading after it is decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSignals {
    /// Strut force F_D [N].
    pub force_n: f32,
    /// dF_D/d(dZ) [N s/m].
    pub slope_n_s_per_m: f32,
    /// Gas-column part of F_D [N].
    pub gas_force_n: f32,
    /// Relief-valve opening, 0 to 1 (sent on FD only; read from a classic Force as 0).
    pub valve_opening: f32,
    /// The force cap the host is to clamp to [N] (`f32::INFINITY`: none); sent on FD only,
    /// `None` from a classic Force, whose cap the host derives.
    pub force_cap_n: Option<f32>,
    /// Relief valve open.
    pub relief_open: bool,
    /// Node in failsafe.
    pub failsafe: bool,
    /// Force not trustworthy.
    pub fault: bool,
}

impl AnyForce {
    /// The counter's value, the echo of the answered Motion's (0..=14 classic, 0..=255 FD).
    pub fn counter(&self) -> u8 {
        match self {
            Self::Classic(force) => force.counter.value(),
            Self::Fd(force) => force.counter,
        }
    }

    /// What the Force says.
    pub fn signals(&self) -> ForceSignals {
        let (force_n, slope_n_s_per_m, gas_force_n) = match self {
            Self::Classic(f) => (f.force_n, f.slope_n_s_per_m, f.gas_force_n),
            Self::Fd(f) => (f.force_n, f.slope_n_s_per_m, f.gas_force_n),
        };
        let (relief_open, failsafe, fault) = match self {
            Self::Classic(f) => (f.relief_open, f.failsafe, f.fault),
            Self::Fd(f) => (f.relief_open, f.failsafe, f.fault),
        };
        let (valve_opening, force_cap_n) = match self {
            Self::Classic(_) => (0.0, None),
            Self::Fd(f) => (f.valve_opening, Some(f.force_cap_n)),
        };
        ForceSignals {
            force_n,
            slope_n_s_per_m,
            gas_force_n,
            valve_opening,
            force_cap_n,
            relief_open,
            failsafe,
            fault,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals() -> ForceSignals {
        ForceSignals {
            force_n: 1226.4,
            slope_n_s_per_m: 2000.0,
            gas_force_n: 12.0,
            valve_opening: 0.25,
            force_cap_n: Some(3000.0),
            relief_open: true,
            failsafe: false,
            fault: false,
        }
    }

    #[test]
    fn a_motion_is_answered_in_its_own_frame_set_with_its_counter() {
        for format in [FrameFormat::Classic, FrameFormat::Fd] {
            let motion = AnyMotion::for_step(format, 300, 0.5, -0.01);
            let (payload, sent) = motion.emit(NodeId::REAR);
            let read = AnyMotion::parse(format, NodeId::REAR, payload.as_bytes()).unwrap();
            assert_eq!(read, sent);
            assert_eq!(read.counter(), counter_of_step(format, 300));
            let (force_payload, force_sent) = read.answer(&signals()).emit(NodeId::REAR);
            let force = AnyForce::parse(format, NodeId::REAR, force_payload.as_bytes()).unwrap();
            assert_eq!(force, force_sent);
            assert_eq!(force.counter(), read.counter());
            assert!(AnyForce::parse(format, NodeId::FRONT, force_payload.as_bytes()).is_err());
        }
    }

    #[test]
    fn only_the_fd_force_carries_the_opening_and_the_cap() {
        let classic = AnyMotion::for_step(FrameFormat::Classic, 0, 0.0, 0.0).answer(&signals());
        let fd = AnyMotion::for_step(FrameFormat::Fd, 0, 0.0, 0.0).answer(&signals());
        assert_eq!(
            (
                classic.signals().valve_opening,
                classic.signals().force_cap_n
            ),
            (0.0, None)
        );
        assert_eq!(fd.signals(), signals());
        assert_eq!(counter_of_step(FrameFormat::Classic, 300), 0);
        assert_eq!(counter_of_step(FrameFormat::Fd, 300), 44);
    }
}
