//! The command line's refusals: one line on stderr and exit 1 (bad argument, bad ELF, hash
//! mismatch, no such interface), never a panic.

mod common;

use std::process::Command;

use common::*;

fn emu(args: &[&str]) -> (i32, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_stm32f4-emu"))
        .args(args)
        .output()
        .expect("runs");
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn assert_refused(args: &[&str], says: &str) {
    let (code, stderr) = emu(args);
    assert_eq!(code, 1, "{args:?}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.starts_with("stm32f4-emu: ") && stderr.contains(says),
        "{stderr}"
    );
}

#[test]
fn bad_arguments_are_refused_in_one_line() {
    let elf = board_elf("node0-1M");
    assert_refused(
        &["--elf", &elf, "--can", "vcan0", "--bus-bitrate", "fast"],
        "--bus-bitrate",
    );
    assert_refused(
        &["--elf", &elf, "--can", "vcan0", "--bus-bitrate", "0"],
        "--bus-bitrate",
    );
    assert_refused(&["--elf", &elf, "--can", "vcan0", "--node", "64"], "--node");
    assert_refused(&["--elf", &elf], "--can");
    assert_refused(
        &["--elf", &elf, "--can", "vcan0", "--frobnicate"],
        "--frobnicate",
    );
}

#[test]
fn a_bad_elf_or_hash_is_refused_in_one_line() {
    let elf = board_elf("node0-1M");
    assert_refused(
        &["--elf", "/nonexistent.elf", "--can", "vcan0"],
        "/nonexistent.elf",
    );
    let cargo_toml = crate_dir().join("Cargo.toml");
    assert_refused(
        &["--elf", cargo_toml.to_str().unwrap_or(""), "--can", "vcan0"],
        "not a loadable ARM ELF",
    );
    assert_refused(
        &[
            "--elf",
            &elf,
            "--elf-sha256",
            &"0".repeat(64),
            "--can",
            "vcan0",
        ],
        "sha256 is",
    );
}

#[test]
fn a_missing_interface_is_refused_in_one_line() {
    let elf = board_elf("node0-1M");
    assert_refused(
        &["--elf", &elf, "--can", "nosuchcan9"],
        "CAN interface nosuchcan9",
    );
}
