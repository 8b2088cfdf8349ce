//! Warnings and notices on stderr that never end the process: `eprintln!` panics when stderr
//! is a closed pipe (SIGPIPE is ignored, see docs/cli.md), so every diagnostic of the library
//! goes through [`warn`], which drops a line it cannot write.

use std::io::Write;

/// Writes `message` and a newline to stderr; a failed write is ignored (there is nowhere left
/// to report it).
pub fn warn(message: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{message}");
}
