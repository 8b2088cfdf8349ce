//! `stm32f4-emu`: runs the board ELF on an emulated STM32F405 whose bxCAN joins a SocketCAN
//! interface. See the crate README for the command line contract.

use std::fs::File;
use std::io::{LineWriter, Write};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::Parser;
use stm32f4_emu::bus::SocketCanBus;
use stm32f4_emu::events::Recorder;
use stm32f4_emu::machine::{Machine, Options, Outcome};
use stm32f4_emu::{clock, elf};

/// Runs the flashed board binary on an emulated STM32F405 with its bxCAN on SocketCAN.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    /// The board ELF as `firmware/boards/stm32f4` builds it.
    #[arg(long)]
    elf: String,
    /// Refuse the ELF unless its sha256 is this (hex).
    #[arg(long)]
    elf_sha256: Option<String>,
    /// SocketCAN interface the bxCAN joins (classic frames), e.g. vcan0.
    #[arg(long)]
    can: String,
    /// The bus's bit rate [bit/s]: the bxCAN synchronises only if its BTR gives this rate.
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    bus_bitrate: u32,
    /// Write events as JSON lines to this file.
    #[arg(long)]
    events: Option<String>,
    /// Write statistics as one JSON object to this file at exit.
    #[arg(long)]
    stats: Option<String>,
    /// Test hook: mask TIM2 in the NVIC from this emulated time [ms] until the next reset.
    #[arg(long)]
    mask_tim2_at_ms: Option<u64>,
    /// Exit 0 after this much emulated time [ms].
    #[arg(long)]
    stop_after_ms: Option<u64>,
    /// The node the board is (0..63), for the statistics' owned ids; default: inferred from
    /// the first Force or heartbeat frame it sends.
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..64))]
    node: Option<u32>,
}

fn create(path: &str) -> Result<File, String> {
    File::create(path).map_err(|e| format!("{path}: {e}"))
}

fn run(cli: &Cli) -> Result<Outcome, String> {
    let image = elf::load(&cli.elf, cli.elf_sha256.as_deref()).map_err(|e| e.to_string())?;
    let events: Option<Box<dyn Write>> = match &cli.events {
        // One line per event, written as it happens, so the file can be followed during a run.
        Some(path) => Some(Box::new(LineWriter::new(create(path)?))),
        None => None,
    };
    let stats_file = cli.stats.as_deref().map(create).transpose()?;
    let options = Options {
        bus_bps: cli.bus_bitrate,
        mask_tim2_at: cli.mask_tim2_at_ms.map(clock::from_ms),
        stop_after: cli.stop_after_ms.map(clock::from_ms),
    };
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .map_err(|e| format!("signal handler: {e}"))?;
    }
    let mut machine = Machine::new(&image, options, Recorder::new(events, false, cli.node))
        .map_err(|e| e.to_string())?;
    // The bus's clock, which emulated time never runs ahead of, starts here: after the
    // engine's set-up (hundreds of ms in a VM), so that the board does not start behind.
    let mut bus = SocketCanBus::open(&cli.can).map_err(|e| e.to_string())?;
    let outcome = machine.run(&mut bus, &stop).map_err(|e| e.to_string());
    let log = &mut machine.board_mut().log;
    let flushed = log.finish().map_err(|e| format!("events: {e}"));
    if let Some(mut file) = stats_file {
        writeln!(file, "{}", log.stats()).map_err(|e| format!("stats: {e}"))?;
    }
    flushed?;
    outcome
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            let _ = e.print(); // --help, --version
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // clap's message in one line: what is wrong, without the usage and help hint.
            let text = e.to_string();
            let message: Vec<&str> = text
                .lines()
                .take_while(|line| !line.starts_with("Usage:"))
                .map(str::trim)
                .filter(|line| !line.is_empty())
                .collect();
            eprintln!("stm32f4-emu: {}", message.join(" "));
            return ExitCode::from(1);
        }
    };
    match run(&cli) {
        Ok(Outcome::Stopped) => ExitCode::SUCCESS,
        Ok(Outcome::Unmodelled(line)) => {
            eprintln!("{line}");
            ExitCode::from(3)
        }
        Err(line) => {
            eprintln!("stm32f4-emu: {line}");
            ExitCode::from(1)
        }
    }
}
