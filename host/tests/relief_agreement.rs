//! One derivation of the relief pressure: a config file whose `relief.design_*` keys are
//! edited (or that fixes `relief.relief_pressure_pa`) gives the same (P12)_0 in `simulate`,
//! `run`, `tune`, `transmissibility` and `node set`.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use damper_host::config::Config;
use damper_host::coupling::bus::exchange_period::ExchangePeriod;
use damper_host::coupling::bus::loopback::LoopbackBus;
use damper_host::coupling::bus::param_client::ParamClient;
use damper_host::coupling::bus::FrameFormat;
use damper_host::studies::live_tuning::{set_parameters_over, NodeChanges};
use damper_protocol::frame::param::{ParamId, ParamValue};
use damper_protocol::NodeId;

/// A design point away from the paper's (xi 0.7, X_r 0.05 m).
const EDITED_DESIGN: &str = "[relief]\ndesign_damping_ratio = 0.35\ndesign_amplitude_m = 0.08\n";

/// Runs `damper-host` with `args`, then `--config FILE --out DIR`, and returns its
/// metrics.json.
fn metrics(args: &[&str], config: &Path, out: &Path) -> serde_json::Value {
    let output = Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args(args)
        .args(["--config", config.to_str().unwrap(), "--out"])
        .arg(out)
        .output()
        .expect("damper-host runs");
    assert!(
        output.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json");
    serde_json::from_str(&text).expect("JSON")
}

fn pressures(value: &serde_json::Value) -> Vec<f64> {
    value
        .as_array()
        .expect("an array of pressures")
        .iter()
        .map(|p| p.as_f64().expect("a number"))
        .collect()
}

/// The relief pressure `node set --tf TF` leaves on each node of a loopback bus.
fn node_set_pressures(config: &Config, tf: f64) -> Vec<f64> {
    let nodes = [NodeId::FRONT, NodeId::REAR];
    let mut bus = LoopbackBus::paper_nodes(
        &nodes,
        ExchangePeriod::from_micros(1000).unwrap(),
        FrameFormat::Classic,
    )
    .unwrap();
    let mut client = ParamClient::new(Duration::from_millis(100));
    nodes
        .iter()
        .map(|&node| {
            let changes = NodeChanges {
                tuning_factor: Some(tf),
                ..NodeChanges::default()
            };
            let settings = changes.settings(config, node).expect("a finite pressure");
            let mut printed = Vec::new();
            set_parameters_over(&mut bus, &mut client, node, &settings, &mut printed)
                .expect("the node accepts");
            let printed = String::from_utf8(printed).unwrap();
            assert!(printed.contains("(read back, from tf = "), "{printed}");
            match client
                .get(&mut bus, node, ParamId::ReliefPressurePa)
                .unwrap()
            {
                ParamValue::Float(pa) => f64::from(pa),
                other => panic!("relief pressure read back as {other:?}"),
            }
        })
        .collect()
}

fn assert_same(command: &str, got: &[f64], expected: &[f64]) {
    assert_eq!(got.len(), expected.len(), "{command}: {got:?}");
    for (g, e) in got.iter().zip(expected) {
        assert!(
            (g / e - 1.0).abs() < 1e-7,
            "{command}: relief pressures {got:?}, the config derives {expected:?}"
        );
    }
}

#[test]
fn edited_design_keys_give_one_relief_pressure_in_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("design.toml");
    std::fs::write(&file, EDITED_DESIGN).unwrap();
    let config = Config::load(&file).unwrap();
    let expected = config.half_car_relief_pressures_pa().to_vec();
    let paper = Config::default().half_car_relief_pressures_pa();
    assert!(
        (expected[0] / paper[0] - 1.0).abs() > 0.1,
        "the edited design point must move (P12)_0: {expected:?} vs {paper:?}"
    );
    let out = |name: &str| dir.path().join(name);
    let short = ["--damper", "sequential", "--duration", "0.3"];
    let simulate = metrics(&[&["simulate"][..], &short].concat(), &file, &out("sim"));
    assert_same(
        "simulate",
        &pressures(&simulate["relief_pressure_pa"]),
        &expected,
    );
    let run = metrics(
        &[&["run", "--bus", "loopback"][..], &short].concat(),
        &file,
        &out("run"),
    );
    assert_same("run", &pressures(&run["relief_pressure_pa"]), &expected);
    let tune = metrics(
        &[
            "tune",
            "--tf",
            "1",
            "--inputs",
            "half-round",
            "--duration",
            "0.3",
        ],
        &file,
        &out("tune"),
    );
    assert_same(
        "tune",
        &pressures(&tune["settings"][0]["relief_pressure_pa"]),
        &expected,
    );
    let sweep = metrics(
        &[
            "transmissibility",
            "--model",
            "halfcar",
            "--damper",
            "sequential",
            "--from",
            "1",
            "--to",
            "1",
            "--points",
            "1",
        ],
        &file,
        &out("sweep"),
    );
    assert_same(
        "transmissibility",
        &pressures(&sweep["series"][0]["relief_pressure_pa"]),
        &expected,
    );
    assert_same(
        "node set --tf 1",
        &node_set_pressures(&config, 1.0),
        &expected,
    );
}

#[test]
fn transmissibility_honours_a_fixed_relief_pressure_from_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("fixed.toml");
    std::fs::write(&file, "[relief]\nrelief_pressure_pa = 3e5\n").unwrap();
    let sweep = metrics(
        &[
            "transmissibility",
            "--model",
            "1dof",
            "--damper",
            "sequential",
            "--from",
            "1",
            "--to",
            "1",
            "--points",
            "1",
        ],
        &file,
        &dir.path().join("out"),
    );
    let series = &sweep["series"][0];
    assert_same(
        "transmissibility",
        &pressures(&series["relief_pressure_pa"]),
        &[3e5],
    );
    assert_eq!(series["label"], "sequential P12_0=3.0000e5 Pa");
    assert!(series["tuning_factor"].is_null(), "{series}");
}
