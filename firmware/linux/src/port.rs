//! The node's CAN port on SocketCAN: one CAN FD raw socket (`CAN_RAW_FD_FRAMES`), so that the
//! node sees frames of both formats and can refuse the one it does not speak. It sends every
//! frame in the node's format: classic frames on a classic node, FD frames with bit-rate
//! switching on an FD node (the interface then needs an MTU of 72: `ip link set vcan0 mtu 72`).
//!
//! The kernel's filters pass only the node's Motion, parameter-request and XCP command ids, as
//! the board's acceptance filters do: the other node's traffic and foreign ids never wake the process (at
//! 5 kHz that was two wake-ups per exchange, 20,000 in a 2 s run, on the one CPU the loop has
//! in the VM's timing checks).

use std::os::fd::{AsFd, BorrowedFd};
use std::time::Duration;

use damper_protocol::fd::any::{AnyFrame, FrameFormat};
use damper_protocol::{FrameId, NodeId};
use socketcan::frame::FdFlags;
use socketcan::id::{CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_SFF_MASK};
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdSocket, CanFilter, EmbeddedFrame, ShouldRetry, Socket,
    SocketOptions,
};

/// A SocketCAN FD socket speaking one frame format.
#[derive(Debug)]
pub struct Port {
    socket: CanFdSocket,
    format: FrameFormat,
}

impl Port {
    /// Opens `interface` for node `node` speaking `format`, receiving only the node's ids.
    pub fn open(interface: &str, node: NodeId, format: FrameFormat) -> std::io::Result<Self> {
        let socket = CanFdSocket::open(interface).map_err(|e| {
            std::io::Error::new(e.kind(), format!("{e} (does it exist and is it up?)"))
        })?;
        if format == FrameFormat::Fd {
            require_fd_mtu(interface)?;
        }
        // The whole 11-bit id, and the bits that tell extended ids and remote frames apart.
        let exactly = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
        let filters = [
            FrameId::Motion(node),
            FrameId::ParamRequest(node),
            FrameId::XcpCommand(node),
        ]
        .map(|id| CanFilter::new(u32::from(id.raw()), exactly));
        socket.set_filters(&filters)?;
        Ok(Self { socket, format })
    }

    /// A read waits at most this long.
    pub fn set_read_timeout(&self, timeout: Duration) -> std::io::Result<()> {
        self.socket.set_read_timeout(timeout)
    }
}

impl AsFd for Port {
    fn as_fd(&self) -> BorrowedFd<'_> {
        self.socket.as_fd()
    }
}

/// The MTU of a SocketCAN interface that carries CAN FD frames (`CANFD_MTU`; classic: 16).
const CANFD_MTU: u32 = 72;

/// Refuses an FD node on an interface whose MTU (as sysfs says it) is not the FD one: its
/// first FD frame would fail with EINVAL. Where sysfs does not say, the sends will.
fn require_fd_mtu(interface: &str) -> std::io::Result<()> {
    let mtu = std::fs::read_to_string(format!("/sys/class/net/{interface}/mtu"))
        .ok()
        .and_then(|text| text.trim().parse::<u32>().ok());
    match mtu {
        Some(mtu) if mtu != CANFD_MTU => Err(std::io::Error::other(format!(
            "it carries classic CAN frames only (MTU {mtu}); an FD node needs MTU 72: ip link set \
             {interface} down && ip link set {interface} mtu 72 && ip link set {interface} up"
        ))),
        _ => Ok(()),
    }
}

fn standard_id(frame: &impl EmbeddedFrame) -> Option<u16> {
    match frame.id() {
        embedded_can::Id::Standard(id) if !frame.is_remote_frame() => Some(id.as_raw()),
        _ => None,
    }
}

impl embedded_can::nb::Can for Port {
    type Frame = AnyFrame;
    type Error = socketcan::Error;

    /// The next data frame with an 11-bit id, in its format; other frames (remote, error,
    /// extended ids) are skipped as if none had come.
    fn receive(&mut self) -> nb::Result<AnyFrame, Self::Error> {
        let frame = match self.socket.read_frame() {
            Ok(CanAnyFrame::Normal(frame)) => {
                standard_id(&frame).and_then(|id| AnyFrame::new_standard(id, frame.data()))
            }
            Ok(CanAnyFrame::Fd(frame)) => {
                standard_id(&frame).and_then(|id| AnyFrame::new_fd(id, frame.data()))
            }
            Ok(_) => None,
            Err(e) if e.should_retry() => None,
            Err(e) => return Err(nb::Error::Other(e.into())),
        };
        frame.ok_or(nb::Error::WouldBlock)
    }

    fn transmit(&mut self, frame: &AnyFrame) -> nb::Result<Option<AnyFrame>, Self::Error> {
        let id = embedded_can::StandardId::new(frame.raw_id());
        let written = match (self.format, id) {
            (FrameFormat::Classic, Some(id)) => match CanDataFrame::new(id, frame.bytes()) {
                Some(data) => self.socket.write_frame(&data),
                None => return Err(nb::Error::WouldBlock),
            },
            (FrameFormat::Fd, Some(id)) => {
                match socketcan::CanFdFrame::with_flags(id, frame.bytes(), FdFlags::BRS) {
                    Some(fd) => self.socket.write_frame(&fd),
                    None => return Err(nb::Error::WouldBlock),
                }
            }
            (_, None) => return Err(nb::Error::WouldBlock),
        };
        match written {
            Ok(()) => Ok(None),
            Err(e) if e.should_retry() => Err(nb::Error::WouldBlock),
            Err(e) => Err(nb::Error::Other(e.into())),
        }
    }
}
