//! Tuning campaigns through the binary: shards merged give the files of the whole run byte for
//! byte; a missing, doubled or foreign shard is refused naming it; a shard resumes.

use std::path::{Path, PathBuf};

/// 2 settings x 2 classes x 2 seeds x 2 durations: 16 runs of unequal cost.
const CAMPAIGN: &str = r#"
tuning_factors = [1.0, 1.5]
road_classes = ["B", "D"]
seeds = [1, 2]
durations_s = [0.5, 1.0]
"#;

/// The files a whole run and a merge both write.
const OUTPUTS: [&str; 3] = ["campaign.csv", "metrics.json", "campaign.png"];

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

fn succeeds(args: &[&str]) -> String {
    let output = damper_host(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{args:?}: {stderr}");
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn fails_with(args: &[&str], needle: &str) -> String {
    let output = damper_host(args);
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(!output.status.success(), "{args:?} should fail");
    assert!(
        stderr.contains(needle),
        "{args:?}: {stderr:?} lacks {needle:?}"
    );
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    stderr
}

struct Campaign {
    dir: tempfile::TempDir,
}

impl Campaign {
    fn new(text: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("c.toml"), text).unwrap();
        Self { dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn file(&self) -> String {
        self.path("c.toml").display().to_string()
    }

    fn whole(&self, out: &str) -> PathBuf {
        let out = self.path(out);
        succeeds(&["tune", "--campaign", &self.file(), "--out", s(&out)]);
        out
    }

    /// Runs every shard of `n` into `base`/shard-K; the shard directories.
    fn shards(&self, base: &str, n: usize) -> Vec<PathBuf> {
        (0..n)
            .map(|k| {
                let out = self.path(base).join(format!("shard-{k}"));
                let shard = format!("{k}/{n}");
                let file = self.file();
                succeeds(&[
                    "tune",
                    "--campaign",
                    &file,
                    "--shard",
                    &shard,
                    "--out",
                    s(&out),
                ]);
                out
            })
            .collect()
    }

    fn merge_args(&self, dirs: &[PathBuf], out: &Path) -> Vec<String> {
        let mut args = vec![
            "tune".into(),
            "--campaign".into(),
            self.file(),
            "--merge".into(),
        ];
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        args.extend(["--out".into(), out.display().to_string()]);
        args
    }
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

fn assert_same_outputs(a: &Path, b: &Path) {
    for name in OUTPUTS {
        let (x, y) = (std::fs::read(a.join(name)), std::fs::read(b.join(name)));
        assert!(x.is_ok(), "{} missing", a.join(name).display());
        assert!(x.unwrap() == y.unwrap(), "{name} differs");
    }
}

#[test]
fn one_three_and_seven_shards_merged_are_byte_identical_to_the_whole_run() {
    let c = Campaign::new(CAMPAIGN);
    let whole = c.whole("whole");
    for n in [1, 3, 7] {
        let shards = c.shards(&format!("n{n}"), n);
        let merged = c.path(&format!("merged-{n}"));
        succeeds(&strs(&c.merge_args(&shards, &merged)));
        assert_same_outputs(&whole, &merged);
    }
    let csv = std::fs::read_to_string(whole.join("campaign.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 16);
}

#[test]
fn a_missing_doubled_or_foreign_shard_is_refused() {
    let c = Campaign::new(CAMPAIGN);
    let shards = c.shards("s", 3);
    let out = c.path("merged");
    let e = fails_with(&strs(&c.merge_args(&shards[..2], &out)), "are missing");
    assert!(e.contains("of 16"), "{e}");
    let twice = [shards.clone(), vec![shards[1].clone()]].concat();
    let e = fails_with(
        &strs(&c.merge_args(&twice, &out)),
        "are in more than one result",
    );
    assert!(
        e.contains(&shards[1].join("runs.jsonl").display().to_string()),
        "{e}"
    );

    let other = Campaign::new(&CAMPAIGN.replace("[1, 2]", "[1, 3]"));
    let foreign = other.shards("s", 3);
    let mixed = [&shards[..2], &foreign[2..]].concat();
    let e = fails_with(&strs(&c.merge_args(&mixed, &out)), "campaign_hash is");
    assert!(e.contains(&foreign[2].display().to_string()), "{e}");

    let results = shards[0].join("runs.jsonl");
    let text = std::fs::read_to_string(&results).unwrap();
    std::fs::write(&results, text.replace("damper-host 0", "damper-host 9")).unwrap();
    fails_with(
        &strs(&c.merge_args(&shards, &out)),
        "code_version is damper-host 9.1.0, expected",
    );
    assert!(!out.join("metrics.json").exists());
}

#[test]
fn a_record_no_run_writes_is_refused_naming_its_file_and_line() {
    let c = Campaign::new(CAMPAIGN);
    let shards = c.shards("s", 2);
    let out = c.path("merged");
    let results = shards[1].join("runs.jsonl");
    let original = std::fs::read_to_string(&results).unwrap();
    let tampered = |change: &dyn Fn(&mut serde_json::Value)| {
        let mut lines: Vec<String> = original.lines().map(str::to_string).collect();
        let mut record: serde_json::Value = serde_json::from_str(&lines[2]).unwrap();
        change(&mut record);
        lines[2] = record.to_string();
        std::fs::write(&results, lines.join("\n") + "\n").unwrap();
        let index = record["index"].as_u64().unwrap();
        (format!("{}:3: run {index}: ", results.display()), record)
    };
    let (place, _) = tampered(&|r| r["metrics"]["wk_rms_heave_accel_m_s2"] = (-1e300).into());
    fails_with(
        &strs(&c.merge_args(&shards, &out)),
        &format!("{place}wk_rms_heave_accel_m_s2 is -1e300, not a value a run gives"),
    );
    let (place, _) = tampered(&|r| r["metrics"] = serde_json::Value::Null);
    fails_with(
        &strs(&c.merge_args(&shards, &out)),
        &format!("{place}neither metrics nor an error"),
    );
    assert!(!out.join("metrics.json").exists());
}

#[test]
fn a_shard_cut_short_resumes_and_merges_identically() {
    let c = Campaign::new(CAMPAIGN);
    let whole = c.whole("whole");
    let shards = c.shards("s", 2);
    let results = shards[0].join("runs.jsonl");
    let text = std::fs::read_to_string(&results).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // The header, two finished runs and half of the third, as a killed shard leaves it.
    let cut = format!(
        "{}\n{}\n{}\n{}",
        lines[0],
        lines[1],
        lines[2],
        &lines[3][..20]
    );
    std::fs::write(&results, cut).unwrap();
    let file = c.file();
    let shard = [
        "tune",
        "--campaign",
        &file,
        "--shard",
        "0/2",
        "--out",
        s(&shards[0]),
    ];
    let said = succeeds(&shard);
    assert!(
        said.contains("(2 found done, 6 run now, 0 failed)"),
        "{said}"
    );
    let merged = c.path("merged");
    succeeds(&strs(&c.merge_args(&shards, &merged)));
    assert_same_outputs(&whole, &merged);
    let again = succeeds(&shard);
    assert!(again.contains("(8 found done, 0 run now"), "{again}");
    let wrong = [
        "tune",
        "--campaign",
        &file,
        "--shard",
        "1/2",
        "--out",
        s(&shards[0]),
    ];
    fails_with(&wrong, "shard is 0/2, expected 1/2");
}

#[test]
fn bad_campaign_options_and_files_get_one_clear_line() {
    let c = Campaign::new(&format!("{CAMPAIGN}durations = [1.0]\n"));
    let file = c.file();
    fails_with(&["tune", "--campaign", &file], "unknown field `durations`");
    fails_with(
        &["tune", "--campaign", &file, "--tf", "1"],
        "cannot be used with",
    );
    fails_with(&["tune", "--shard", "0/2"], "--campaign");
    let good = Campaign::new(CAMPAIGN);
    let good_file = good.file();
    fails_with(
        &["tune", "--campaign", &good_file, "--shard", "2/2"],
        "0 <= K < N",
    );
    fails_with(
        &["tune", "--campaign", "/nonexistent/c.toml"],
        "campaign /nonexistent/c.toml",
    );
}

#[test]
fn emit_slurm_prints_an_array_of_n_and_a_dependent_merge() {
    let c = Campaign::new(CAMPAIGN);
    let file = c.file();
    let text = succeeds(&[
        "tune",
        "--campaign",
        &file,
        "--emit-slurm",
        "4",
        "--out",
        "out/c",
    ]);
    assert!(text.contains("--array=0-3 "), "{text}");
    assert!(text.contains("--dependency=\"afterok:"), "{text}");
    assert!(
        text.contains("--merge 'out/c' --out 'out/c'/merged"),
        "{text}"
    );
}
