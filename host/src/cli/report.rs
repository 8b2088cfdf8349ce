//! `damper-host report DIR`: one self-contained HTML page of a run directory (plots embedded,
//! the metrics table, a summary of the candump log), for sharing bench results.

use std::io::Write;
use std::path::PathBuf;

use damper_host::files::output::write_whole;
use damper_host::output::html::html_page;
use damper_host::output::output_dir::REPORT_FILE;
use damper_host::output::run_check::{check_run_dir, files_in};

use super::CommandError;

/// Arguments of `report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A directory written by simulate, run, transmissibility, tune or dyno. Refused (exit 1)
    /// if it is empty, has no readable manifest.json, holds a run that failed or did not
    /// finish, or a file that is unreadable, cut short or not the size the manifest says; a
    /// run stopped early is reported with a warning.
    dir: PathBuf,
    /// Output file [default: DIR/report.html].
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Checks the run directory and writes the page.
pub fn run(args: &Args) -> Result<(), CommandError> {
    let dir = &args.dir;
    let files = files_in(dir).map_err(|e| format!("report: cannot read {}: {e}", dir.display()))?;
    let report_out = args.out.clone().unwrap_or_else(|| dir.join(REPORT_FILE));
    let (manifest, findings) = check_run_dir(dir, &files, &report_out);
    {
        let mut err = std::io::stderr().lock();
        for warning in &findings.warnings {
            writeln!(err, "warning: {}: {warning}", dir.display())?;
        }
        for problem in &findings.problems {
            writeln!(err, "report: {}: {problem}", dir.display())?;
        }
    }
    let problems = findings.problems.len();
    if problems > 0 {
        let plural = if problems == 1 { "" } else { "s" };
        return Err(format!(
            "report: {} is not a complete, readable run ({problems} problem{plural} above); \
             no report written",
            dir.display()
        )
        .into());
    }
    let html = html_page(dir, &files, manifest.as_ref(), &findings, &report_out)?;
    write_whole(&report_out, html.as_bytes()).map_err(|e| format!("report: {e}"))?;
    writeln!(
        crate::cli::console::stdout(),
        "wrote {}",
        report_out.display()
    )?;
    Ok(())
}
