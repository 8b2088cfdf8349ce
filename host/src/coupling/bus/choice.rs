//! Which bus a command talks to, decided once from its `--bus` value, and the transport opened
//! on it: the in-process loopback test double or a SocketCAN interface. Code that runs over the
//! bus is written once, against [`OpenBus`].

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, UNIX_EPOCH};

use damper_protocol::{FrameId, NodeId};

use super::exchange_period::ExchangePeriod;
use super::loopback::LoopbackBus;
use super::socket::SocketTransport;
use super::{candump, BusFrame, FrameFormat, Received, Transport};
use crate::coupling::LinkError;
use crate::files::output::write_whole;

/// The `--bus` value that selects the in-process loopback test double.
pub const LOOPBACK: &str = "loopback";

/// The bus a command runs over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusChoice {
    /// The in-process loopback test double: the node runtime behind the codec, no SocketCAN.
    Loopback,
    /// A SocketCAN interface (e.g. `vcan0`) with the damper nodes on it.
    SocketCan(String),
}

/// Why a bus could not be opened or closed.
#[derive(Debug, thiserror::Error)]
pub enum OpenBusError {
    /// The loopback's node runtime rejected its configuration.
    #[error("loopback node configuration rejected: {0}")]
    LoopbackNode(#[from] damper_firmware::ConfigError),
    /// The SocketCAN interface failed to open or close.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The loopback's traffic log could not be written.
    #[error("cannot write {}: {source}", path.display())]
    TrafficLog {
        /// The log file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
}

impl BusChoice {
    /// The choice a `--bus` value names: [`LOOPBACK`], or else a SocketCAN interface.
    pub fn parse(text: &str) -> Result<Self, std::convert::Infallible> {
        Ok(if text == LOOPBACK {
            Self::Loopback
        } else {
            Self::SocketCan(text.to_string())
        })
    }

    /// The interface name as reports print it (`loopback` for the test double).
    pub fn interface(&self) -> &str {
        match self {
            Self::Loopback => LOOPBACK,
            Self::SocketCan(interface) => interface,
        }
    }

    /// Opens the bus for `nodes` (the loopback builds their runtimes as `damper-node` starts
    /// them, stepping at the host's `exchange_period`).
    /// With `traffic_log`, every frame is logged there in candump format: by SocketCAN as it
    /// passes, by the loopback when it is closed (see [`OpenBus::close`]). The classic frame
    /// set; [`BusChoice::open_as`] for either.
    pub fn open(
        &self,
        nodes: &[NodeId],
        exchange_period: ExchangePeriod,
        traffic_log: Option<&Path>,
    ) -> Result<OpenBus, OpenBusError> {
        self.open_as(FrameFormat::Classic, nodes, exchange_period, traffic_log)
    }

    /// Opens the bus as [`BusChoice::open`] does, speaking the frame set of `format` (on
    /// SocketCAN, FD needs an interface with MTU 72 and nodes started with `--fd`).
    pub fn open_as(
        &self,
        format: FrameFormat,
        nodes: &[NodeId],
        exchange_period: ExchangePeriod,
        traffic_log: Option<&Path>,
    ) -> Result<OpenBus, OpenBusError> {
        Ok(match self {
            Self::Loopback => {
                let mut bus = LoopbackBus::paper_nodes(nodes, exchange_period, format)?;
                if traffic_log.is_some() {
                    bus.record_traffic();
                }
                OpenBus::Loopback {
                    bus,
                    traffic_log: traffic_log.map(Path::to_path_buf),
                }
            }
            Self::SocketCan(interface) => {
                OpenBus::SocketCan(SocketTransport::open_as(format, interface, traffic_log)?)
            }
        })
    }
}

/// An open bus of either kind.
#[derive(Debug)]
pub enum OpenBus {
    /// The loopback test double, and where its traffic is to be logged.
    Loopback {
        /// The double.
        bus: LoopbackBus,
        /// Where [`OpenBus::close`] writes the recorded traffic.
        traffic_log: Option<PathBuf>,
    },
    /// A SocketCAN interface.
    SocketCan(SocketTransport),
}

impl OpenBus {
    /// Closes the bus; afterwards its traffic log is complete on disk. The loopback has no wall
    /// clock: each frame is stamped with the exchange it belongs to, `exchange_period` apart.
    pub fn close(self, exchange_period: ExchangePeriod) -> Result<(), OpenBusError> {
        match self {
            Self::Loopback {
                bus,
                traffic_log: Some(path),
            } => write_loopback_log(&path, bus.traffic(), exchange_period.secs_f64()),
            Self::Loopback { .. } => Ok(()),
            // Closing joins the logger thread.
            Self::SocketCan(transport) => Ok(transport.close()?),
        }
    }
}

impl Transport for OpenBus {
    fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
        match self {
            Self::Loopback { bus, .. } => bus.send(frame),
            Self::SocketCan(transport) => transport.send(frame),
        }
    }

    fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
        match self {
            Self::Loopback { bus, .. } => bus.receive_until(deadline),
            Self::SocketCan(transport) => transport.receive_until(deadline),
        }
    }

    fn format(&self) -> FrameFormat {
        match self {
            Self::Loopback { bus, .. } => bus.format(),
            Self::SocketCan(transport) => transport.format(),
        }
    }
}

/// Writes the loopback's `traffic` as a candump log, a new exchange at each front Motion frame.
fn write_loopback_log(
    path: &Path,
    traffic: &[BusFrame],
    exchange_period_s: f64,
) -> Result<(), OpenBusError> {
    let mut text = String::new();
    let mut exchange = 0u64;
    for frame in traffic {
        if matches!(
            FrameId::from_raw(frame.raw_id()),
            Some(FrameId::Motion(NodeId::FRONT))
        ) {
            exchange += 1;
        }
        let at = UNIX_EPOCH + Duration::from_secs_f64(exchange as f64 * exchange_period_s);
        text.push_str(&candump::log_line(at, LOOPBACK, frame));
        text.push('\n');
    }
    write_whole(path, text.as_bytes()).map_err(|e| OpenBusError::TrafficLog {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.message),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn millisecond() -> ExchangePeriod {
        ExchangePeriod::from_micros(1000).unwrap()
    }

    #[test]
    fn loopback_names_the_test_double_and_anything_else_an_interface() {
        assert_eq!(BusChoice::parse("loopback"), Ok(BusChoice::Loopback));
        assert_eq!(
            BusChoice::parse("vcan1"),
            Ok(BusChoice::SocketCan("vcan1".into()))
        );
        assert_eq!(BusChoice::Loopback.interface(), "loopback");
        assert_eq!(BusChoice::SocketCan("can0".into()).interface(), "can0");
    }

    #[test]
    fn the_loopback_log_stamps_each_front_motion_one_exchange_period_later() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("traffic.log");
        let mut bus = BusChoice::Loopback
            .open(&[NodeId::FRONT], millisecond(), Some(&log))
            .unwrap();
        let motion = BusFrame::new_standard(FrameId::Motion(NodeId::FRONT).raw(), &[0; 8]).unwrap();
        let other = BusFrame::new_standard(0x7ff, &[1]).unwrap();
        for frame in [motion, other, motion] {
            bus.send(&frame).unwrap();
        }
        bus.close(ExchangePeriod::from_micros(500_000).unwrap())
            .unwrap();
        let text = std::fs::read_to_string(&log).unwrap();
        let stamps: Vec<f64> = text
            .lines()
            .filter_map(candump::parse_line)
            .map(|(t, interface, _)| {
                assert_eq!(interface, "loopback");
                t
            })
            .collect();
        assert_eq!(stamps.first(), Some(&0.5), "{text}");
        assert_eq!(stamps.last(), Some(&1.0), "{text}");
        assert!(stamps.windows(2).all(|w| w[0] <= w[1]), "{text}");
    }

    #[test]
    fn without_a_log_the_loopback_writes_nothing_when_closed() {
        let bus = BusChoice::Loopback
            .open(&[NodeId::FRONT], millisecond(), None)
            .unwrap();
        assert!(bus.close(millisecond()).is_ok());
    }
}
