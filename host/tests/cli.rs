//! The command line as a user meets it: outputs of the bench tools, and one clear line with a
//! non-zero exit for bad input.

use std::path::Path;
use std::process::{Command, Output};

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn assert_fails_with(args: &[&str], needle: &str) {
    let output = damper_host(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{args:?} should fail");
    assert!(
        stderr.contains(needle),
        "{args:?}: stderr {stderr:?} lacks {needle:?}"
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
}

#[test]
fn tune_writes_its_table_files_and_a_recommendation() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let output = damper_host(&[
        "tune",
        "--tf",
        "0.5,1,1.5",
        "--inputs",
        "half-round,sine-bump",
        "--duration",
        "2",
        "--out",
        out,
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = stdout(&output);
    assert!(text.contains("recommended by wk-rms: tf = "), "{text}");
    for file in ["tune.csv", "metrics.json", "tune.png"] {
        assert!(dir.path().join(file).exists(), "{file} missing");
    }
    let csv = std::fs::read_to_string(dir.path().join("tune.csv")).unwrap();
    assert!(csv
        .lines()
        .any(|l| l.starts_with("sequential,1.5,") && l.contains("W_k RMS")));
}

#[test]
fn dyno_shows_the_force_cap_of_the_sequential_damper() {
    let dir = tempfile::tempdir().unwrap();
    let output = damper_host(&[
        "dyno",
        "--bus",
        "loopback",
        "--freq",
        "1,8",
        "--cycles",
        "1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("metrics.json")).unwrap())
            .unwrap();
    let peak =
        |run: usize, point: usize| json[run]["peaks"][point]["peak_force_n"].as_f64().unwrap();
    assert!(peak(0, 1) > 10_000.0, "constant orifice at 8 Hz");
    assert!(
        peak(1, 1) < 1240.0,
        "sequential at 8 Hz is capped: {}",
        peak(1, 1)
    );
}

#[test]
fn report_embeds_plots_and_metrics_in_one_page() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    assert!(
        damper_host(&["run", "--bus", "loopback", "--duration", "1", "--out", out])
            .status
            .success()
    );
    assert!(damper_host(&["report", out]).status.success());
    let html = std::fs::read_to_string(Path::new(out).join("report.html")).unwrap();
    assert!(html.contains("data:image/png;base64,"));
    assert!(html.contains("peak_heave_m"));
    assert!(
        html.contains("0x180"),
        "traffic summary lists the Force frames"
    );
}

#[test]
fn metrics_say_which_frame_set_a_run_used() {
    for (flags, frame_set) in [(&[][..], "classic"), (&["--fd"][..], "fd")] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let mut args = vec![
            "run",
            "--bus",
            "loopback",
            "--lockstep",
            "--duration",
            "0.1",
        ];
        args.extend(flags);
        args.extend(["--out", out]);
        assert!(damper_host(&args).status.success());
        let metrics = std::fs::read_to_string(dir.path().join("metrics.json")).unwrap();
        let metrics: serde_json::Value = serde_json::from_str(&metrics).unwrap();
        assert_eq!(metrics["runs"][0]["bus"]["frame_set"], frame_set);
    }
}

#[test]
fn bad_input_gets_one_line_and_a_non_zero_exit() {
    assert_fails_with(
        &["simulate", "--tf=-1"],
        "tuning factor must be finite and > 0",
    );
    assert_fails_with(&["simulate", "--duration", "nan"], "must be finite and > 0");
    assert_fails_with(&["simulate", "--duration", "1e9"], "at most 3600 s");
    assert_fails_with(
        &["simulate", "--config", "/nonexistent/car.toml"],
        "config /nonexistent/car.toml",
    );
    assert_fails_with(
        &["run", "--bus", "nosuchcan0", "--duration", "0.1"],
        "cannot open CAN interface nosuchcan0",
    );
    assert_fails_with(
        &["run", "--bus", "loopback", "--rate", "2000"],
        "--rate 2000: the frame set needs",
    );
    assert_fails_with(
        &["timing", "--bitrate", "500000", "--rate", "1000"],
        "need 108.",
    );
    assert_fails_with(
        &["transmissibility", "--from", "10", "--to", "1"],
        "--from (10) must be below --to (1)",
    );
    assert_fails_with(&["tune", "--inputs", "cobbles"], "unknown input 'cobbles'");
}

#[test]
fn bad_config_values_name_file_key_and_reason() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("car.toml");
    std::fs::write(&path, "[half_car]\nsprung_mass_kg = -240\n").unwrap();
    let path = path.to_str().unwrap();
    assert_fails_with(
        &["simulate", "--config", path],
        "half_car.sprung_mass_kg must be finite and > 0, got -240",
    );
    std::fs::write(path, "[half_car\n").unwrap();
    assert_fails_with(&["simulate", "--config", path], "car.toml");
}

#[test]
fn sigterm_ends_a_run_with_its_outputs_written() {
    let dir = tempfile::tempdir().unwrap();
    // An hour at 11.11 m/s drives 40 km: the random road must be that long.
    let config = dir.path().join("long-road.toml");
    std::fs::write(&config, "[road]\nrandom_length_m = 40000\n").unwrap();
    let out = dir.path().join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args([
            "run",
            "--config",
            config.to_str().unwrap(),
            "--bus",
            "loopback",
            "--damper",
            "sequential",
            "--scenario",
            "random",
            "--duration",
            "3600",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    // A signal from this process (no `kill` program needed: a minimal system has none).
    let pid = nix::unistd::Pid::from_raw(i32::try_from(child.id()).unwrap());
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "an interrupted run exits non-zero"
    );
    assert!(stderr.contains("interrupted at t ="), "{stderr}");
    for file in ["random-sequential.csv", "metrics.json", "traffic.log"] {
        let path = out.join(file);
        assert!(
            path.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{file} missing or empty"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert!(json["runs"][0]["bus"]["stopped_early"]
        .as_str()
        .unwrap()
        .contains("interrupted"));
}

#[test]
fn timing_reports_the_exchange_bound_and_run_refuses_a_rate_past_it() {
    let output = damper_host(&[
        "timing",
        "--bitrate",
        "1000000",
        "--rate",
        "1000",
        "--nodes",
        "2",
    ]);
    let text = stdout(&output);
    assert!(output.status.success(), "{text}");
    assert!(text.contains("Force 1         0x181"), "{text}");
    assert!(
        text.contains("node 1 675 us; late after 800 us (0.8 T): on time"),
        "{text}"
    );
    assert!(
        text.contains("worst 675 us: met; highest rate within it 1185 Hz"),
        "{text}"
    );
    assert_fails_with(
        &["timing", "--rate", "1000", "--node-clock-hz", "1e6"],
        "exceeds 0.8 T = 800 us",
    );
    assert_fails_with(
        &[
            "run",
            "--bus",
            "loopback",
            "--rate",
            "1600",
            "--duration",
            "0.1",
        ],
        "--rate 1600: worst-case Motion-to-Force latency 675 us exceeds 0.8 T = 500 us; \
         lower the rate (highest safe: 1185 Hz)",
    );
}

#[test]
fn a_rate_whose_period_is_not_whole_microseconds_is_refused_in_one_line() {
    let refused = damper_host(&[
        "run",
        "--bus",
        "loopback",
        "--rate",
        "3000",
        "--ignore-budget",
        "--duration",
        "0.05",
    ]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{stderr}");
    assert_eq!(
        stderr.trim_end(),
        "error: --rate 3000: the exchange period 333.333 us is not a whole number of \
         microseconds, the unit the nodes step in (damper-node --period-us); take e.g. \
         --rate 2500 Hz (400 us) or --rate 3125 Hz (320 us)"
    );
    // The same in lockstep, from the configuration's period.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("third.toml");
    std::fs::write(
        &config,
        "[numerics]\nexchange_period_s = 0.00033333333333333\n",
    )
    .unwrap();
    assert_fails_with(
        &[
            "run",
            "--bus",
            "loopback",
            "--duration",
            "0.05",
            "--config",
            config.to_str().unwrap(),
        ],
        "the exchange period 333.333 us is not a whole number of microseconds",
    );
    // A period of whole microseconds runs, the nodes stepping at it.
    let out = dir.path().join("out");
    let ran = damper_host(&[
        "run",
        "--bus",
        "loopback",
        "--rate",
        "3125",
        "--ignore-budget",
        // What is checked is the period accepted and recorded, not the timing: late forces
        // are held for the whole run (a loaded machine missed 51 exchanges in a row here).
        "--max-held-steps",
        "1000000",
        "--duration",
        "0.05",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let metrics = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    assert!(
        metrics.contains("\"exchange_period_s\": 0.00032,"),
        "{metrics}"
    );
}

#[test]
fn timing_names_each_bound_with_its_verdict_and_its_highest_rate() {
    let output = damper_host(&["timing", "--rate", "1000", "--nodes", "2"]);
    let text = stdout(&output);
    assert!(output.status.success(), "{text}");
    let line = |start: &str| line_starting(&text, start);
    let load = line("bus-load limit (");
    assert!(
        load.ends_with("load 54.3 %: met; highest rate within it 1847 Hz"),
        "{load}"
    );
    let response = line("response-time limit (");
    assert!(
        response.contains("within 0.8 T = 800 us): worst 675 us: met")
            && response.ends_with("highest rate within it 1185 Hz"),
        "{response}"
    );
    assert!(
        text.contains("highest rate within the bus-load limit 1847 Hz"),
        "{text}"
    );
    // The per-frame table says what its last column checks, and its Force rows point at the
    // exchange bound instead of contradicting the verdict with a bare "NO".
    assert!(text.contains("D [ms]  R<=D"), "{text}");
    assert!(
        text.contains("whether the frame's response time R is within its deadline D"),
        "{text}"
    );
    let force = line("Force 0 ");
    assert!(force.ends_with("no*"), "{force}");
    assert!(!text.contains(" NO"), "{text}");
    assert!(line("* a Force's R double-counts").contains("exchange bound"));
    // Past the response-time limit only that verdict fails, by name.
    let late = damper_host(&["timing", "--rate", "1500", "--nodes", "2"]);
    let text = stdout(&late);
    assert!(!late.status.success());
    assert!(line_starting(&text, "bus-load limit (").contains(": met;"));
    assert!(line_starting(&text, "response-time limit (").contains(": NOT MET;"));
}

/// The line of `text` that starts with `start`.
fn line_starting<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starting {start:?}: {text}"))
}

#[test]
fn timing_fd_prints_the_fd_budget_and_its_highest_safe_rates() {
    let output = damper_host(&["timing", "--fd", "--data-bitrate", "5000000"]);
    let text = stdout(&output);
    assert!(output.status.success(), "{text}");
    for needle in [
        "CAN FD, arbitration 1000000 bit/s, data 5000000 bit/s",
        "Motion 12 bytes: 34 + 153 = 187 bits, 64.6 us",
        "Force 24 bytes: 34 + 278 = 312 bits, 89.6 us",
        "step: 4 frames = 308.4 us of a 1000 us period",
        "node 0 275.4 us, node 1 365 us; late after 800 us (0.8 T): on time",
        "worst 365 us: met; highest rate within it 2191 Hz",
    ] {
        assert!(text.contains(needle), "{needle}: {text}");
    }
    let four = stdout(&damper_host(&["timing", "--fd", "--nodes", "4"]));
    assert!(four.contains("highest rate within it 1188 Hz"), "{four}");
    assert_fails_with(&["timing", "--data-bitrate", "2000000"], "--fd");
    assert_fails_with(
        &[
            "timing",
            "--fd",
            "--bitrate",
            "1000000",
            "--data-bitrate",
            "500000",
        ],
        "data bitrate 500000 bit/s is below the nominal 1000000 bit/s",
    );
}

#[test]
fn timing_xcp_counts_polls_and_daq_and_decides_the_daq_by_its_own_limit() {
    // CAN FD: the default DAQ at 1 kHz fits, the exchange stays on time.
    let fd = damper_host(&["timing", "--xcp", "--fd"]);
    let text = stdout(&fd);
    assert!(fd.status.success(), "{text}");
    for needle in [
        "DAQ of 2 words per node on \"exchange\": 1 packet(s) of up to 9 bytes",
        "bus load 44.1 % incl. heartbeats and XCP (without DAQ 31.2 %",
        "DAQ 12.9 %)",
        "DAQ 0.0         0x280",
        "node 0 388.4 us, node 1 478 us; late after 800 us (0.8 T): on time",
        "DAQ ends node 0 769 us, node 1 833.6 us against T = 1000 us",
        ": met; highest rate the DAQ fits 1199 Hz",
    ] {
        assert!(text.contains(needle), "{needle}: {text}");
    }
    // Classic CAN: the load fits and the exchange is on time, but the second node's DAQ
    // packets may end after the next exchange starts: the XCP limit fails, by name.
    let classic = damper_host(&["timing", "--xcp"]);
    let text = stdout(&classic);
    assert!(!classic.status.success(), "{text}");
    assert!(
        text.contains("bus load 96.8 % incl. heartbeats and XCP (without DAQ 54.8 %"),
        "{text}"
    );
    assert!(line_starting(&text, "bus-load limit (").contains(": met;"));
    assert!(line_starting(&text, "response-time limit (").contains("worst 675 us: met;"));
    let xcp = line_starting(&text, "XCP limit (");
    assert!(
        xcp.contains("DAQ ends node 0 1425 us, node 1 1635 us against T = 1000 us")
            && xcp.contains(": NOT MET; highest rate the DAQ fits 611 Hz"),
        "{xcp}"
    );
    assert!(String::from_utf8_lossy(&classic.stderr).contains("DAQ ends node 0 1425 us"));
    // Without polls the classic DAQ fits up to 913 Hz; without DAQ only the polls are added.
    let daq_only = damper_host(&["timing", "--xcp", "--xcp-poll-hz", "0", "--rate", "900"]);
    assert!(daq_only.status.success(), "{}", stdout(&daq_only));
    assert!(stdout(&daq_only).contains("highest rate the DAQ fits 913 Hz"));
    let polls_only = stdout(&damper_host(&["timing", "--xcp", "--daq-words", "0"]));
    assert!(polls_only.contains("bus load 54.8 %"), "{polls_only}");
    // An over-large DAQ list (40 words a node: three 64-byte FD packets) fails the limit.
    let big = damper_host(&["timing", "--xcp", "--fd", "--daq-words", "40"]);
    let text = stdout(&big);
    assert!(!big.status.success(), "{text}");
    assert!(text.contains("3 packet(s) of up to 61 bytes"), "{text}");
    assert!(
        line_starting(&text, "XCP limit (").contains(": NOT MET;"),
        "{text}"
    );
    assert_fails_with(&["timing", "--daq-words", "2"], "--xcp");
    assert_fails_with(
        &["timing", "--xcp", "--xcp-poll-hz", "2e6"],
        "must be from 0",
    );
}

#[test]
fn run_refuses_a_real_time_option_it_cannot_apply_in_one_line() {
    assert_fails_with(
        &[
            "run",
            "--bus",
            "loopback",
            "--rate",
            "1000",
            "--duration",
            "0.1",
            "--cpu",
            "4096",
        ],
        "--cpu 4096: ",
    );
}

#[test]
fn run_in_real_time_records_its_latency_histograms_and_settings() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt");
    let output = damper_host(&[
        "run",
        "--bus",
        "loopback",
        "--rate",
        "1000",
        "--duration",
        "0.3",
        "--damper",
        "sequential",
        "--max-held-steps",
        "1000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stdout(&output));
    let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    let metrics: serde_json::Value = serde_json::from_str(&text).unwrap();
    let bus = &metrics["runs"][0]["bus"];
    let latency = &bus["latency_histogram"];
    // Every used Force frame is in the histogram, whose bins add up to its count.
    let binned: u64 = latency["bins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b[1].as_u64().unwrap())
        .sum();
    assert_eq!(latency["count"], bus["forces_used"]);
    assert_eq!(
        binned + latency["overflow"].as_u64().unwrap(),
        latency["count"].as_u64().unwrap()
    );
    assert_eq!(latency["bin_us"], 1);
    assert_eq!(bus["wakeup_lateness_histogram"]["count"], 300);
    assert_eq!(bus["late_threshold_us"], 800);
    assert_eq!(
        bus["realtime"]["sched_fifo_priority"],
        serde_json::Value::Null
    );
    assert!(out.join("latency-half-round-sequential.png").exists());
}

#[test]
fn a_tf_flag_beats_the_relief_pressure_of_the_config_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("car.toml");
    std::fs::write(&config, "[relief]\nrelief_pressure_pa = 4.0e5\n").unwrap();
    let config = config.to_str().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["simulate", "--damper", "sequential", "--duration", "0.3"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let output = damper_host(&args);
        assert!(output.status.success(), "{}", stdout(&output));
        std::fs::read_to_string(out.join("half-round-sequential.csv")).unwrap()
    };
    let file_and_flag = run("both", &["--config", config, "--tf", "2"]);
    let flag_only = run("flag", &["--tf", "2"]);
    let file_only = run("file", &["--config", config]);
    assert_eq!(
        file_and_flag, flag_only,
        "--tf decides, the file's pressure is cleared"
    );
    assert_ne!(
        file_only, flag_only,
        "without --tf the file's pressure decides"
    );
}

/// `solver-bench` sweeps tolerances looser than a run accepts (the next test measures 1e-3,
/// which a run refuses), and refuses one past its own range in one line.
#[test]
fn solver_bench_refuses_a_tolerance_past_its_own_range() {
    assert_fails_with(&["solver-bench", "--rtol", "0.1"], "must be 1e-12 to 1e-2");
}

/// `solver-bench` writes every peak metrics.json reports for each case (7: heave, pitch, C.G.
/// acceleration, each strut's |F_D| and |dZ|), by the keys `bench/fair.py` compares.
#[test]
fn solver_bench_writes_every_peak_of_each_case() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let output = damper_host(&[
        "solver-bench",
        "--rtol",
        "1e-3",
        "--repeat",
        "1",
        "--out-dir",
        out,
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for file in ["ours_tsit5_1e-3.json", "ours_sampled-rk4.json"] {
        let text = std::fs::read_to_string(dir.path().join(file)).unwrap();
        let figures: serde_json::Value = serde_json::from_str(&text).unwrap();
        let runs = figures["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 6, "{file}");
        for run in runs {
            for key in [
                "peak_heave_m",
                "peak_pitch_rad",
                "peak_heave_accel_m_s2",
                "struts.front.peak_damper_force_n",
                "struts.front.peak_relative_velocity_m_s",
                "struts.rear.peak_damper_force_n",
                "struts.rear.peak_relative_velocity_m_s",
            ] {
                let peak = run[key].as_f64();
                assert!(peak.is_some_and(|p| p > 0.0), "{file}: {key} in {run}");
            }
        }
    }
}

/// metrics.json and the summary line name the coupling with its own settings (a continuous
/// run's tolerance, never sub-steps) and, in a field of its own, where the dampers ran.
#[test]
fn metrics_and_summary_name_the_coupling_and_where_the_dampers_ran() {
    let cases: [(&[&str], &str, &str); 3] = [
        (
            &["simulate", "--coupling", "continuous"],
            "continuous",
            "in-process",
        ),
        (
            &["simulate", "--coupling", "sampled"],
            "sampled",
            "in-process",
        ),
        (
            &["run", "--bus", "loopback", "--lockstep"],
            "sampled",
            "loopback",
        ),
    ];
    for (command, coupling, link) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let mut args = command.to_vec();
        args.extend([
            "--scenario",
            "half-round",
            "--duration",
            "0.5",
            "--out",
            out,
        ]);
        let output = damper_host(&args);
        assert!(output.status.success(), "{args:?}");
        let summary = stdout(&output);
        let summary = summary.lines().find(|l| l.starts_with("half-car,"));
        let summary = summary.unwrap_or_default();
        assert!(
            summary.contains(&format!("{coupling} coupling")),
            "{summary}"
        );
        assert!(summary.contains(&format!("dampers {link}")), "{summary}");
        let metrics = std::fs::read_to_string(dir.path().join("metrics.json")).unwrap();
        let metrics: serde_json::Value = serde_json::from_str(&metrics).unwrap();
        let record = &metrics["coupling"];
        assert_eq!(record["kind"], coupling, "{metrics}");
        assert!(
            metrics["damper_link"].as_str().unwrap().starts_with(link),
            "{metrics}"
        );
        for top_level in ["exchange_period_s", "substeps_per_exchange"] {
            assert!(metrics.get(top_level).is_none(), "{top_level} in {metrics}");
        }
        if coupling == "continuous" {
            assert_eq!(record["relative_tolerance"], 1e-5, "{record}");
            assert!(record.get("substeps_per_exchange").is_none(), "{record}");
            assert!(!summary.contains("sub-steps"), "{summary}");
        } else {
            assert_eq!(record["exchange_period_s"], 0.001, "{record}");
            assert_eq!(record["substeps_per_exchange"], 10, "{record}");
            assert!(record.get("relative_tolerance").is_none(), "{record}");
        }
    }
}
