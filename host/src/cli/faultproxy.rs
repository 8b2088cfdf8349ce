//! `damper-host faultproxy`: forwards frames between the host's interface and the nodes'
//! interface, injecting faults into the cyclic traffic (Motion, Force, heartbeat) by rates
//! and a seed; parameter frames pass unchanged, so that runs can be configured through it.
//! Ends on SIGINT/SIGTERM (or after --duration) and prints what it injected as JSON.

use std::io::Write;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use damper_host::cancel::CancelToken;
use damper_host::coupling::bus::fault::{FaultRates, Mangler};
use damper_host::coupling::bus::socket::{open_interface, to_bus_frame, to_can_frame};
use damper_host::coupling::bus::BusFrame;
use serde::Serialize;
use socketcan::{CanFrame, CanSocket, Socket};

use super::{parse_number, parse_positive, CommandError};

/// Arguments of `faultproxy`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Interface the host is on.
    #[arg(long, default_value = "vcan0")]
    host_side: String,
    /// Interface the nodes are on.
    #[arg(long, default_value = "vcan1")]
    node_side: String,
    /// Seed of the fault stream (same seed, same faults for the same traffic).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Probability per frame of a drop.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    drop: f64,
    /// Probability of a duplicate.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    duplicate: f64,
    /// Probability of a delay (released with the next frame or after 1 ms).
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    delay: f64,
    /// Probability of a swap with the next frame.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    reorder: f64,
    /// Probability of a flipped bit.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    bit_flip: f64,
    /// Probability of a cut payload.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    wrong_length: f64,
    /// Probability of a wrong identifier.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    wrong_id: f64,
    /// Probability of an added foreign frame.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    foreign: f64,
    /// Probability of the start of a burst of lost frames.
    #[arg(long, default_value_t = 0.0, value_parser = parse_probability)]
    burst: f64,
    /// Frames lost per burst.
    #[arg(long, default_value_t = 3)]
    burst_length: u32,
    /// Stop after this many seconds, at most a day (default: on SIGINT/SIGTERM).
    #[arg(long, value_parser = parse_proxy_duration)]
    duration: Option<f64>,
}

/// Longest `--duration` [s]: a day.
const MAX_PROXY_DURATION_S: f64 = 86_400.0;

fn parse_proxy_duration(text: &str) -> Result<f64, String> {
    let seconds = parse_positive(text)?;
    if seconds <= MAX_PROXY_DURATION_S {
        Ok(seconds)
    } else {
        Err(format!(
            "at most {MAX_PROXY_DURATION_S} s (a day), got {seconds:e}"
        ))
    }
}

fn parse_probability(text: &str) -> Result<f64, String> {
    let p = parse_number(text)?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("a probability must be in [0, 1], got {p}"))
    }
}

/// Whether a frame is cyclic traffic that faults apply to.
fn is_cyclic(frame: &BusFrame) -> bool {
    matches!(frame.raw_id(), 0x100..=0x1ff | 0x700..=0x7ff)
}

#[derive(Serialize)]
struct Summary {
    injected: damper_host::coupling::bus::fault::InjectedFaults,
    in_flight: u64,
    passed_unchanged: u64,
}

/// Runs the proxy until stopped.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let rates = FaultRates {
        drop: args.drop,
        duplicate: args.duplicate,
        delay: args.delay,
        reorder: args.reorder,
        bit_flip: args.bit_flip,
        wrong_length: args.wrong_length,
        wrong_id: args.wrong_id,
        foreign: args.foreign,
        burst: args.burst,
        burst_length: args.burst_length,
    };
    let host = Arc::new(open_interface(&args.host_side)?);
    let nodes = Arc::new(open_interface(&args.node_side)?);
    for socket in [&host, &nodes] {
        socket.set_read_timeout(Duration::from_millis(1))?;
    }
    let mangler = Arc::new(Mutex::new(Mangler::new(rates, args.seed)));
    let passed = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let deadline = args
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    eprintln!(
        "faultproxy: {} <-> {}, seed {}",
        args.host_side, args.node_side, args.seed
    );
    let forward = |from: Arc<CanSocket>, to: Arc<CanSocket>, toward_nodes: bool| {
        let mangler = Arc::clone(&mangler);
        let passed = Arc::clone(&passed);
        std::thread::spawn(move || -> Result<(), String> {
            let send = |frame: &BusFrame| -> Result<(), String> {
                let data = to_can_frame(frame).map_err(|e| e.to_string())?;
                to.write_frame_insist(&data)
                    .map_err(|e| format!("forward: {e}"))
            };
            let cancel = CancelToken::process();
            while !cancel.is_cancelled() && deadline.is_none_or(|d| Instant::now() < d) {
                let out = match from.read_frame() {
                    Ok(CanFrame::Data(data)) => match to_bus_frame(&data) {
                        Some(frame) if is_cyclic(&frame) => mangler
                            .lock()
                            .map_err(|_| "poisoned")?
                            .mangle(frame, toward_nodes),
                        Some(frame) => {
                            passed.fetch_add(1, Ordering::SeqCst);
                            vec![frame]
                        }
                        None => Vec::new(),
                    },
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
    };
    let a = forward(Arc::clone(&host), Arc::clone(&nodes), true);
    let b = forward(Arc::clone(&nodes), Arc::clone(&host), false);
    let results = [a.join(), b.join()];
    let summary = {
        let m = mangler.lock().map_err(|_| "faultproxy: poisoned")?;
        Summary {
            injected: *m.injected(),
            in_flight: m.in_flight(),
            passed_unchanged: passed.load(Ordering::SeqCst),
        }
    };
    writeln!(
        std::io::stdout().lock(),
        "{}",
        serde_json::to_string(&summary)?
    )?;
    for result in results {
        match result {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(format!("faultproxy: {e}").into()),
            Err(_) => return Err("faultproxy: a forwarding thread panicked".into()),
        }
    }
    Ok(())
}
