//! `damper-node`: the firmware's node runtime as a Linux process on SocketCAN, one process
//! per strut, for rigs driven from a PC and for CI (on vcan0). The valve actuator and status
//! pin are simulated: their last states are printed when the process ends.
//!
//! The process sleeps in `poll` on its CAN socket and on a periodic `timerfd` with absolute
//! expirations (CLOCK_MONOTONIC, t0 + k·T), so frames are answered as they arrive and the
//! watchdog and heartbeat run once per period without drift; ticks found already due when
//! the timer is read are counted as missed. The real-time options (`--sched-fifo`, `--cpu`,
//! `--mlockall`, `--prefault-stack-kib`) are applied at start, or the process says in one
//! line why it cannot and exits with status 1. SIGINT/SIGTERM end it cleanly (within one
//! period) with a summary line of its counters, what missed its tick and what was in force.
//!
//! Every node is an XCP-on-CAN slave (commands on 0x200 + node, responses and DAQ on
//! 0x280 + node; packets up to 8 bytes, 64 with `--fd`), as the A2L of `damper-host a2l`
//! describes it.
//!
//! With `--fd` the node speaks the CAN FD frame set (MotionFd in, ForceFd out, parameter
//! frames and heartbeats as FD frames); without it, the classic set. Either way it listens on
//! a CAN FD socket, so that a frame of the other format on its ids is refused and counted
//! (`wrong_format` in the summary line).

use std::io::Write;
use std::os::fd::AsFd;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::DamperMode;
use damper_protocol::fd::any::FrameFormat;
use damper_protocol::NodeId;
use damper_realtime::{RealTimeOptions, Waiter};

mod port;

use port::Port;

/// Run one damper node on a SocketCAN interface.
#[derive(Debug, Parser)]
#[command(name = "damper-node", version, about)]
struct Args {
    /// Node id: 0 = front strut, 1 = rear strut.
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..=1))]
    node: u8,
    /// SocketCAN interface.
    #[arg(long, default_value = "vcan0")]
    bus: String,
    /// Exchange period in microseconds: the integrator's step and the tick of watchdog and
    /// heartbeat. The host reads it and refuses to run at another period.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(100..=100_000))]
    period_us: u32,
    /// Start as a constant-orifice damper instead of sequential.
    #[arg(long)]
    constant: bool,
    /// Speak the CAN FD frame set (MotionFd and ForceFd, every frame FD with bit-rate
    /// switching; the interface needs MTU 72) instead of the classic one.
    #[arg(long)]
    fd: bool,
    #[command(flatten)]
    realtime: RealTimeOptions,
}

fn main() -> ExitCode {
    let args = match Args::try_parse() {
        Ok(args) => args,
        Err(e) if !e.use_stderr() => {
            // --help and --version: clap's own text on stdout, exit 0.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            note(&argument_error_line(&e));
            return ExitCode::FAILURE;
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            note(&format!("error: {message}"));
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    let node_id = NodeId::new(args.node).ok_or("node id out of range")?;
    let period = Duration::from_micros(u64::from(args.period_us));
    let mut config = NodeConfig::paper(node_id);
    config.exchange_period_us = args.period_us;
    if args.constant {
        config.strut.mode = DamperMode::ConstantOrifice;
    }
    if args.fd {
        config.format = FrameFormat::Fd;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot install the signal handler: {e}"))?;
    // After the signal handler's thread is started (it keeps the ordinary policy and CPUs),
    // before anything else: the memory allocated from here on is locked too.
    let applied = damper_realtime::apply(&args.realtime).map_err(|e| e.to_string())?;
    let socket = Port::open(&args.bus, node_id, config.format)
        .map_err(|e| format!("cannot open CAN interface {}: {e}", args.bus))?;
    let mut node = Node::new(
        config,
        socket,
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .map_err(|e| format!("node configuration: {e}"))?;
    node.start().map_err(|e| format!("start: {e:?}"))?;
    // A read never waits longer than a period, even if a readiness report was stale.
    node.bus()
        .set_read_timeout(period)
        .map_err(|e| format!("{}: {e}", args.bus))?;
    let mut waiter = Waiter::new(period).map_err(|e| format!("period timer: {e}"))?;
    let set = if args.fd { "CAN FD" } else { "classic CAN" };
    note(&format!(
        "damper-node {}: listening on {} ({set})",
        args.node, args.bus
    ));
    note(&format!("damper-node {}: real time: {applied}", args.node));

    // `bus_error`: the error was said (until a frame arrives again). `backoff`: leave the
    // socket alone until the next tick, so that a socket in error is retried once a period.
    let (mut bus_error, mut backoff) = (false, false);
    while !stop.load(Ordering::SeqCst) {
        let bus: &Port = node.bus();
        let source = (!backoff).then(|| bus.as_fd());
        let ready = waiter.wait(source).map_err(|e| format!("poll: {e}"))?;
        // One frame per pass, so that a steady stream of frames cannot hold back the ticks.
        if ready.source_ready {
            match embedded_can::nb::Can::receive(node.bus()) {
                Ok(frame) => {
                    bus_error = false;
                    if let Err(e) = node.handle_frame_as(&frame, frame.format()) {
                        note(&format!("damper-node {}: {e:?}", args.node));
                    }
                }
                Err(nb::Error::WouldBlock) => {}
                Err(nb::Error::Other(e)) => {
                    // E.g. the interface is down: say so once, then retry once a period
                    // until it is back.
                    if !bus_error {
                        note(&format!("damper-node {}: bus: {e}", args.node));
                    }
                    bus_error = true;
                    backoff = true;
                }
            }
        }
        for _ in 0..ready.ticks {
            if let Err(e) = node.tick() {
                note(&format!("damper-node {}: tick: {e:?}", args.node));
            }
        }
        if ready.ticks > 0 {
            backoff = false;
        }
    }
    let c = node.counters();
    writeln!(
        std::io::stdout().lock(),
        "damper-node {}: steps {} answered {} corrupt {} lost {} repeated {} wrong_sequence {} \
         watchdog_trips {} rejected_params {} foreign {} wrong_format {} xcp_dropped {} valve_duty {} missed_ticks {} {}",
        args.node,
        node.core().steps(),
        c.answered,
        c.corrupt,
        c.lost,
        c.repeated,
        c.wrong_sequence,
        c.watchdog_trips,
        c.rejected_params,
        c.foreign_frames,
        c.wrong_format,
        c.xcp_dropped,
        node.valve().duty,
        waiter.missed_ticks(),
        applied
    )
    .map_err(|e| format!("stdout: {e}"))?;
    Ok(())
}

/// A command-line error as one line, as `damper-host` gives it (docs/cli.md): clap's message
/// and its tip, without the usage block.
fn argument_error_line(error: &clap::Error) -> String {
    let rendered = error.render().to_string();
    let parts: Vec<&str> = rendered
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with("Usage: ") && !l.starts_with("For more information")
        })
        .collect();
    let message = parts.join("; ");
    let message = message.strip_prefix("error: ").unwrap_or(&message);
    format!("error: {message} (see damper-node --help)")
}

/// A line on stderr; a failed write is dropped (`eprintln!` would panic on a closed pipe, and
/// there is nowhere left to report it).
fn note(message: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{message}");
}
