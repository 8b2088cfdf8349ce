//! The process's standard streams, decided once: SIGPIPE stays ignored (Rust's default), so a
//! closed pipe is the write error EPIPE, and every write error on stdout (EPIPE, ENOSPC,
//! EFBIG, EBADF) is an error of the command that names stdout; SIGXFSZ is caught, so a file
//! over `ulimit -f` is the write error EFBIG instead of a silent death. Argument errors are
//! one line, exit 1, as every other error.

use std::io::{StdoutLock, Write};

use super::CommandError;

/// Standard output as the commands write to it: every write error is labelled as stdout's.
#[derive(Debug)]
pub struct Stdout(StdoutLock<'static>);

/// Standard output, locked for the command.
pub fn stdout() -> Stdout {
    Stdout(std::io::stdout().lock())
}

fn labelled(e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("stdout: {e}"))
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf).map_err(labelled)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush().map_err(labelled)
    }
}

/// Flushes what is left in stdout's buffer; an error if it cannot be written.
pub fn flush_stdout() -> std::io::Result<()> {
    std::io::stdout().flush().map_err(labelled)
}

/// For the commands whose output is stdout (`params`, `timing`, `tune --emit-slurm`): an error
/// if stdout was closed when the process started. The Rust runtime reopens a closed stdout
/// as /dev/null read-write (a shell's `>/dev/null` opens it write-only), so that is what is
/// taken as closed.
pub fn require_open_stdout() -> Result<(), CommandError> {
    let stdout = std::io::stdout();
    let is_dev_null = match (rustix::fs::fstat(&stdout), rustix::fs::stat("/dev/null")) {
        (Ok(ours), Ok(null)) => {
            rustix::fs::FileType::from_raw_mode(ours.st_mode)
                == rustix::fs::FileType::CharacterDevice
                && ours.st_rdev == null.st_rdev
        }
        _ => false,
    };
    let read_write = rustix::fs::fcntl_getfl(&stdout)
        .is_ok_and(|flags| flags & rustix::fs::OFlags::RWMODE == rustix::fs::OFlags::RDWR);
    if is_dev_null && read_write {
        let hint = "to discard the output, redirect it: >/dev/null";
        return Err(format!("stdout is closed: nothing to print to ({hint})").into());
    }
    Ok(())
}

/// Catches SIGXFSZ (with a handler that does nothing), so that a write past `ulimit -f` fails
/// with EFBIG, which the command reports, instead of killing the process unannounced.
pub fn survive_file_size_limit() -> std::io::Result<()> {
    let seen = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGXFSZ, seen).map(|_| ())
}

/// A command-line error as one line: clap's message, its tip if it has one, and where the
/// help is (clap's usage block left out).
pub fn argument_error_line(error: &clap::Error) -> String {
    let rendered = error.render().to_string();
    let mut parts: Vec<String> = Vec::new();
    let mut command = String::from("damper-host");
    for line in rendered.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(usage) = line.strip_prefix("Usage: ") {
            let words: Vec<&str> = usage
                .split_whitespace()
                .take_while(|w| !w.starts_with(['[', '<', '-', '|']))
                .collect();
            if !words.is_empty() {
                command = words.join(" ");
            }
        } else if !line.starts_with("For more information") {
            parts.push(line.to_string());
        }
    }
    if error.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        // clap printed the whole help: only its usage line is kept, for the command's name.
        parts = vec!["a subcommand is required".to_string()];
    }
    let message = parts.join("; ");
    let message = message.strip_prefix("error: ").unwrap_or(&message);
    format!("error: {message} (see {command} --help)")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    #[command(name = "damper-host")]
    struct Cli {
        #[arg(long)]
        force: bool,
    }

    #[test]
    fn an_argument_error_is_one_line_with_its_tip() {
        let error = Cli::try_parse_from(["damper-host", "--forc"]).unwrap_err();
        let line = argument_error_line(&error);
        assert!(!line.contains('\n'), "{line}");
        assert!(
            line.starts_with("error: unexpected argument '--forc' found"),
            "{line}"
        );
        assert!(
            line.contains("tip: a similar argument exists: '--force'"),
            "{line}"
        );
        assert!(line.ends_with("(see damper-host --help)"), "{line}");
    }

    #[derive(Debug, Parser)]
    #[command(name = "damper-host", arg_required_else_help = true)]
    struct WithCommand {
        #[command(subcommand)]
        command: Command,
    }

    #[derive(Debug, clap::Subcommand)]
    enum Command {
        /// One.
        One,
    }

    #[test]
    fn a_missing_subcommand_is_one_line_not_the_help() {
        let error = WithCommand::try_parse_from(["damper-host"]).unwrap_err();
        let line = argument_error_line(&error);
        assert_eq!(
            line,
            "error: a subcommand is required (see damper-host --help)"
        );
    }
}
