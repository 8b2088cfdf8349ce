//! The campaign driver on a real Dask cluster: a small campaign (2 settings x 2 road classes x
//! 2 seeds, 2 s each) as 4 shards on a 2-worker LocalCluster, merged, byte-identical to the
//! whole run.
//!
//! Needs the project's Python environment with Dask (`scripts/python-env`), so it is not part
//! of a plain `cargo test` (`test = false` in Cargo.toml: that stage of scripts/test-all runs
//! beside the one that makes the environment) and has a stage of its own after it:
//! `cargo test --workspace --release --test campaign_dask`. Without `.venv/bin/python` it
//! fails, it does not skip.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

const CAMPAIGN: &str = r#"
tuning_factors = [1.0, 1.5]
road_classes = ["B", "D"]
seeds = [1, 2]
durations_s = [2.0]
"#;

#[test]
fn a_campaign_on_a_two_worker_local_cluster_merges_to_the_whole_run() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = root.join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run scripts/python-env first",
        python.display()
    );
    let binary = env!("CARGO_BIN_EXE_damper-host");
    let dir = tempfile::tempdir().unwrap();
    let campaign = dir.path().join("c.toml");
    std::fs::write(&campaign, CAMPAIGN).unwrap();
    let whole = dir.path().join("whole");
    let status = Command::new(binary)
        .args(["tune", "--campaign"])
        .arg(&campaign)
        .arg("--out")
        .arg(&whole)
        .status()
        .unwrap();
    assert!(status.success());

    let base = dir.path().join("dask");
    let started = Instant::now();
    let output = Command::new(&python)
        .arg(root.join("scripts/campaign-dask"))
        .arg("--campaign")
        .arg(&campaign)
        .args([
            "--shards",
            "4",
            "--workers",
            "2",
            "--damper-host",
            binary,
            "--out",
        ])
        .arg(&base)
        .output()
        .unwrap();
    let wall_s = started.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "campaign-dask failed: {stderr}");
    eprintln!("campaign-dask: 8 runs as 4 shards on 2 workers, merged, in {wall_s:.2} s wall");
    for name in ["campaign.csv", "metrics.json", "campaign.png"] {
        let a = std::fs::read(whole.join(name)).unwrap();
        let b = std::fs::read(base.join("merged").join(name)).unwrap();
        assert!(a == b, "{name}: the merge differs from the whole run");
    }
    for k in 0..4 {
        assert!(base.join(format!("shard-{k}/runs.jsonl")).exists());
    }
}
