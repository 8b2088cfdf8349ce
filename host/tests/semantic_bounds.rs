//! Settings that would make a result silently wrong, refused in one line before any work:
//! random roads shorter than the run, loose solver tolerances, transmissibility frequencies
//! below the time cap, merged result records no run writes; and the `tune` baseline on the
//! coupling of the runs it is compared with.

use std::path::Path;
use std::time::{Duration, Instant};

/// How long a refusal may take (it comes before any work).
const PROMPT: Duration = Duration::from_secs(5);

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

/// Runs `damper-host args` and checks that it fails promptly with one line holding `expected`.
fn refused(args: &[&str], expected: &str) {
    let started = Instant::now();
    let output = damper_host(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        started.elapsed() < PROMPT,
        "{args:?} took {:?}",
        started.elapsed()
    );
    let code = output.status.code();
    assert!(
        matches!(code, Some(1 | 2)),
        "{args:?}: exit {code:?}, {stderr}"
    );
    assert!(
        stderr.contains(expected),
        "{args:?}: {expected:?} not in {stderr:?}"
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_run_longer_than_its_random_road_is_refused_by_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    let covers = "60 s at 11.11 m/s covers 666.60 m, more than the generated road \
                  (road.random_length_m = 250 m)";
    refused(
        &[
            "tune",
            "--inputs",
            "random",
            "--duration",
            "60",
            "--out",
            out,
        ],
        covers,
    );
    refused(
        &[
            "simulate",
            "--scenario",
            "random",
            "--duration",
            "60",
            "--out",
            out,
        ],
        covers,
    );
    refused(
        &[
            "run",
            "--bus",
            "loopback",
            "--scenario",
            "random",
            "--duration",
            "60",
            "--out",
            out,
        ],
        covers,
    );
    for length in ["1e-300", "50", "nan", "1e6"] {
        let config = write(
            dir.path(),
            "road.toml",
            &format!("[road]\nrandom_length_m = {length}\n"),
        );
        refused(
            &[
                "tune", "--inputs", "random", "--config", &config, "--out", out,
            ],
            "road.random_length_m must be 90.9 m (one wavelength of the standard's lowest \
             frequency, 0.011 cycles/m) to 100000 m",
        );
    }
    assert!(!dir.path().join("o").exists(), "nothing written");
}

#[test]
fn a_solver_tolerance_looser_than_its_promise_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    for tolerance in ["1e-2", "1e-3", "2e-4"] {
        let config = write(
            dir.path(),
            "tol.toml",
            &format!("[numerics]\nrelative_tolerance = {tolerance}\n"),
        );
        refused(
            &[
                "simulate",
                "--config",
                &config,
                "--out",
                out.to_str().unwrap(),
            ],
            "numerics.relative_tolerance must be 1e-12 to 1e-4",
        );
    }
}

#[test]
fn transmissibility_frequencies_below_the_time_cap_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    let below =
        "Hz: below 0.0025 Hz, where the 5 periods a point needs take more than its 2000 s cap";
    for (from, shown) in [("1e-6", "0.000001"), ("0.002", "0.002")] {
        refused(
            &[
                "transmissibility",
                "--model",
                "1dof",
                "--from",
                from,
                "--out",
                out,
            ],
            &format!("--from {shown} {below}"),
        );
    }
    refused(
        &[
            "transmissibility",
            "--from",
            "1e-7",
            "--to",
            "1e-6",
            "--points",
            "1",
            "--out",
            out,
        ],
        &format!("--from 0.0000001 {below}"),
    );
}

#[test]
fn the_tune_baseline_runs_under_the_coupling_of_the_bus_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (tune, simulate) = (dir.path().join("tune"), dir.path().join("simulate"));
    let common = ["--scenario", "half-round", "--duration", "1"];
    let ran = damper_host(&[
        "tune",
        "--bus",
        "loopback",
        "--tf",
        "1",
        "--inputs",
        "half-round",
        "--duration",
        "1",
        "--out",
        tune.to_str().unwrap(),
    ]);
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let text = String::from_utf8_lossy(&ran.stdout);
    assert!(
        text.contains("road inputs, the baseline's and every setting's: sampled coupling"),
        "{text}"
    );
    let mut args = vec!["simulate", "--damper", "constant", "--coupling", "sampled"];
    args.extend(common);
    args.extend(["--out", simulate.to_str().unwrap()]);
    let ran = damper_host(&args);
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let tuned = json(&tune.join("metrics.json"));
    assert_eq!(tuned["road_coupling"], "sampled");
    let baseline = &tuned["baseline_constant_orifice"]["inputs"][0]["metrics"];
    let in_process = &json(&simulate.join("metrics.json"))["runs"][0]["metrics"];
    for key in [
        "peak_heave_m",
        "peak_heave_accel_m_s2",
        "wk_rms_heave_accel_m_s2",
    ] {
        assert_eq!(baseline[key], in_process[key], "{key}");
    }
}
