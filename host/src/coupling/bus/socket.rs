//! SocketCAN transport: a send socket for the plant loop, a receiver thread that hands
//! every frame to the loop over a crossbeam channel, and a logger thread that writes all
//! traffic (the host's own frames included, seen through the kernel's loopback) in candump
//! log format, so that nothing on the loop blocks on I/O.
//!
//! The sockets are CAN FD raw sockets: a transport for the FD frame set sends every frame as
//! an FD frame with bit-rate switching (the interface needs MTU 72); one for the classic set
//! sends classic frames. Both receive frames of either format, each as what it is.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use crossbeam_channel::{Receiver, RecvTimeoutError, SendTimeoutError, Sender};
use socketcan::frame::FdFlags;
use socketcan::{CanAnyFrame, CanDataFrame, CanFdSocket, EmbeddedFrame, Socket};

use super::{candump, BusFrame, FrameFormat, Received, Transport};
use crate::coupling::LinkError;
use crate::files::output::create_new;

/// The MTU of a SocketCAN interface that carries CAN FD frames (`CANFD_MTU`; classic: 16).
const CANFD_MTU: u32 = 72;

/// Refuses the FD frame set on an interface whose MTU (as sysfs says it) is not the FD one:
/// its first FD frame would fail with EINVAL. Where sysfs does not say, the sends will.
fn require_fd_mtu(interface: &str) -> Result<(), LinkError> {
    let mtu = std::fs::read_to_string(format!("/sys/class/net/{interface}/mtu"))
        .ok()
        .and_then(|text| text.trim().parse::<u32>().ok());
    match mtu {
        Some(mtu) if mtu != CANFD_MTU => Err(LinkError::NotFd {
            interface: interface.to_string(),
            mtu,
        }),
        _ => Ok(()),
    }
}

/// errno of a send or receive on an interface that is down.
const ENETDOWN: i32 = 100;

/// Frames the receiver thread buffers for the loop (2 s of a 1 kHz exchange with two nodes).
const RECEIVE_BUFFER_FRAMES: usize = 8192;

/// How often the receiver thread looks at its stop flag.
const RECEIVE_POLL: Duration = Duration::from_millis(50);

/// Name of the thread that receives every frame and hands it to the loop (it keeps the loop's
/// real-time settings).
pub const RECEIVER_THREAD: &str = "can-receiver";

/// Name of the thread that writes the candump log (it leaves the loop's real-time settings).
pub const LOGGER_THREAD: &str = "candump-logger";

fn spawned(thread: std::io::Result<JoinHandle<()>>) -> Result<JoinHandle<()>, LinkError> {
    thread.map_err(LinkError::Thread)
}

/// A SocketCAN interface with its receiver and logger threads.
#[derive(Debug)]
pub struct SocketTransport {
    interface: String,
    tx: CanFdSocket,
    format: FrameFormat,
    frames: Receiver<Received>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    errors: Receiver<String>,
}

fn open_fd(interface: &str) -> Result<CanFdSocket, LinkError> {
    CanFdSocket::open(interface).map_err(|source| LinkError::Open {
        interface: interface.to_string(),
        source,
    })
}

impl SocketTransport {
    /// Opens `interface` for the classic frame set; if `log` is given, writes all traffic
    /// there in candump format.
    pub fn open(interface: &str, log: Option<&Path>) -> Result<Self, LinkError> {
        Self::open_as(FrameFormat::Classic, interface, log)
    }

    /// Opens `interface` for the frame set of `format`, as [`SocketTransport::open`] does.
    pub fn open_as(
        format: FrameFormat,
        interface: &str,
        log: Option<&Path>,
    ) -> Result<Self, LinkError> {
        let tx = open_fd(interface)?;
        if format == FrameFormat::Fd {
            require_fd_mtu(interface)?;
        }
        let rx = open_fd(interface)?;
        rx.set_read_timeout(RECEIVE_POLL)
            .map_err(|source| LinkError::Setup {
                interface: interface.to_string(),
                source,
            })?;
        // Bounded: an array channel, so that receiving in the exchange loop neither allocates
        // nor frees. Full only if the loop stops reading for seconds; the receiver thread
        // then waits and the kernel's socket buffer holds what comes next.
        let (frame_tx, frames) = crossbeam_channel::bounded(RECEIVE_BUFFER_FRAMES);
        let (error_tx, errors) = crossbeam_channel::unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let log_tx = match log {
            Some(path) => {
                let file = create_new(path).map_err(|e| LinkError::Log {
                    path: path.to_path_buf(),
                    source: std::io::Error::other(e.message),
                })?;
                let (log_tx, log_rx) = crossbeam_channel::unbounded();
                let name = interface.to_string();
                let errors = error_tx.clone();
                let logger = std::thread::Builder::new().name(LOGGER_THREAD.into());
                threads.push(spawned(logger.spawn(move || {
                    // Not at the loop's priority or on its CPU (the receiver thread stays
                    // there: it hands the loop its Force frames).
                    if let Err(e) = damper_realtime::leave_real_time() {
                        let _ = errors.send(format!(
                            "candump logger: cannot leave the loop's real-time policy: {e}"
                        ));
                    }
                    write_log(&name, BufWriter::new(file), &log_rx, &errors);
                }))?);
                Some(log_tx)
            }
            None => None,
        };
        let stop_flag = Arc::clone(&stop);
        let receiver = std::thread::Builder::new().name(RECEIVER_THREAD.into());
        threads.push(spawned(receiver.spawn(move || {
            receive_loop(&rx, &frame_tx, log_tx.as_ref(), &stop_flag, &error_tx)
        }))?);
        Ok(Self {
            interface: interface.to_string(),
            tx,
            format,
            frames,
            stop,
            threads,
            errors,
        })
    }

    /// Stops the threads and flushes the log.
    pub fn close(mut self) -> Result<(), LinkError> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<(), LinkError> {
        self.stop.store(true, Ordering::SeqCst);
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
        match self.errors.try_recv() {
            Ok(message) => Err(LinkError::Transport(message)),
            Err(_) => Ok(()),
        }
    }
}

impl Drop for SocketTransport {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

fn receive_loop(
    rx: &CanFdSocket,
    frames: &Sender<Received>,
    log: Option<&Sender<(SystemTime, BusFrame)>>,
    stop: &AtomicBool,
    errors: &Sender<String>,
) {
    while !stop.load(Ordering::SeqCst) {
        match rx.read_frame() {
            Ok(received @ (CanAnyFrame::Normal(_) | CanAnyFrame::Fd(_))) => {
                let at = Instant::now();
                let Some(frame) = any_to_bus_frame(&received) else {
                    continue;
                };
                if let Some(log) = log {
                    let _ = log.send((SystemTime::now(), frame));
                }
                // Waits while the buffer is full, looking at the stop flag meanwhile.
                let mut item = Received { frame, at };
                loop {
                    match frames.send_timeout(item, RECEIVE_POLL) {
                        Ok(()) => break,
                        Err(SendTimeoutError::Timeout(back)) if !stop.load(Ordering::SeqCst) => {
                            item = back;
                        }
                        Err(_) => return,
                    }
                }
            }
            Ok(_) => {}
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut => {}
            // The interface went down (ENETDOWN): keep listening, it may come back up.
            Err(e) if e.raw_os_error() == Some(ENETDOWN) => std::thread::sleep(RECEIVE_POLL / 10),
            Err(e) => {
                let _ = errors.send(format!("receive: {e}"));
                return;
            }
        }
    }
}

fn write_log(
    interface: &str,
    mut out: BufWriter<File>,
    frames: &Receiver<(SystemTime, BusFrame)>,
    errors: &Sender<String>,
) {
    let mut failed = false;
    for (at, frame) in frames.iter() {
        if !failed && writeln!(out, "{}", candump::log_line(at, interface, &frame)).is_err() {
            failed = true;
            let _ = errors.send("candump log: write failed".to_string());
        }
    }
    if out.flush().is_err() && !failed {
        let _ = errors.send("candump log: flush failed".to_string());
    }
}

/// The host's view of a SocketCAN data frame (11-bit ids only).
pub fn to_bus_frame(frame: &CanDataFrame) -> Option<BusFrame> {
    match frame.id() {
        embedded_can::Id::Standard(id) => BusFrame::new_standard(id.as_raw(), frame.data()),
        embedded_can::Id::Extended(_) => None,
    }
}

/// The host's view of a classic or FD data frame from an FD socket (11-bit ids only).
pub fn any_to_bus_frame(frame: &CanAnyFrame) -> Option<BusFrame> {
    match frame {
        CanAnyFrame::Normal(data) => to_bus_frame(data),
        CanAnyFrame::Fd(fd) => match fd.id() {
            embedded_can::Id::Standard(id) => BusFrame::new_fd(id.as_raw(), fd.data()),
            embedded_can::Id::Extended(_) => None,
        },
        CanAnyFrame::Remote(_) | CanAnyFrame::Error(_) => None,
    }
}

/// A SocketCAN data frame of the host's frame (a classic one: an FD frame of at most 8
/// bytes is sent as classic).
pub fn to_can_frame(frame: &BusFrame) -> Result<CanDataFrame, LinkError> {
    let id = embedded_can::StandardId::new(frame.raw_id())
        .ok_or(LinkError::NotACanFrame("id out of range"))?;
    CanDataFrame::new(id, frame.bytes()).ok_or(LinkError::NotACanFrame("frame too long"))
}

/// A SocketCAN FD frame with bit-rate switching of the host's frame.
pub fn to_can_fd_frame(frame: &BusFrame) -> Result<socketcan::CanFdFrame, LinkError> {
    let id = embedded_can::StandardId::new(frame.raw_id())
        .ok_or(LinkError::NotACanFrame("id out of range"))?;
    socketcan::CanFdFrame::with_flags(id, frame.bytes(), FdFlags::BRS)
        .ok_or(LinkError::NotACanFrame("frame too long"))
}

/// Opens a SocketCAN interface with a CAN FD raw socket (classic and FD frames), with a clear
/// error if it is missing.
pub fn open_interface(interface: &str) -> Result<CanFdSocket, LinkError> {
    open_fd(interface)
}

impl Transport for SocketTransport {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        let written = match self.format {
            FrameFormat::Classic => self.tx.write_frame_insist(&to_can_frame(frame)?),
            FrameFormat::Fd => self.tx.write_frame_insist(&to_can_fd_frame(frame)?),
        };
        written.map_err(|source| LinkError::Send {
            interface: self.interface.clone(),
            source,
        })
    }

    fn format(&self) -> FrameFormat {
        self.format
    }

    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
        let wait = deadline.saturating_duration_since(Instant::now());
        match self.frames.recv_timeout(wait) {
            Ok(received) => Ok(Some(received)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(LinkError::ReceiverStopped {
                interface: self.interface.clone(),
                reason: self.errors.try_recv().unwrap_or_default(),
            }),
        }
    }
}
