//! Two facts the crate cannot know from its sources alone:
//!
//! - the node's measured cost of one exchange from `firmware/exchange-cost.json` (the one
//!   checked-in source of that figure, written by `firmware/qemu/run --record`), made
//!   constants of the crate (`coupling::bus::node_cost`). A malformed file fails the build,
//!   naming the file and the key, so the binary never carries a figure it could not read;
//! - the git commit the crate is built from, as `DAMPER_HOST_COMMIT` (a run's manifest records
//!   it): "unknown" outside a git checkout or without git. The script reruns only when the
//!   checkout's HEAD or the branch it names moves, never because of a source edit.

use std::path::{Path, PathBuf};
use std::process::Command;

const FILE: &str = "../firmware/exchange-cost.json";

/// One measured figure: its count and how it was measured.
struct Measurement {
    count: u32,
    how: String,
    commit: String,
    date: String,
}

fn measurement(value: &serde_json::Value, key: &str) -> Result<Option<Measurement>, String> {
    let figure = &value[key];
    if figure.is_null() {
        return Ok(None);
    }
    let text = |field: &str| {
        figure[field]
            .as_str()
            .map(str::to_owned)
            .ok_or(format!("{FILE}: {key}.{field} must be a string"))
    };
    let count = figure["count"]
        .as_u64()
        .and_then(|c| u32::try_from(c).ok())
        .filter(|c| *c > 0)
        .ok_or(format!(
            "{FILE}: {key}.count must be a whole number in 1..2^32"
        ))?;
    Ok(Some(Measurement {
        count,
        how: text("how")?,
        commit: text("commit")?,
        date: text("date")?,
    }))
}

/// `m` as a `Measured` literal.
fn literal(m: &Measurement) -> String {
    format!(
        "Measured {{ count: {}, how: {:?}, commit: {:?}, date: {:?} }}",
        m.count, m.how, m.commit, m.date
    )
}

/// The first line `git ARGS` prints in the package's directory, if git ran and succeeded.
fn git(args: &[&str]) -> Option<String> {
    let output = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(output.stdout).ok()?;
    let line = text.lines().next()?.trim().to_string();
    (output.status.success() && !line.is_empty()).then_some(line)
}

/// The commit of the checkout, and the files whose change moves it (HEAD, the branch's ref,
/// packed-refs): only those that exist, since cargo reruns a script whose watched file is
/// missing on every build.
fn commit() -> (String, Vec<PathBuf>) {
    let Some(commit) = git(&["rev-parse", "--verify", "-q", "HEAD"]) else {
        return ("unknown".into(), Vec::new());
    };
    let mut watched = Vec::new();
    if let (Some(git_dir), Some(common)) = (
        git(&["rev-parse", "--git-dir"]),
        git(&["rev-parse", "--git-common-dir"]),
    ) {
        watched.push(Path::new(&git_dir).join("HEAD"));
        if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
            watched.push(Path::new(&common).join(branch));
        }
        watched.push(Path::new(&common).join("packed-refs"));
    }
    watched.retain(|p| p.is_file());
    (commit, watched)
}

fn main() -> Result<(), String> {
    println!("cargo::rerun-if-changed={FILE}");
    println!("cargo::rerun-if-changed=build.rs");
    let (commit, watched) = commit();
    for path in watched {
        println!("cargo::rerun-if-changed={}", path.display());
    }
    println!("cargo::rustc-env=DAMPER_HOST_COMMIT={commit}");
    let text = std::fs::read_to_string(FILE).map_err(|e| format!("{FILE}: {e}"))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{FILE}: {e}"))?;
    let qemu = measurement(&value, "qemu_instructions")?
        .ok_or(format!("{FILE}: qemu_instructions is required"))?;
    let board = measurement(&value, "board_cycles")?;
    let board = match board {
        Some(m) => format!("Some({})", literal(&m)),
        None => "None".into(),
    };
    let code = format!(
        "/// From `{FILE}`.\npub const QEMU_INSTRUCTIONS: Measured = {};\n\
         /// From `{FILE}` (`None`: not measured yet).\npub const BOARD_CYCLES: Option<Measured> = {board};\n",
        literal(&qemu)
    );
    let out = std::env::var("OUT_DIR").map_err(|e| format!("OUT_DIR: {e}"))?;
    std::fs::write(Path::new(&out).join("exchange_cost.rs"), code)
        .map_err(|e| format!("{out}/exchange_cost.rs: {e}"))
}
