//! `damper-node`'s command line: errors are one line on stderr and exit status 1, as
//! `damper-host`'s are (docs/cli.md); `--help` exits 0. No CAN interface is needed.

use std::process::Command;

fn damper_node(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_damper-node"))
        .args(args)
        .output()
        .expect("damper-node starts")
}

#[test]
fn a_command_line_error_is_one_line_and_exit_status_1() {
    for args in [
        &["--node", "5"][..],
        &["--node", "0", "--period-us", "7"],
        &["--node", "0", "--no-such-option"],
        &[],
    ] {
        let output = damper_node(args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr:?}");
        assert!(stderr.starts_with("error: "), "{args:?}: {stderr:?}");
        assert!(stderr.contains("(see damper-node --help)"), "{stderr:?}");
    }
}

#[test]
fn help_exits_0_on_stdout() {
    let output = damper_node(&["--help"]);
    assert_eq!(output.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&output.stdout).contains("--period-us"));
}
