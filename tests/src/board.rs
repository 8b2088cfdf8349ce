//! The emulated board: `stm32f4-emu` (firmware/boards/stm32f4/emu) running a board ELF, the
//! binary a user flashes, on a SocketCAN interface, with its events and statistics files
//! (the emulator's command line and files: its README and docs/testing.md).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use damper_host::coupling::bus::socket::SocketTransport;
use damper_host::coupling::bus::Transport;
use damper_protocol::{FrameId, NodeId};

use crate::{bin, bin_dir};

/// Where the board ELFs are: `$DAMPER_BOARD_ELFS`, else `board-elfs` beside the binaries'
/// directory (target/board-elfs natively, /opt/board-elfs in the VM), as tests/vm/build-board
/// leaves them.
pub fn board_elf_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DAMPER_BOARD_ELFS") {
        return PathBuf::from(dir);
    }
    let bins = bin_dir();
    bins.parent().unwrap_or(&bins).join("board-elfs")
}

/// A board ELF of tests/vm/build-board (`node0-1M`, `node1-1M`, `node0-500k`, ...) and the
/// sha256 it was built with.
#[derive(Debug, Clone)]
pub struct BoardElf {
    /// The ELF.
    pub path: PathBuf,
    /// Its sha256 (hex), from `NAME.elf.sha256` (sha256sum's format).
    pub sha256: String,
}

impl BoardElf {
    /// The ELF called `name`; panics if it or its hash is missing.
    pub fn named(name: &str) -> Self {
        let path = board_elf_dir().join(format!("{name}.elf"));
        let hash_file = board_elf_dir().join(format!("{name}.elf.sha256"));
        let text = std::fs::read_to_string(&hash_file).unwrap_or_else(|e| {
            panic!(
                "{}: {e} (tests/vm/build-board builds the board ELFs)",
                hash_file.display()
            )
        });
        let sha256 = text
            .split_whitespace()
            .next()
            .unwrap_or_default()
            .to_owned();
        assert!(
            sha256.len() == 64 && path.exists(),
            "{}: no ELF or no hash",
            path.display()
        );
        Self { path, sha256 }
    }
}

/// A running `stm32f4-emu`, stopped with SIGTERM (it then writes its statistics) when
/// [`EmulatedBoard::stop`] is called, killed when dropped.
#[derive(Debug)]
pub struct EmulatedBoard {
    child: Option<Child>,
    events: PathBuf,
    stats: PathBuf,
    _files: tempfile::TempDir,
}

/// What an emulator run left: its exit status, standard error, statistics and events.
#[derive(Debug)]
pub struct BoardRun {
    /// The exit status (0 on a clean stop).
    pub status: ExitStatus,
    /// Its standard error.
    pub stderr: String,
    /// The `--stats` object (`Null` if it wrote none).
    pub stats: serde_json::Value,
    /// The `--events` lines, in order.
    pub events: Vec<serde_json::Value>,
}

impl BoardRun {
    /// The events called `name` (`"boot"`, `"pwm_duty"`, ...), in order.
    pub fn events_named(&self, name: &str) -> Vec<&serde_json::Value> {
        self.events.iter().filter(|e| e["event"] == name).collect()
    }
}

/// Emulated time of an event [ns].
pub fn event_time_ns(event: &serde_json::Value) -> u64 {
    event["t_ns"]
        .as_u64()
        .unwrap_or_else(|| panic!("event without t_ns: {event}"))
}

impl EmulatedBoard {
    /// Starts the emulator on `elf`, the board of node `node`, joining `interface`, with
    /// further emulator arguments (`--mask-tim2-at-ms`, ...), and waits until the board has
    /// joined the bus: its first heartbeat on `interface` (sent from init, every 100 ms; the
    /// events file is written as the emulator goes, so the bus is the live sign). Panics if
    /// none comes within 20 s (the emulator runs under emulation in the VM).
    pub fn start(elf: &BoardElf, node: NodeId, interface: &str, extra: &[&str]) -> Self {
        let mut listener = SocketTransport::open(interface, None)
            .unwrap_or_else(|e| panic!("cannot listen on {interface}: {e}"));
        let node_arg = node.value().to_string();
        let mut args = vec!["--node", node_arg.as_str()];
        args.extend_from_slice(extra);
        let board = Self::spawn(elf, interface, &args);
        let heartbeat = FrameId::Heartbeat(node).raw();
        let deadline = Instant::now() + Duration::from_secs(20);
        while let Ok(Some(received)) = listener.receive_until(deadline) {
            if received.frame.raw_id() == heartbeat {
                return board;
            }
        }
        let run = board.stop();
        panic!(
            "the emulated board of node {} sent no heartbeat on {interface} in 20 s: exit {}, \
             stderr {:?}, stats {}",
            node.value(),
            run.status,
            run.stderr.trim(),
            run.stats
        );
    }

    /// Starts the emulator on `elf` joining `interface`, without waiting for anything.
    pub fn spawn(elf: &BoardElf, interface: &str, extra: &[&str]) -> Self {
        let files = tempfile::tempdir().expect("a temporary directory");
        let (events, stats) = (files.path().join("events"), files.path().join("stats"));
        let child = Command::new(bin("stm32f4-emu"))
            .arg("--elf")
            .arg(&elf.path)
            .args(["--elf-sha256", &elf.sha256, "--can", interface, "--events"])
            .arg(&events)
            .arg("--stats")
            .arg(&stats)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot start stm32f4-emu from {}: {e} (tests/vm/build-board)",
                    bin_dir().display()
                )
            });
        Self {
            child: Some(child),
            events,
            stats,
            _files: files,
        }
    }

    /// Stops the emulator (SIGTERM; SIGKILL after 10 s) and returns what it left.
    pub fn stop(mut self) -> BoardRun {
        let mut child = self.child.take().expect("a running emulator");
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let output = child.wait_with_output().expect("the emulator's exit");
        // No statistics (an empty file: it did not get as far as writing them) are Null.
        let text = std::fs::read_to_string(&self.stats).unwrap_or_default();
        let stats = match text.trim() {
            "" => serde_json::Value::Null,
            json => serde_json::from_str(json)
                .unwrap_or_else(|e| panic!("emulator stats {text:?}: {e}")),
        };
        BoardRun {
            status: output.status,
            stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
            stats,
            events: read_events(&self.events),
        }
    }
}

impl Drop for EmulatedBoard {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The lines of an events file.
fn read_events(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .filter(|line| !line.trim().is_empty())
        .map(|line| {
            serde_json::from_str(line).unwrap_or_else(|e| panic!("event line {line:?}: {e}"))
        })
        .collect()
}

/// Where a test leaves files for checks outside the VM (`$DAMPER_ARTEFACTS`, the VM's
/// /results: tests/vm/run's VM_ARTEFACTS brings them back): `None` when unset.
pub fn artefacts_dir() -> Option<PathBuf> {
    std::env::var_os("DAMPER_ARTEFACTS").map(PathBuf::from)
}
