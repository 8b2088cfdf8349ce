//! Hostile command lines and parameter files against the real binary: each gets a one-line
//! error naming what is wrong and exit status 1 or 2, promptly, before any work or bus.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long a refusal may take (it comes before any work).
const PROMPT: Duration = Duration::from_secs(5);

/// Runs `damper-host args`, checks it fails within [`PROMPT`] with `expected` in its stderr
/// and no stdout, and returns the stderr.
fn refused(args: &[&str], expected: &str) -> String {
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > PROMPT {
            let _ = child.kill();
            panic!("{args:?} still running after {PROMPT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let code = output.status.code();
    assert!(
        matches!(code, Some(1 | 2)),
        "{args:?}: exit {code:?}, {stderr}"
    );
    assert!(
        stderr.contains(expected),
        "{args:?}: {expected:?} not in {stderr:?}"
    );
    assert!(
        stderr.len() < 2000,
        "{args:?}: {} bytes of error",
        stderr.len()
    );
    stderr
}

#[test]
fn drives_the_bus_cannot_carry_are_refused_not_run() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("d");
    let dir = dir.to_str().unwrap();
    refused(
        &["dyno", "--amplitude", "1e308", "--freq", "1", "--out", dir],
        "--amplitude 1e308: more than the Motion frame carries (8.39 m)",
    );
    refused(
        &["dyno", "--amplitude", "0.5", "--freq", "100", "--out", dir],
        "peak velocity 314.1593 m/s, more than the Motion frame carries",
    );
    refused(
        &["dyno", "--freq", "0.001", "--cycles", "1000", "--out", dir],
        "more than 3.6e6 (an hour at 1 kHz)",
    );
    assert!(!out.path().join("d").exists(), "nothing written");
}

#[test]
fn rates_and_periods_beyond_the_plants_stability_are_refused() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("r");
    let dir = dir.to_str().unwrap();
    for rate in ["1", "20"] {
        refused(
            &[
                "run",
                "--bus",
                "loopback",
                "--rate",
                rate,
                "--duration",
                "0.01",
                "--out",
                dir,
            ],
            "numerics.exchange_period_s must be at most 0.0136 s",
        );
    }
    let config = out.path().join("period.toml");
    for (numerics, expected) in [
        ("exchange_period_s = 100", "must be at most 0.0136 s"),
        (
            "exchange_period_s = 1e-9\nsubsteps_per_exchange = 1",
            "exchanges (CSV rows)",
        ),
        ("substeps_per_exchange = 1000000000", "must be 1 to 1000"),
        (
            "exchange_period_s = 0.01\nsubsteps_per_exchange = 1",
            "use at least 8 sub-steps",
        ),
    ] {
        std::fs::write(&config, format!("[numerics]\n{numerics}\n")).unwrap();
        refused(
            &[
                "simulate",
                "--config",
                config.to_str().unwrap(),
                "--out",
                dir,
            ],
            expected,
        );
    }
    assert!(!out.path().join("r").exists(), "nothing written");
}

#[test]
fn values_the_node_cannot_represent_or_that_contradict_each_other_are_refused() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("s");
    let dir = dir.to_str().unwrap();
    refused(
        &["simulate", "--tf", "1e308", "--out", dir],
        "relief.tuning_factor is too large for the node's f32 arithmetic",
    );
    let config = out.path().join("car.toml");
    for (toml, expected) in [
        (
            "[relief]\nrelief_pressure_pa = 1e40",
            "relief_pressure_pa is too large",
        ),
        (
            "[damper]\nrod_area_m2 = 3e-3",
            "rod_area_m2 must be below damper.piston_area_m2",
        ),
        (
            "[damper]\npiston_discharge_coefficient = 5.0",
            "must be in (0, 1]",
        ),
        (
            "[damper]\npiston_orifice_count = 0.5",
            "must be a whole number >= 1",
        ),
    ] {
        std::fs::write(&config, format!("{toml}\n")).unwrap();
        refused(
            &[
                "simulate",
                "--config",
                config.to_str().unwrap(),
                "--out",
                dir,
            ],
            expected,
        );
        refused(&["params", "--config", config.to_str().unwrap()], expected);
    }
    refused(
        &[
            "node",
            "set",
            "--bus",
            "vcan-none",
            "--node",
            "0",
            "--reseat",
            "2",
        ],
        "must be in (0, 1], got 2",
    );
    refused(
        &[
            "node",
            "set",
            "--bus",
            "vcan-none",
            "--node",
            "0",
            "--tf",
            "1e308",
        ],
        "too large for the node's f32 arithmetic",
    );
    for duration in ["nan", "-1", "1e308"] {
        refused(
            &[
                "faultproxy",
                "--host-side",
                "a",
                "--node-side",
                "b",
                &format!("--duration={duration}"),
            ],
            "--duration",
        );
    }
}

#[test]
fn endless_huge_and_long_valued_files_are_refused_without_reading_them_whole() {
    refused(
        &["simulate", "--config", "/dev/zero"],
        "config /dev/zero: a device, not a parameter file: not read",
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.toml");
    let mut file = std::fs::File::create(&path).unwrap();
    writeln!(
        file,
        "[relief]\ntuning_factor = \"{}\"",
        "x".repeat(50_000_000)
    )
    .unwrap();
    drop(file);
    refused(
        &["simulate", "--config", path.to_str().unwrap()],
        "larger than",
    );
    std::fs::write(
        &path,
        format!("[relief]\ntuning_factor = \"{}\"\n", "x".repeat(100_000)),
    )
    .unwrap();
    let stderr = refused(
        &["simulate", "--config", path.to_str().unwrap()],
        "more characters",
    );
    assert!(stderr.len() < 1000, "{stderr}");
}

/// `--tf` decides the relief pressure even when the file fixes one (it used to be ignored
/// then, silently: "tf = 2" printed, the tf = 1 results written).
#[test]
fn tf_on_the_command_line_overrides_a_fixed_relief_pressure_in_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("fixed.toml");
    std::fs::write(&config, "[relief]\nrelief_pressure_pa = 6.04524e5\n").unwrap();
    let peak_force = |tf: &str| {
        let out = dir.path().join(format!("tf{tf}"));
        let status = Command::new(env!("CARGO_BIN_EXE_damper-host"))
            .args([
                "simulate",
                "--damper",
                "sequential",
                "--duration",
                "0.5",
                "--tf",
                tf,
            ])
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        json["runs"][0]["metrics"]["struts"][0]["peak_damper_force_n"]
            .as_f64()
            .unwrap_or_else(|| panic!("no peak force in {json}"))
    };
    let (one, two) = (peak_force("1"), peak_force("2"));
    assert!(
        two > one * 1.2,
        "peak front force {one} N at tf 1, {two} N at tf 2"
    );
}
