//! Hostile file names, files and streams against the real binary: generated job scripts run
//! nothing they were not written to run, outputs are never written through a symbolic link,
//! the report's page has no live markup from a file name and embeds only the directory's own
//! files, every input is a regular file within a cap (a FIFO never hangs), and every write
//! error, stdout's included, ends in exit 1 with one line.
//!
//! `DAMPER_HOST_BIN` runs the tests against another build of the binary (how the tests were
//! shown to fail on the code before their fixes).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// How long a refusal may take (it comes before any work, and nothing may block it).
const PROMPT: Duration = Duration::from_secs(10);

/// One run of 0.5 s: the smallest campaign.
const CAMPAIGN: &str = r#"
tuning_factors = [1.0]
road_classes = ["C"]
seeds = [1]
durations_s = [0.5]
"#;

fn binary() -> PathBuf {
    std::env::var_os("DAMPER_HOST_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_damper-host")))
}

/// Runs `command` to its end, killed (and the test failed) if it takes longer than `limit`.
fn finished(mut command: Command, limit: Duration) -> Output {
    let mut child = command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = stdout.read_to_end(&mut bytes);
        bytes
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("{command:?} still running after {limit:?} (blocked?)");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = Vec::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_end(&mut stderr)
        .unwrap();
    Output {
        status,
        stdout: reader.join().unwrap(),
        stderr,
    }
}

fn damper_host(args: &[&str]) -> Output {
    let mut command = Command::new(binary());
    command.args(args);
    finished(command, PROMPT)
}

/// Checks `output` is exit 1 (never a panic's 101 or a signal) with one line on stderr that
/// holds `expected`.
fn one_line_error(what: &str, output: &Output, expected: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(1),
        "{what}: {:?}, {stderr}",
        output.status
    );
    assert_eq!(
        stderr.lines().count(),
        1,
        "{what}: not one line: {stderr:?}"
    );
    assert!(
        stderr.contains(expected),
        "{what}: {expected:?} not in {stderr:?}"
    );
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A name holding everything a shell could act on.
const HOSTILE: &str = "a $(touch PWNED) `touch PWNED` \"q\" 'r' ;touch PWNED\nx";

/// A stub `sbatch` that records its arguments and the job script it is given on stdin, and
/// answers with a job id.
const STUB_SBATCH: &str = r#"#!/bin/bash
n=$(( $(cat "$STUB_DIR/count" 2>/dev/null || echo 0) + 1 ))
echo "$n" > "$STUB_DIR/count"
printf '%s\n' "$@" > "$STUB_DIR/args-$n"
cat > "$STUB_DIR/job-$n"
echo "100$n"
"#;

#[test]
fn generated_job_scripts_run_no_command_from_a_name_and_keep_every_path_intact() {
    let work = tempfile::tempdir().unwrap();
    let stub = work.path().join("stub");
    std::fs::create_dir(&stub).unwrap();
    let sbatch = stub.join("sbatch");
    std::fs::write(&sbatch, STUB_SBATCH).unwrap();
    std::fs::set_permissions(&sbatch, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let campaign = format!("c {HOSTILE}.toml");
    let config = format!("car {HOSTILE}.toml");
    let out = format!("o {HOSTILE}");
    std::fs::write(work.path().join(&campaign), CAMPAIGN).unwrap();
    std::fs::write(work.path().join(&config), "").unwrap();
    let mut emit = Command::new(binary());
    emit.current_dir(work.path()).args([
        "tune",
        "--campaign",
        &campaign,
        "--config",
        &config,
        "--emit-slurm",
        "2",
        "--out",
        &out,
    ]);
    let emitted = finished(emit, PROMPT);
    assert!(
        emitted.status.success(),
        "{}",
        String::from_utf8_lossy(&emitted.stderr)
    );
    let script = work.path().join("submit.sh");
    std::fs::write(&script, &emitted.stdout).unwrap();

    let path = format!("{}:{}", stub.display(), std::env::var("PATH").unwrap());
    let bash = |script: &Path, env: &[(&str, &str)]| {
        let mut command = Command::new("bash");
        command
            .arg(script)
            .current_dir(work.path())
            .env("PATH", &path)
            .env("STUB_DIR", &stub)
            .env("DAMPER_HOST", binary())
            .envs(env.iter().copied());
        let output = finished(command, Duration::from_secs(120));
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "{script:?}: {stderr}");
    };
    let no_command_ran = |stage: &str| {
        let entries: Vec<String> = std::fs::read_dir(work.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(
            !entries.contains(&"PWNED".to_string()),
            "{stage} ran a command: {entries:?}"
        );
        entries
    };
    bash(&script, &[]);
    no_command_ran("the submission");
    let args = |n: usize| std::fs::read_to_string(stub.join(format!("args-{n}"))).unwrap();
    assert!(args(1).lines().any(|a| a == "--array=0-1"), "{}", args(1));
    assert!(
        args(2).lines().any(|a| a == "--dependency=afterok:1001"),
        "{}",
        args(2)
    );
    for task in ["0", "1"] {
        let env = [
            ("SLURM_ARRAY_TASK_ID", task),
            ("SLURM_ARRAY_JOB_ID", "1001"),
        ];
        bash(&stub.join("job-1"), &env);
    }
    bash(&stub.join("job-2"), &[("SLURM_JOB_ID", "1002")]);
    let entries = no_command_ran("a job");

    let base = work.path().join(&out);
    for shard in ["shard-0", "shard-1"] {
        assert!(
            base.join(shard).join("runs.jsonl").is_file(),
            "{shard} not at {base:?}"
        );
    }
    assert!(
        base.join("merged/metrics.json").is_file(),
        "no merge at {base:?}"
    );
    assert!(
        base.join("slurm-1001_0.log").is_file(),
        "no shard log at {base:?}"
    );
    assert_eq!(
        entries.len(),
        5,
        "only campaign, config, script, stub and out: {entries:?}"
    );
}

#[test]
fn the_merge_job_names_one_directory_whatever_the_number_of_shards() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = dir.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let out = "o".repeat(200);
    let emitted = damper_host(&[
        "tune",
        "--campaign",
        s(&campaign),
        "--emit-slurm",
        "100000",
        "--out",
        &out,
    ]);
    assert!(
        emitted.status.success(),
        "{}",
        String::from_utf8_lossy(&emitted.stderr)
    );
    let script = String::from_utf8(emitted.stdout).unwrap();
    assert!(script.len() < 4000, "{} bytes of script", script.len());
    assert!(
        script.contains(&format!("--merge '{out}' --out '{out}'/merged")),
        "{script}"
    );
}

/// A symbolic link `name` in `dir` to a file outside it holding "keep".
fn link_out_of(dir: &Path, name: &str) -> PathBuf {
    let victim = dir.parent().unwrap().join(format!("victim-{name}"));
    std::fs::write(&victim, "keep").unwrap();
    std::os::unix::fs::symlink(&victim, dir.join(name)).unwrap();
    victim
}

#[test]
fn outputs_are_never_written_through_a_symbolic_link() {
    let top = tempfile::tempdir().unwrap();
    let campaign = top.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();

    let shard = top.path().join("shard");
    std::fs::create_dir(&shard).unwrap();
    let victim = link_out_of(&shard, "runs.jsonl");
    let output = damper_host(&[
        "tune",
        "--campaign",
        s(&campaign),
        "--shard",
        "0/1",
        "--out",
        s(&shard),
    ]);
    one_line_error("shard runs.jsonl link", &output, "a symbolic link");
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");

    let bench = top.path().join("bench");
    std::fs::create_dir(&bench).unwrap();
    let victim = link_out_of(&bench, "ours_sampled-rk4.json");
    let output = damper_host(&[
        "solver-bench",
        "--rtol",
        "1e-3",
        "--repeat",
        "1",
        "--out-dir",
        s(&bench),
    ]);
    one_line_error(
        "solver-bench link",
        &output,
        "a symbolic link: not written through",
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");

    let real = top.path().join("real");
    std::fs::create_dir(&real).unwrap();
    let linked = top.path().join("linked");
    std::os::unix::fs::symlink(&real, &linked).unwrap();
    let output = damper_host(&["simulate", "--duration", "0.1", "--out", s(&linked)]);
    one_line_error(
        "--out link",
        &output,
        "a symbolic link: not written through",
    );
    assert_eq!(std::fs::read_dir(&real).unwrap().count(), 0);

    let run = top.path().join("run");
    let made = damper_host(&["simulate", "--duration", "0.1", "--out", s(&run)]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let victim = link_out_of(&run, "report.html");
    let output = damper_host(&["report", s(&run)]);
    one_line_error(
        "report.html link",
        &output,
        "a symbolic link: not written through",
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
}

#[test]
fn a_shard_does_not_replace_a_file_it_did_not_write_without_force() {
    let top = tempfile::tempdir().unwrap();
    let campaign = top.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let shard = top.path().join("shard");
    std::fs::create_dir(&shard).unwrap();
    std::fs::write(shard.join("runs.jsonl"), "notes without a line break").unwrap();
    let args = [
        "tune",
        "--campaign",
        s(&campaign),
        "--shard",
        "0/1",
        "--out",
        s(&shard),
    ];
    let output = damper_host(&args);
    one_line_error("foreign runs.jsonl", &output, "no shard header");
    let kept = std::fs::read_to_string(shard.join("runs.jsonl")).unwrap();
    assert_eq!(kept, "notes without a line break");
    let forced = damper_host(&[&args[..], &["--force"]].concat());
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
}

#[test]
fn the_report_escapes_names_and_embeds_only_the_directorys_own_files() {
    let top = tempfile::tempdir().unwrap();
    let run = top.path().join("run");
    let made = damper_host(&["simulate", "--duration", "0.1", "--out", s(&run)]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let png = std::fs::read(run.join("half-round.png")).unwrap();
    let hostile = "plot\" onload=\"alert(1)\" x=\".png";
    std::fs::write(run.join(hostile), &png).unwrap();
    let secret = top.path().join("secret.png");
    std::fs::write(&secret, b"SECRET-BYTES-OUTSIDE").unwrap();
    std::os::unix::fs::symlink(&secret, run.join("leak.png")).unwrap();
    // Listed in the manifest, as a run would list them.
    let manifest_path = run.join("manifest.json");
    let mut manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest_path).unwrap()).unwrap();
    manifest["files"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"name": hostile, "bytes": png.len()}));
    std::fs::write(&manifest_path, manifest.to_string()).unwrap();

    let output = damper_host(&["report", s(&run)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains("leak.png is a symbolic link, not a regular file"),
        "{stderr}"
    );
    let page = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(!page.contains("onload=\""), "a live attribute in the page");
    assert!(page.contains("plot&quot; onload=&quot;alert(1)&quot; x=&quot;.png"));
    let leaked = base64_of(b"SECRET-BYTES-OUTSIDE");
    assert!(!page.contains(&leaked[..16]), "the linked file is embedded");
    assert!(!page.contains("leak.png\""), "the link is shown as a plot");
}

/// Standard base64 of `bytes` (the page's encoding), for looking for a file in it.
fn base64_of(bytes: &[u8]) -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut text = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for i in 0..=chunk.len() {
            text.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
        }
    }
    text
}

fn mkfifo(path: &Path) {
    let status = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(status.success());
}

#[test]
fn every_input_is_a_regular_file_within_its_cap_and_a_fifo_never_hangs() {
    let top = tempfile::tempdir().unwrap();
    let fifo = top.path().join("fifo");
    mkfifo(&fifo);
    let big = top.path().join("big.toml");
    std::fs::write(&big, "#".repeat(17 << 20)).unwrap();
    let dir = s(top.path());
    for (what, path, expected) in [
        ("FIFO", s(&fifo), "a FIFO, not a campaign file: not read"),
        (
            "device",
            "/dev/zero",
            "a device, not a campaign file: not read",
        ),
        (
            "directory",
            dir,
            "a directory, not a campaign file: not read",
        ),
        (
            "oversize",
            s(&big),
            "larger than 16777216 bytes, the cap for a campaign file",
        ),
    ] {
        let output = damper_host(&["tune", "--campaign", path, "--out", dir]);
        one_line_error(&format!("campaign {what}"), &output, expected);
    }
    for (what, path, expected) in [
        ("FIFO", s(&fifo), "a FIFO, not a parameter file: not read"),
        (
            "oversize",
            s(&big),
            "larger than 1048576 bytes, the cap for a parameter file",
        ),
    ] {
        one_line_error(
            &format!("config {what}"),
            &damper_host(&["params", "--config", path]),
            expected,
        );
    }

    let campaign = top.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let shard = top.path().join("shard");
    std::fs::create_dir(&shard).unwrap();
    mkfifo(&shard.join("runs.jsonl"));
    let merged = top.path().join("merged");
    let output = damper_host(&[
        "tune",
        "--campaign",
        s(&campaign),
        "--merge",
        s(&shard),
        "--out",
        s(&merged),
    ]);
    one_line_error(
        "runs.jsonl FIFO",
        &output,
        "a FIFO, not a shard's result file",
    );

    let run = top.path().join("run");
    let made = damper_host(&["simulate", "--duration", "0.1", "--out", s(&run)]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    std::fs::remove_file(run.join("metrics.json")).unwrap();
    mkfifo(&run.join("metrics.json"));
    let output = damper_host(&["report", s(&run)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("metrics.json is listed in manifest.json but is a FIFO"),
        "{stderr}"
    );
    let run = top.path().join("run2");
    let made = damper_host(&["simulate", "--duration", "0.1", "--out", s(&run)]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    mkfifo(&run.join("traffic.log"));
    let output = damper_host(&["report", s(&run)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains("traffic.log is a FIFO, not a regular file: left out"),
        "{stderr}"
    );
    let page = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(!page.contains("Bus traffic"), "the FIFO was read");
}

/// Runs `damper-host args` with stdout closed (`>&-`).
fn with_stdout_closed(args: &[&str]) -> Output {
    let mut command = Command::new("bash");
    command
        .args(["-c", "exec \"$0\" \"$@\" >&-"])
        .arg(binary())
        .args(args);
    finished(command, PROMPT)
}

/// Runs `damper-host args` with stdout a pipe whose reader is gone.
fn into_a_closed_pipe(args: &[&str], limit: Duration) -> Output {
    // The write end of a pipe whose only reader, `true`, has exited.
    let mut reader = Command::new("true").stdin(Stdio::piped()).spawn().unwrap();
    let writer = reader.stdin.take().unwrap();
    reader.wait().unwrap();
    let mut child = Command::new(binary())
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("{args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = Vec::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_end(&mut stderr)
        .unwrap();
    Output {
        status,
        stdout: Vec::new(),
        stderr,
    }
}

#[test]
fn a_closed_or_full_stdout_is_an_error_not_a_silent_success() {
    let top = tempfile::tempdir().unwrap();
    let campaign = top.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let emit = [
        "tune",
        "--campaign",
        s(&campaign),
        "--emit-slurm",
        "2",
        "--out",
        "o",
    ];
    let closed: [&[&str]; 3] = [&["params"], &["timing"], &emit];
    for args in closed {
        one_line_error(
            &format!("{args:?} >&-"),
            &with_stdout_closed(args),
            "stdout is closed",
        );
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let mut command = Command::new(binary());
        command.args(args).stdout(full).stderr(Stdio::piped());
        let output = command.output().unwrap();
        one_line_error(
            &format!("{args:?} >/dev/full"),
            &output,
            "stdout: No space left",
        );
    }
    let out = |name: &str| top.path().join(name).display().to_string();
    let (sim, tune, dyno, run) = (out("sim"), out("tune"), out("dyno"), out("run"));
    let piped: [&[&str]; 4] = [
        &["simulate", "--duration", "0.2", "--out", &sim],
        &["tune", "--campaign", s(&campaign), "--out", &tune],
        &["dyno", "--freq", "1", "--cycles", "1", "--out", &dyno],
        &[
            "run",
            "--bus",
            "loopback",
            "--lockstep",
            "--duration",
            "0.2",
            "--out",
            &run,
        ],
    ];
    for args in piped {
        let output = into_a_closed_pipe(args, Duration::from_secs(60));
        one_line_error(
            &format!("{args:?} | (closed)"),
            &output,
            "stdout: Broken pipe",
        );
    }
    let manifest = std::fs::read_to_string(top.path().join("sim/manifest.json")).unwrap();
    assert!(manifest.contains("stdout: Broken pipe"), "{manifest}");
}

#[test]
fn a_file_over_ulimit_f_is_a_write_error_recorded_in_the_manifest() {
    let top = tempfile::tempdir().unwrap();
    let out = top.path().join("sim");
    let mut command = Command::new(binary());
    command.args(["simulate", "--duration", "2", "--out", s(&out)]);
    // RLIMIT_FSIZE, as `ulimit -f 49` sets it, by prlimit(1) for the child only.
    let limit_bytes = 50_000;
    let mut limited = Command::new("prlimit");
    limited
        .arg(format!("--fsize={limit_bytes}"))
        .arg("--")
        .arg(command.get_program())
        .args(command.get_args());
    let output = finished(limited, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(1),
        "{:?}: {stderr}",
        output.status
    );
    assert!(stderr.contains("File too large"), "{stderr}");
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("File too large"), "{manifest}");
}

#[test]
fn an_argument_error_is_one_line_and_exit_1() {
    for (args, expected) in [
        (
            &["timing", "--bogus"][..],
            "unexpected argument '--bogus' found",
        ),
        (
            &["simulate", "--forc"][..],
            "tip: a similar argument exists: '--force'",
        ),
        (&["bogus"][..], "unrecognized subcommand 'bogus'"),
        (&[][..], "a subcommand is required"),
        (
            &["timing", "--rate", "x"][..],
            "invalid value 'x' for '--rate",
        ),
    ] {
        one_line_error(&format!("{args:?}"), &damper_host(args), expected);
    }
    let help = damper_host(&["timing", "--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("Usage: damper-host timing"));
}
