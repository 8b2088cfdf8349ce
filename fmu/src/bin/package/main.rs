//! `damper-fmu-package [--out DIR]`: writes the two FMUs, `SequentialDamper-fmi3.fmu` and
//! `SequentialDamper-fmi2.fmu` (default `target/fmu/`), each a zip of its generated
//! modelDescription.xml, `binaries/x86_64-linux/damper.so` (FMI 3; `binaries/linux64/` for FMI 2: the crate's shared library, built
//! beside this binary) and `documentation/index.html`. Prints each file and its size.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod archive;

use archive::{zip, Entry};
use damper_fmu::model_description::{model_description, FmiVersion, MODEL_IDENTIFIER, MODEL_NAME};
use damper_fmu::variables::variables;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("damper-fmu-package: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let out = match (args.next().as_deref(), args.next()) {
        (None, _) => PathBuf::from("target/fmu"),
        (Some("--out"), Some(dir)) if args.next().is_none() => PathBuf::from(dir),
        _ => return Err("usage: damper-fmu-package [--out DIR]".into()),
    };
    let library = library_path()?;
    let so = std::fs::read(&library).map_err(|e| format!("{}: {e}", library.display()))?;
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // Each standard's platform directory: FMI 3 "x86_64-linux", FMI 2 "linux64".
    for (version, tag, platform) in [
        (FmiVersion::Fmi3, "fmi3", "x86_64-linux"),
        (FmiVersion::Fmi2, "fmi2", "linux64"),
    ] {
        let binary = format!("binaries/{platform}/{MODEL_IDENTIFIER}.so");
        let xml = model_description(version).map_err(|e| e.to_string())?;
        let doc = documentation(version);
        let archive = zip(&[
            Entry {
                path: "modelDescription.xml",
                bytes: xml.as_bytes(),
            },
            Entry {
                path: &binary,
                bytes: &so,
            },
            Entry {
                path: "documentation/index.html",
                bytes: doc.as_bytes(),
            },
        ])
        .map_err(|e| e.to_string())?;
        let path = out.join(format!("{MODEL_NAME}-{tag}.fmu"));
        write_replacing(&path, &archive).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("wrote {} ({} bytes)", path.display(), archive.len());
    }
    Ok(())
}

/// Writes `bytes` as the whole of `path`: into a new temporary file in the same directory,
/// then renamed over the name, so a symbolic link there is replaced, never written through,
/// and a reader sees the old archive or the new one, never half of one.
fn write_replacing(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut temporary = tempfile::NamedTempFile::new_in(dir)?;
    temporary.write_all(bytes)?;
    temporary.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// `libdamper_fmu.so` beside this executable (cargo builds both into the same directory).
fn library_path() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("where am I: {e}"))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let path = dir.join("libdamper_fmu.so");
    if path.is_file() {
        Ok(path)
    } else {
        Err(format!(
            "{} not found: build it with cargo build --release -p damper-fmu",
            path.display()
        ))
    }
}

/// documentation/index.html: what the FMU is, its timing, and its variables (from the table).
fn documentation(version: FmiVersion) -> String {
    let mut rows = String::new();
    for v in variables() {
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{:?}</td><td>{:?}</td><td>{}</td><td>{}</td></tr>\n",
            v.value_reference,
            v.name,
            v.causality,
            v.kind,
            v.unit,
            v.description.replace('&', "&amp;").replace('<', "&lt;")
        ));
    }
    let fmi = match version {
        FmiVersion::Fmi2 => "FMI 2.0",
        FmiVersion::Fmi3 => "FMI 3.0",
    };
    format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{MODEL_NAME} ({fmi})</title></head><body>\n\
<h1>{MODEL_NAME}: the sequential damper node as an FMU ({fmi}, co-simulation)</h1>\n\
<p>One strut per instance: the damper core of damper-firmware (the f32 code a node runs), one step per node step.\n\
Set Z and dZ, read force, slope, gas force, valve opening and the flags: the outputs are the node's answer to the\n\
inputs in force (direct feedthrough); doStep commits that step. The communication step is the node's step\n\
(exchange_period, 1000 us by default); a step of n node steps takes n core steps with dZ held and Z extrapolated by\n\
the trapezoid rule; any other step size is refused (nothing stepped). Parameters go through the node's own parameter\n\
gate: a refused value is reported through the logger with the node's reason, and the previous value stays in force.\n\
The relief setting is given as relief_pressure or as tuning_factor: the last one set decides; a tuning factor follows\n\
the spring stiffness, design point and geometry in force.</p>\n\
<table border=\"1\"><tr><th>vr</th><th>name</th><th>causality</th><th>type</th><th>unit</th><th>description</th></tr>\n{rows}</table>\n\
</body></html>\n"
    )
}
