//! Helpers for the system tests: finding and starting the `damper-node` and `damper-host`
//! binaries, and reading what a run left behind.

pub mod board;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Where the binaries are: `$DAMPER_BIN_DIR`, else the cargo target directory of this
/// test executable (`target/<profile>/`).
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DAMPER_BIN_DIR") {
        return PathBuf::from(dir);
    }
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/<test> -> target/<profile>
    exe.parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// Path of a binary of the workspace.
pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// Whether a network interface exists.
pub fn interface_exists(name: &str) -> bool {
    Path::new("/sys/class/net").join(name).exists()
}

/// A `damper-node` process, killed (SIGTERM then SIGKILL) when dropped.
#[derive(Debug)]
pub struct NodeProcess {
    child: Option<Child>,
}

impl NodeProcess {
    /// Starts node `node` on `bus` and waits until it listens.
    pub fn start(node: u8, bus: &str) -> Self {
        Self::start_with(node, bus, &[])
    }

    /// Starts node `node` on `bus` with further `damper-node` arguments and waits until it
    /// listens.
    pub fn start_with(node: u8, bus: &str, extra: &[&str]) -> Self {
        let child = Command::new(bin("damper-node"))
            .args(["--node", &node.to_string(), "--bus", bus])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start damper-node from {}: {e}", bin_dir().display())
            });
        // The node opens its socket within milliseconds; give a slow VM some margin.
        std::thread::sleep(Duration::from_millis(300));
        Self { child: Some(child) }
    }

    /// The process id, e.g. to read `/proc/<pid>/status` while the node runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Stops the node and returns its summary line.
    pub fn stop(mut self) -> String {
        let Some(child) = self.child.take() else {
            return String::new();
        };
        terminate(child)
    }
}

fn terminate(mut child: Child) -> String {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    child
        .wait_with_output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default()
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if let Some(child) = self.child.take() {
            terminate(child);
        }
    }
}

/// `damper-host faultproxy` forwarding between two interfaces while it runs.
#[derive(Debug)]
pub struct FaultProxy {
    child: Option<Child>,
}

impl FaultProxy {
    /// Starts the proxy between `host_side` and `node_side` with `faults`, its seed and fault
    /// options (e.g. `["--seed", "7", "--drop", "0.001"]`).
    pub fn start(host_side: &str, node_side: &str, faults: &[&str]) -> Self {
        let child = Command::new(bin("damper-host"))
            .args([
                "faultproxy",
                "--host-side",
                host_side,
                "--node-side",
                node_side,
            ])
            .args(faults)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start damper-host faultproxy: {e}"));
        // It opens its two sockets within milliseconds; give a slow VM some margin.
        std::thread::sleep(Duration::from_millis(300));
        Self { child: Some(child) }
    }

    /// Stops the proxy (SIGTERM) and returns the JSON summary it prints: what it injected.
    pub fn stop(mut self) -> serde_json::Value {
        let out = self.child.take().map(terminate).unwrap_or_default();
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("proxy summary {out:?}: {e}"))
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        if let Some(child) = self.child.take() {
            terminate(child);
        }
    }
}

/// can-utils' `candump -L` on an interface, writing its log to a file while it runs.
#[derive(Debug)]
pub struct Capture {
    child: Option<Child>,
    log: PathBuf,
}

impl Capture {
    /// Starts `candump -L interface` with its output in `log`.
    pub fn start(interface: &str, log: &Path) -> Self {
        let file = std::fs::File::create(log)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", log.display()));
        let child = Command::new("candump")
            .args(["-L", interface])
            .stdout(file)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start candump: {e}"));
        std::thread::sleep(Duration::from_millis(200));
        Self {
            child: Some(child),
            log: log.to_path_buf(),
        }
    }

    /// Stops candump (SIGTERM: it flushes its log and exits) and returns the log.
    pub fn stop(mut self) -> String {
        if let Some(child) = self.child.take() {
            terminate(child);
        }
        std::fs::read_to_string(&self.log).unwrap_or_else(|e| panic!("{}: {e}", self.log.display()))
    }
}

impl Drop for Capture {
    fn drop(&mut self) {
        if let Some(child) = self.child.take() {
            terminate(child);
        }
    }
}

/// Runs `damper-host` with `args`; panics with its output if it fails.
pub fn host(args: &[&str]) -> Output {
    let output = Command::new(bin("damper-host"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run damper-host: {e}"));
    assert!(
        output.status.success(),
        "damper-host {} failed:\n{}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// The metrics.json a run wrote into `dir`.
pub fn metrics(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("metrics.json"))
        .unwrap_or_else(|e| panic!("no metrics.json in {}: {e}", dir.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad metrics.json: {e}"))
}
