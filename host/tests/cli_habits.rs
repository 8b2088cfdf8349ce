//! The command-line habits a user brings from other tools: a negative number is a value that
//! reaches the option's own check (`--tf -1`, `--tf -1,2`), rates and bit rates take SI
//! suffixes (`500k`, `1M`, `1e6`), `--help` shows every option's default (`--coupling`'s as
//! the command has it), and outputs name things as the command line does, never by their
//! Rust names (`WkRms`, `OneDof`, `Some(..)`).

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The one stderr line of a refused command line.
fn refusal(args: &[&str]) -> String {
    let output = damper_host(args);
    assert_eq!(output.status.code(), Some(1), "{args:?} should be refused");
    let stderr = text(&output.stderr);
    assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
    stderr
}

#[test]
fn a_negative_value_reaches_the_options_own_check() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["simulate", "--tf", "-1"],
            "tuning factor must be finite and > 0, got -1",
        ),
        (
            &["tune", "--tf", "-1,2"],
            "tuning factor must be finite and > 0, got -1",
        ),
        (&["transmissibility", "--tf", "-0.5"], "got -0.5"),
        (
            &["dyno", "--amplitude", "-0.02"],
            "must be finite and > 0, got -0.02",
        ),
        (
            &["dyno", "--freq", "-1,2"],
            "must be finite and > 0, got -1",
        ),
        (
            &["run", "--rate", "-5"],
            "must be finite and > 0 Hz, got -5",
        ),
    ];
    for (args, reason) in cases {
        let stderr = refusal(args);
        assert!(stderr.contains(reason), "{args:?}: {stderr}");
        assert!(
            !stderr.contains("unexpected argument"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn rates_and_bit_rates_take_si_suffixes() {
    let timing = |args: &[&str]| {
        let output = damper_host(&[&["timing"], args].concat());
        text(&output.stdout)
    };
    let plain = timing(&["--bitrate", "500000", "--rate", "500"]);
    assert!(plain.contains("500"), "{plain}");
    assert_eq!(timing(&["--bitrate", "500k", "--rate", "500"]), plain);
    assert_eq!(timing(&["--bitrate", "0.5M", "--rate", "0.5k"]), plain);
    let fd = timing(&["--fd", "--bitrate", "1000000", "--data-bitrate", "5000000"]);
    assert_eq!(
        timing(&["--fd", "--bitrate", "1e6", "--data-bitrate", "5M"]),
        fd
    );
    assert_eq!(
        timing(&["--fd", "--bitrate", "1M", "--node-clock-hz", "168M"]),
        fd
    );
    let stderr = refusal(&["timing", "--bitrate", "2M"]);
    assert!(
        stderr.contains("from 10000 to 1000000, got 2000000"),
        "{stderr}"
    );
    let stderr = refusal(&["timing", "--bitrate", "1m"]);
    assert!(stderr.contains("mega is M"), "{stderr}");
}

#[test]
fn help_shows_each_commands_own_default_coupling() {
    let help = |command: &str| text(&damper_host(&[command, "--help"]).stdout);
    assert!(help("simulate").contains("[default: sampled]"));
    for command in ["transmissibility", "tune"] {
        assert!(
            help(command).contains("[default: continuous, or sampled if the relief valve"),
            "{command}"
        );
    }
    let run = help("run");
    for default in [
        "[default: 1M]",
        "[default: 5M]",
        "[default: lockstep]",
        "[default: vcan0]",
    ] {
        assert!(run.contains(default), "run --help lacks {default}");
    }
}

/// Rust names a user should never read.
const RUST_NAMES: [&str; 8] = [
    "WkRms",
    "OneDof",
    "HalfCar",
    "Some(",
    "None",
    "FaultCounters",
    "ReliefPressurePa",
    "ForceCapN",
];

fn assert_user_names(what: &str, output: &str) {
    for name in RUST_NAMES {
        assert!(!output.contains(name), "{what} says {name}: {output}");
    }
}

#[test]
fn outputs_name_criteria_and_counts_as_the_command_line_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tune");
    let tune = damper_host(&[
        "tune",
        "--inputs",
        "half-round",
        "--tf",
        "1,2",
        "--duration",
        "0.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = text(&tune.stdout);
    assert!(stdout.contains("recommended by wk-rms"), "{stdout}");
    assert_user_names("tune", &stdout);
    let out = dir.path().join("run");
    let run = damper_host(&[
        "run",
        "--bus",
        "loopback",
        "--duration",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = text(&run.stdout);
    assert!(stdout.contains("node steps 200, 200"), "{stdout}");
    assert_user_names("run", &stdout);
}
