//! What a run directory records of how it was made (params.toml, the build, the machine, the
//! coupling), and how a degraded real-time run says so: on stderr, in the manifest and the
//! report, and with `--fail-on-degraded` in its exit status.

mod support;

use std::path::Path;
use std::process::{Command, Output};

use support::{damper_host, DEGRADED_RUN};

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

/// The commit of the checkout the tests run in, if git knows it.
fn checkout_commit() -> Option<String> {
    let output = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()?;
    output
        .status
        .success()
        .then(|| text(&output.stdout).trim().to_string())
}

#[test]
fn a_run_directory_records_its_parameters_build_machine_and_coupling() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let output = damper_host(&[
        "simulate",
        "--duration",
        "0.2",
        "--tf",
        "1.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let params = std::fs::read_to_string(out.join("params.toml")).unwrap();
    assert!(params.contains("coupling = \"sampled\""), "{params}");
    assert!(params.contains("tuning_factor = 1.5"), "{params}");
    // params.toml is what `params` prints for it: the run's parameters, reproducible.
    let again = damper_host(&[
        "params",
        "--config",
        out.join("params.toml").to_str().unwrap(),
    ]);
    assert!(again.status.success(), "{}", text(&again.stderr));
    assert_eq!(text(&again.stdout), params);

    let m = manifest(&out);
    assert_eq!(m["tool"]["name"], "damper-host");
    assert_eq!(m["tool"]["version"], env!("CARGO_PKG_VERSION"));
    let commit = m["tool"]["commit"].as_str().unwrap();
    match checkout_commit() {
        // Built in this checkout: HEAD when the crate was built (a commit since then is
        // possible, so only the form is checked then).
        Some(head) if commit != head => {
            assert!(commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit()))
        }
        Some(_) => {}
        None => assert_eq!(commit, "unknown"),
    }
    assert!(m["machine"]["kernel"]
        .as_str()
        .unwrap()
        .starts_with("Linux"));
    assert!(m["machine"]["cpus"].as_u64().unwrap() > 0);
    assert!(!m["machine"]["hostname"].as_str().unwrap().is_empty());
    assert_eq!(m["coupling"]["kind"], "sampled");
    assert_eq!(m["coupling"]["substeps_per_exchange"], 10);
    let listed: Vec<&str> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert!(listed.contains(&"params.toml"), "{listed:?}");
}

#[test]
fn a_design_study_records_the_coupling_it_defaulted_to() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tr");
    let output = damper_host(&[
        "transmissibility",
        "--model",
        "1dof",
        "--damper",
        "sequential",
        "--points",
        "2",
        "--from",
        "1",
        "--to",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let params = std::fs::read_to_string(out.join("params.toml")).unwrap();
    assert!(params.contains("coupling = \"continuous\""), "{params}");
    let m = manifest(&out);
    assert_eq!(m["coupling"]["kind"], "continuous");
    assert_eq!(
        m["coupling"]["method"],
        "Tsitouras 5(4) (Dormand-Prince 5(4) on random roads)"
    );
}

#[test]
fn params_names_the_coupling_even_when_unset() {
    let output = damper_host(&["params"]);
    let printed = text(&output.stdout);
    let numerics = printed.split("[numerics]").nth(1).unwrap();
    let numerics = numerics.split("\n[").next().unwrap();
    assert!(numerics.contains("# coupling: unset"), "{numerics}");
    let set = text(&damper_host(&["params", "--coupling", "continuous"]).stdout);
    assert!(set.contains("coupling = \"continuous\""), "{set}");
}

/// The degraded run of the sequential damper into `out`, with `extra` arguments.
fn degraded_run(out: &Path, extra: &[&str]) -> Output {
    let mut args = DEGRADED_RUN.to_vec();
    args.extend_from_slice(&["--damper", "sequential", "--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    damper_host(&args)
}

#[test]
fn a_degraded_run_says_so_on_stderr_in_its_manifest_and_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt");
    let output = degraded_run(&out, &[]);
    let stderr = text(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| l.contains("degraded")).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with("warning: degraded real-time run: sequential run: ")
            && lines[0].contains("late Force frames"),
        "{stderr}"
    );
    let m = manifest(&out);
    assert_eq!(m["complete"], true);
    assert!(m["degraded"]
        .as_str()
        .unwrap()
        .contains("late Force frames"));
    let report = damper_host(&["report", out.to_str().unwrap()]);
    assert!(report.status.success(), "{}", text(&report.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("<div class=\"verdict degraded\" id=\"verdict\">Degraded: sequential run: "),
        "no degraded banner"
    );
}

#[test]
fn fail_on_degraded_exits_non_zero_after_writing_the_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt");
    let output = degraded_run(&out, &["--fail-on-degraded"]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("degraded real-time run") && stderr.contains("--fail-on-degraded"));
    assert!(out.join("metrics.json").is_file());
    assert_eq!(manifest(&out)["complete"], true);
}

#[test]
fn a_run_that_keeps_up_is_not_degraded_and_fail_on_degraded_passes_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lockstep");
    let output = damper_host(&[
        "run",
        "--bus",
        "loopback",
        "--duration",
        "0.05",
        "--fail-on-degraded",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(!text(&output.stderr).contains("degraded"));
    assert!(manifest(&out)["degraded"].is_null());
}
