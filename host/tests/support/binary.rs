//! The binary under test, for the host's command-line tests.

use std::process::{Command, Output};

/// Runs `damper-host` with `args` and waits for it.
pub fn damper_host(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args(args)
        .output()
        .expect("damper-host runs")
}
