//! `damper-host a2l`: writes a node's A2L file (docs/protocol.md, "XCP").

use std::io::Write;
use std::path::PathBuf;

use damper_host::files::a2l::{a2l, XcpBus};
use damper_protocol::NodeId;

use super::CommandError;

/// Arguments of `a2l`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Node id (0 = front, 1 = rear).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=1))]
    node: u8,
    /// Describe the CAN FD transport (64-byte XCP packets) instead of classic CAN.
    #[arg(long)]
    fd: bool,
    /// File to write [default: standard output].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Writes the A2L to `--out` or standard output.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let node = NodeId::new(args.node).ok_or("node id out of range")?;
    let bus = XcpBus {
        max_packet_bytes: if args.fd { 64 } else { 8 },
        ..XcpBus::CLASSIC
    };
    let text = a2l(node, bus);
    match &args.out {
        Some(path) => std::fs::write(path, text)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?,
        None => {
            super::console::require_open_stdout()?;
            write!(super::console::stdout(), "{text}")?;
        }
    }
    Ok(())
}
