//! A proxy between two CAN interfaces that injects faults into the cyclic traffic passing
//! through it (reproducibly, by seed): the `faultproxy` command's forwarding loop. Its sockets
//! are CAN FD raw sockets: classic and FD frames pass, each forwarded as what it is (an FD
//! frame with bit-rate switching), so it sits in a classic or an FD closed loop alike.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;
use socketcan::{CanAnyFrame, CanFdSocket, Socket};

use super::fault::{FaultRates, InjectedFaults, Mangler};
use super::socket::{any_to_bus_frame, open_interface, to_can_fd_frame, to_can_frame};
use super::BusFrame;
use crate::cancel::CancelToken;
use crate::coupling::LinkError;

/// What the proxy connects and how it mangles.
#[derive(Debug, Clone, PartialEq)]
pub struct ProxySpec {
    /// Interface the host is on.
    pub host_side: String,
    /// Interface the nodes are on.
    pub node_side: String,
    /// Seed of the fault stream (same seed, same faults for the same traffic).
    pub seed: u64,
    /// Fault probabilities.
    pub rates: FaultRates,
    /// Stop after this long (`None`: when the process's token is cancelled).
    pub duration: Option<Duration>,
}

/// What the proxy did, printed as JSON when it stops.
#[derive(Debug, Clone, Serialize)]
pub struct ProxySummary {
    /// Faults injected, by kind.
    pub injected: InjectedFaults,
    /// Frames held back (delayed or waiting to be swapped) when the proxy stopped.
    pub in_flight: u64,
    /// Frames that are not cyclic traffic, forwarded untouched.
    pub passed_unchanged: u64,
}

/// Why the proxy stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ProxyError {
    /// An interface could not be opened or set up.
    #[error("{0}")]
    Link(#[from] LinkError),
    /// The read timeout could not be set.
    #[error("{0}")]
    Setup(#[from] std::io::Error),
    /// A forwarding direction failed.
    #[error("faultproxy: {0}")]
    Forward(String),
    /// A forwarding thread panicked.
    #[error("faultproxy: a forwarding thread panicked")]
    Panicked,
}

/// Whether a frame is cyclic traffic that faults apply to.
fn is_cyclic(frame: &BusFrame) -> bool {
    matches!(frame.raw_id(), 0x100..=0x1ff | 0x700..=0x7ff)
}

/// Both interfaces of a proxy, open.
#[derive(Debug)]
pub struct ProxySockets {
    host: Arc<CanFdSocket>,
    nodes: Arc<CanFdSocket>,
}

/// Opens both interfaces of `spec`.
pub fn open_proxy(spec: &ProxySpec) -> Result<ProxySockets, ProxyError> {
    let host = Arc::new(open_interface(&spec.host_side)?);
    let nodes = Arc::new(open_interface(&spec.node_side)?);
    for socket in [&host, &nodes] {
        socket.set_read_timeout(Duration::from_millis(1))?;
    }
    Ok(ProxySockets { host, nodes })
}

/// Forwards both ways until the deadline or the process's cancellation. The summary is
/// returned with the first error of a direction, if one failed.
pub fn run_proxy(
    spec: &ProxySpec,
    sockets: ProxySockets,
) -> Result<(ProxySummary, Result<(), ProxyError>), ProxyError> {
    let ProxySockets { host, nodes } = sockets;
    let proxy = Proxy {
        mangler: Arc::new(Mutex::new(Mangler::new(spec.rates, spec.seed))),
        passed: Arc::new(AtomicU64::new(0)),
        deadline: spec.duration.map(|d| Instant::now() + d),
    };
    let a = proxy.forward(Arc::clone(&host), Arc::clone(&nodes), true);
    let b = proxy.forward(Arc::clone(&nodes), Arc::clone(&host), false);
    let results = [a.join(), b.join()];
    let summary = {
        let m = proxy
            .mangler
            .lock()
            .map_err(|_| ProxyError::Forward("poisoned".into()))?;
        ProxySummary {
            injected: *m.injected(),
            in_flight: m.in_flight(),
            passed_unchanged: proxy.passed.load(Ordering::SeqCst),
        }
    };
    let mut outcome = Ok(());
    for result in results {
        let failed = match result {
            Ok(Ok(())) => continue,
            Ok(Err(e)) => ProxyError::Forward(e),
            Err(_) => ProxyError::Panicked,
        };
        outcome = Err(failed);
        break;
    }
    Ok((summary, outcome))
}

/// What both forwarding threads share.
struct Proxy {
    mangler: Arc<Mutex<Mangler>>,
    passed: Arc<AtomicU64>,
    deadline: Option<Instant>,
}

impl Proxy {
    /// A thread forwarding `from` to `to` (toward the nodes or the host), mangling cyclic
    /// traffic.
    fn forward(
        &self,
        from: Arc<CanFdSocket>,
        to: Arc<CanFdSocket>,
        toward_nodes: bool,
    ) -> std::thread::JoinHandle<Result<(), String>> {
        let mangler = Arc::clone(&self.mangler);
        let passed = Arc::clone(&self.passed);
        let deadline = self.deadline;
        std::thread::spawn(move || -> Result<(), String> {
            let send = |frame: &BusFrame| -> Result<(), String> {
                let written = if frame.is_fd() {
                    to.write_frame_insist(&to_can_fd_frame(frame).map_err(|e| e.to_string())?)
                } else {
                    to.write_frame_insist(&to_can_frame(frame).map_err(|e| e.to_string())?)
                };
                written.map_err(|e| format!("forward: {e}"))
            };
            let cancel = CancelToken::process();
            while !cancel.is_cancelled() && deadline.is_none_or(|d| Instant::now() < d) {
                let out = match from.read_frame() {
                    Ok(any @ (CanAnyFrame::Normal(_) | CanAnyFrame::Fd(_))) => {
                        match any_to_bus_frame(&any) {
                            Some(frame) if is_cyclic(&frame) => mangler
                                .lock()
                                .map_err(|_| "poisoned")?
                                .mangle(frame, toward_nodes),
                            Some(frame) => {
                                passed.fetch_add(1, Ordering::SeqCst);
                                vec![frame]
                            }
                            None => Vec::new(),
                        }
                    }
                    Ok(_) => Vec::new(),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        mangler
                            .lock()
                            .map_err(|_| "poisoned")?
                            .release(toward_nodes)
                    }
                    Err(e) => return Err(format!("read: {e}")),
                };
                for frame in &out {
                    send(frame)?;
                }
            }
            Ok(())
        })
    }
}
