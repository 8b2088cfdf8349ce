//! The emulated board: `stm32f4-emu` (firmware/boards/stm32f4/emu) running a board ELF, the
//! binary a user flashes, on a SocketCAN interface, with its events and statistics files
//! (the emulator's command line and files: its README and docs/testing.md).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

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
    /// Starts the emulator on `elf` joining `interface`, with further emulator arguments
    /// (`--mask-tim2-at-ms`, ...), and waits up to 20 s (the emulator runs under emulation in
    /// the VM) until the board has synchronised to the bus (its `can_sync` event), or has
    /// exited or said it will not (`not synchronising`); the test then checks which.
    pub fn start(elf: &BoardElf, interface: &str, extra: &[&str]) -> Self {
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
        let mut board = Self {
            child: Some(child),
            events,
            stats,
            _files: files,
        };
        board.wait_until(Duration::from_secs(20), |events| {
            events.iter().any(|e| e["event"] == "can_sync")
        });
        board
    }

    /// The events written so far.
    pub fn events(&self) -> Vec<serde_json::Value> {
        read_events(&self.events)
    }

    /// Waits up to `timeout` until `done` holds for the events so far or the emulator has
    /// exited; returns whether `done` held.
    pub fn wait_until(
        &mut self,
        timeout: Duration,
        done: impl Fn(&[serde_json::Value]) -> bool,
    ) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            if done(&self.events()) {
                return true;
            }
            let exited = self
                .child
                .as_mut()
                .is_none_or(|c| c.try_wait().ok().flatten().is_some());
            if exited || Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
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
        let stats = std::fs::read_to_string(&self.stats)
            .ok()
            .map(|text| {
                serde_json::from_str(&text)
                    .unwrap_or_else(|e| panic!("emulator stats {text:?}: {e}"))
            })
            .unwrap_or(serde_json::Value::Null);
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

/// The complete lines of an events file (a line being written is left for the next read).
fn read_events(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.split_inclusive('\n')
        .filter(|line| line.ends_with('\n') && !line.trim().is_empty())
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
