//! `damper-fmu-package` as a user runs it: both FMUs written into the given directory, and a
//! symbolic link where an FMU goes replaced by the archive, never written through.

use std::path::Path;
use std::process::Command;

fn package(out: &Path) -> std::io::Result<std::process::Output> {
    Command::new(env!("CARGO_BIN_EXE_damper-fmu-package"))
        .arg("--out")
        .arg(out)
        .output()
}

#[test]
fn both_fmus_are_written_as_zip_archives() {
    let dir = tempfile::tempdir().unwrap();
    let output = package(dir.path()).unwrap();
    assert!(output.status.success(), "{output:?}");
    for tag in ["fmi3", "fmi2"] {
        let bytes = std::fs::read(dir.path().join(format!("SequentialDamper-{tag}.fmu"))).unwrap();
        assert!(bytes.starts_with(b"PK\x03\x04"), "{tag}: not a zip archive");
    }
}

#[test]
fn a_symbolic_link_at_an_fmu_is_replaced_not_written_through() {
    let dir = tempfile::tempdir().unwrap();
    let victim = dir.path().join("victim");
    std::fs::write(&victim, "keep").unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let link = out.join("SequentialDamper-fmi3.fmu");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let output = package(&out).unwrap();
    assert!(output.status.success(), "{output:?}");
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    let meta = std::fs::symlink_metadata(&link).unwrap();
    assert!(meta.file_type().is_file(), "{meta:?}");
    assert!(std::fs::read(&link).unwrap().starts_with(b"PK\x03\x04"));
    // Nothing else was left beside the two archives (no temporary file).
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["SequentialDamper-fmi2.fmu", "SequentialDamper-fmi3.fmu"]
    );
}
