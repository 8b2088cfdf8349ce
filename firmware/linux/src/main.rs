//! `damper-node`: the firmware's node runtime as a Linux process on SocketCAN, one process
//! per strut, for rigs driven from a PC and for CI (on vcan0). The valve actuator and status
//! pin are simulated: their last states are printed when the process ends.
//!
//! The process waits for frames with a timeout that ends at the next tick of its
//! monotonic-clock period timer, so frames are answered as they arrive and the watchdog and
//! heartbeat run on time. SIGINT/SIGTERM end it cleanly with a summary line of its counters.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use damper_firmware::node::{Node, NodeConfig};
use damper_firmware::recording::{RecordingPin, RecordingValve};
use damper_firmware::DamperMode;
use damper_protocol::NodeId;
use socketcan::{CanSocket, Socket};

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
    /// Exchange period in microseconds (the tick of watchdog and heartbeat).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(100..=100_000))]
    period_us: u32,
    /// Start as a constant-orifice damper instead of sequential.
    #[arg(long)]
    constant: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    let node_id = NodeId::new(args.node).ok_or("node id out of range")?;
    let period = Duration::from_micros(u64::from(args.period_us));
    let mut config = NodeConfig::paper(node_id);
    config.step_s = period.as_secs_f32();
    if args.constant {
        config.strut.mode = DamperMode::ConstantOrifice;
    }
    let socket = CanSocket::open(&args.bus).map_err(|e| {
        format!(
            "cannot open CAN interface {}: {e} (does it exist and is it up?)",
            args.bus
        )
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot install the signal handler: {e}"))?;
    let mut node = Node::new(
        config,
        socket,
        RecordingValve::default(),
        RecordingPin::default(),
    )
    .map_err(|e| format!("node configuration: {e}"))?;
    node.start().map_err(|e| format!("start: {e:?}"))?;
    eprintln!("damper-node {}: listening on {}", args.node, args.bus);

    let mut next_tick = Instant::now() + period;
    let mut bus_error = false;
    while !stop.load(Ordering::SeqCst) {
        let wait = next_tick
            .saturating_duration_since(Instant::now())
            .max(Duration::from_micros(50));
        node.bus()
            .set_read_timeout(wait)
            .map_err(|e| format!("{}: {e}", args.bus))?;
        // One frame per pass, so that a steady stream of frames cannot hold back the ticks.
        match embedded_can::nb::Can::receive(node.bus()) {
            Ok(frame) => {
                bus_error = false;
                if let Err(e) = node.handle_frame(&frame) {
                    eprintln!("damper-node {}: {e:?}", args.node);
                }
            }
            Err(nb::Error::WouldBlock) => {}
            Err(nb::Error::Other(e)) => {
                // E.g. the interface is down: say so once, then poll gently until it is back.
                if !bus_error {
                    eprintln!("damper-node {}: bus: {e}", args.node);
                }
                bus_error = true;
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let now = Instant::now();
        while now >= next_tick {
            if let Err(e) = node.tick() {
                eprintln!("damper-node {}: tick: {e:?}", args.node);
            }
            next_tick += period;
        }
    }
    let c = node.counters();
    println!(
        "damper-node {}: steps {} answered {} corrupt {} lost {} repeated {} wrong_sequence {} \
         watchdog_trips {} rejected_params {} foreign {} valve_duty {}",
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
        node.valve().duty
    );
    Ok(())
}
