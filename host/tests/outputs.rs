//! Output directories hold one run each and say how it ended: the real binary writes into
//! temporary directories, reuses them, is stopped by a signal, bottoms out and runs out of
//! file size; `report` is pointed at empty, unfinished, failed, unreadable and cut-short runs.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn path(dir: &Path) -> &str {
    dir.to_str().expect("utf-8 temp dir")
}

fn manifest(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest.json written");
    serde_json::from_str(&text).expect("manifest.json parses")
}

/// The names of the files in `dir`, but the manifest.
fn files_present(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .expect("directory readable")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name != "manifest.json")
        .collect()
}

/// Checks that the manifest lists exactly the files in `dir`, each with its size.
fn assert_manifest_lists_the_files(dir: &Path) {
    let manifest = manifest(dir);
    let listed: BTreeSet<String> = manifest["files"]
        .as_array()
        .expect("files")
        .iter()
        .map(|f| {
            let name = f["name"].as_str().expect("name").to_string();
            let size = std::fs::metadata(dir.join(&name))
                .expect("listed file exists")
                .len();
            assert_eq!(f["bytes"].as_u64(), Some(size), "size of {name}");
            name
        })
        .collect();
    assert_eq!(listed, files_present(dir), "{manifest}");
}

/// A short, complete `simulate` run into `dir`.
fn simulate(dir: &Path, scenario: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "simulate",
        "--scenario",
        scenario,
        "--duration",
        "0.3",
        "--out",
        path(dir),
    ];
    args.extend_from_slice(extra);
    damper_host(&args)
}

fn assert_succeeds(output: &Output) {
    assert!(
        output.status.success(),
        "stdout {}\nstderr {}",
        text(&output.stdout),
        text(&output.stderr)
    );
}

/// Runs `report dir`: expected to fail with every one of `needles` on stderr and to write no page.
fn assert_report_refuses(dir: &Path, needles: &[&str]) {
    let output = damper_host(&["report", path(dir)]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "report {dir:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "stderr {stderr:?} lacks {needle:?}"
        );
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!dir.join("report.html").exists(), "no page for {dir:?}");
}

#[test]
fn a_used_directory_is_refused_and_force_replaces_the_previous_run_without_a_stale_file() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    assert_succeeds(&simulate(&dir, "half-round", &[]));
    assert_succeeds(&damper_host(&["report", path(&dir)]));
    let before = files_present(&dir);

    let again = simulate(&dir, "ramp", &[]);
    let stderr = text(&again.stderr);
    assert_eq!(again.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("holds a previous simulate run") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(files_present(&dir), before, "a refused run changes nothing");

    assert_succeeds(&simulate(&dir, "ramp", &["--force"]));
    let after = files_present(&dir);
    assert!(
        after.iter().all(|name| !name.contains("half-round")),
        "stale files survived: {after:?}"
    );
    assert!(!after.contains("report.html"), "the old report survived");
    assert!(after.contains("ramp-constant.csv") && after.contains("ramp.png"));
    assert_manifest_lists_the_files(&dir);
    assert_eq!(manifest(&dir)["complete"], true);
}

#[test]
fn a_directory_holding_files_no_manifest_lists_is_never_replaced() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    for extra in [&[][..], &["--force"][..]] {
        let output = simulate(&dir, "half-round", extra);
        assert_eq!(output.status.code(), Some(1), "{extra:?}");
        assert!(text(&output.stderr).contains("no readable manifest.json"));
    }
    let other = work.path().join("other");
    assert_succeeds(&simulate(&other, "half-round", &[]));
    std::fs::copy(other.join("manifest.json"), dir.join("manifest.json")).unwrap();
    let output = simulate(&dir, "half-round", &["--force"]);
    assert!(
        text(&output.stderr).contains("'notes.txt' is not a file the previous run's"),
        "{}",
        text(&output.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine"
    );
}

#[test]
fn every_command_lists_exactly_its_files_and_marks_the_run_complete() {
    let work = tempfile::tempdir().unwrap();
    let runs: [(&str, &[&str]); 5] = [
        ("simulate", &["--duration", "0.3"]),
        ("run", &["--bus", "loopback", "--duration", "0.3"]),
        ("dyno", &["--freq", "2", "--cycles", "1"]),
        (
            "transmissibility",
            &["--from", "1", "--to", "2", "--points", "2"],
        ),
        (
            "tune",
            &["--tf", "1", "--inputs", "half-round", "--duration", "0.3"],
        ),
    ];
    for (command, options) in runs {
        let dir = work.path().join(command);
        let mut args = vec![command, "--out", path(&dir)];
        args.extend_from_slice(options);
        assert_succeeds(&damper_host(&args));
        let manifest = manifest(&dir);
        assert_eq!(manifest["command"], command);
        assert_eq!(manifest["complete"], true, "{manifest}");
        assert!(manifest["stopped_early"].is_null() && manifest["error"].is_null());
        assert_eq!(manifest["arguments"][0], command);
        assert!(manifest["started_unix_s"].as_u64().unwrap() > 1_700_000_000);
        assert!(files_present(&dir).contains("metrics.json"), "{command}");
        assert_manifest_lists_the_files(&dir);
        assert_succeeds(&damper_host(&["report", path(&dir)]));
    }
}

#[test]
fn a_run_stopped_by_sigterm_says_so_in_its_manifest_and_its_report() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .args(["simulate", "--duration", "3600", "--out", path(&dir)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Working once its first CSV has rows on disk (the manifest already lists it).
    let csv = dir.join("half-round-constant.csv");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&csv).map_or(0, |m| m.len()) < 100_000 {
        assert!(Instant::now() < deadline, "the run never got going");
        assert!(child.try_wait().unwrap().is_none(), "ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = Pid::from_raw(i32::try_from(child.id()).unwrap());
    kill(pid, Signal::SIGTERM).unwrap();
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(143), "{}", text(&output.stderr));

    let manifest = manifest(&dir);
    assert_eq!(manifest["complete"], false);
    assert!(manifest["error"].is_null(), "{manifest}");
    assert!(
        manifest["stopped_early"]
            .as_str()
            .unwrap()
            .contains("SIGTERM"),
        "{manifest}"
    );
    assert_manifest_lists_the_files(&dir);

    let report = damper_host(&["report", path(&dir)]);
    let stderr = text(&report.stderr);
    assert_succeeds(&report);
    assert!(
        stderr.contains("warning:") && stderr.contains("stopped early: interrupted by SIGTERM"),
        "{stderr}"
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("stopped early: interrupted by SIGTERM"));
}

#[test]
fn a_run_that_bottoms_out_leaves_a_manifest_saying_why_and_report_refuses_it() {
    let work = tempfile::tempdir().unwrap();
    let config = work.path().join("tiny-gas.toml");
    std::fs::write(&config, "[damper]\ngas_volume_m3 = 1e-6\n").unwrap();
    let dir = work.path().join("out");
    let output = simulate(&dir, "half-round", &["--config", path(&config)]);
    assert_eq!(output.status.code(), Some(1));
    let manifest = manifest(&dir);
    assert_eq!(manifest["complete"], false);
    let error = manifest["error"].as_str().unwrap();
    assert!(error.contains("bottomed out at t ="), "{error}");
    assert_manifest_lists_the_files(&dir);
    assert_report_refuses(&dir, &["the simulate run failed: front strut bottomed out"]);
}

#[test]
fn a_write_error_names_the_file_in_the_message_and_the_manifest() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    // A file size limit of 40 blocks of 512 bytes stands in for a full disk: writes past it
    // fail with EFBIG (SIGXFSZ ignored, as a full disk sends no signal).
    let script = format!(
        "trap '' XFSZ; ulimit -f 40; exec '{}' simulate --duration 5 --out '{}'",
        env!("CARGO_BIN_EXE_damper-host"),
        path(&dir)
    );
    let output = Command::new("sh").args(["-c", &script]).output().unwrap();
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    let csv = dir.join("half-round-constant.csv");
    let expected = format!("cannot write {}: File too large", csv.display());
    assert!(stderr.contains(&expected), "{stderr}");
    let manifest = manifest(&dir);
    assert!(manifest["error"].as_str().unwrap().contains(&expected));
    assert_eq!(manifest["complete"], false);
    assert_report_refuses(&dir, &["failed: cannot write"]);
}

#[test]
fn a_run_that_fails_before_writing_anything_leaves_nothing() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    let output = damper_host(&[
        "run",
        "--bus",
        "nosuchcan0",
        "--duration",
        "0.1",
        "--out",
        path(&dir),
    ]);
    assert!(text(&output.stderr).contains("cannot open CAN interface nosuchcan0"));
    assert!(!dir.exists(), "nothing to mix with the next run");
}

#[test]
fn report_refuses_empty_unfinished_unreadable_and_cut_short_directories() {
    let work = tempfile::tempdir().unwrap();
    let run = work.path().join("run");
    assert_succeeds(&simulate(&run, "half-round", &[]));
    let copy = |name: &str| {
        let dir = work.path().join(name);
        std::fs::create_dir(&dir).unwrap();
        for file in std::fs::read_dir(&run).unwrap() {
            let file = file.unwrap();
            std::fs::copy(file.path(), dir.join(file.file_name())).unwrap();
        }
        dir
    };

    let empty = work.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_report_refuses(&empty, &["empty: no run wrote into it"]);

    let unmarked = copy("unmarked");
    std::fs::remove_file(unmarked.join("manifest.json")).unwrap();
    assert_report_refuses(&unmarked, &["no readable manifest.json"]);

    let unfinished = copy("unfinished");
    let text = std::fs::read_to_string(unfinished.join("manifest.json")).unwrap();
    std::fs::write(
        unfinished.join("manifest.json"),
        text.replace("\"complete\": true", "\"complete\": false"),
    )
    .unwrap();
    assert_report_refuses(&unfinished, &["did not finish (no completion marker"]);

    let not_utf8 = copy("not-utf8");
    std::fs::write(not_utf8.join("metrics.json"), b"{\"runs\": \"\xff\xfe\"}").unwrap();
    assert_report_refuses(&not_utf8, &["metrics.json: cannot read: not UTF-8"]);

    let invalid = copy("invalid-json");
    std::fs::write(invalid.join("metrics.json"), "{\"runs\": [").unwrap();
    assert_report_refuses(&invalid, &["metrics.json: not valid JSON"]);

    let cut = copy("cut");
    let csv = cut.join("half-round-sequential.csv");
    let rows = std::fs::read(&csv).unwrap();
    std::fs::write(&csv, &rows[..rows.len() / 2]).unwrap();
    assert_report_refuses(
        &cut,
        &[
            "half-round-sequential.csv is",
            "changed or cut short since the run",
            "fields, the header 12: cut short or corrupt",
        ],
    );

    assert_succeeds(&damper_host(&["report", path(&run)]));
}

#[test]
fn a_run_too_short_to_reach_the_road_input_has_no_settling_time() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("out");
    let output = damper_host(&["simulate", "--duration", "0.01", "--out", path(&dir)]);
    assert_succeeds(&output);
    let stdout = text(&output.stdout);
    let settling: Vec<&str> = stdout
        .lines()
        .filter(|l| l.contains("settling (2 %)"))
        .collect();
    assert_eq!(settling.len(), 2, "{stdout}");
    for line in settling {
        assert!(
            line.contains("not reached") && !line.contains("0.0000"),
            "{line}"
        );
    }
    assert!(stdout.contains("before the road input reached the front wheel at t = 0.0227 s"));
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    for run in metrics["runs"].as_array().unwrap() {
        assert!(run["metrics"]["heave_settling_time_s"].is_null());
        assert!(run["metrics"]["pitch_settling_time_s"].is_null());
        assert!(run["input_not_reached"]
            .as_str()
            .unwrap()
            .contains("ended at t = 0.0090 s"));
    }
    assert_succeeds(&damper_host(&["report", path(&dir)]));
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("not reached") && !html.contains("not settled"));

    let tune = damper_host(&[
        "tune",
        "--tf",
        "1",
        "--inputs",
        "half-round",
        "--duration",
        "0.01",
        "--out",
        path(&work.path().join("tune")),
    ]);
    assert_eq!(tune.status.code(), Some(1));
    assert!(text(&tune.stderr).contains("reaches the front wheel only at t = 0.0227 s"));
    assert!(!work.path().join("tune").exists());
}
