//! Stopping long work early on SIGINT, SIGTERM or SIGHUP.
//!
//! A [`CancelToken`] is the one flag that says "stop": the commands hand it down to their
//! workers (sweep points, tune settings, dyno cycles, half-car runs), which check it between
//! steps and stop within a fraction of a second, keeping what they finished. The signal
//! handlers of [`cancel_on_signals`] trip the process's token ([`CancelToken::process`]):
//!
//! - the first signal cancels the token; the command writes what it finished, marks its
//!   outputs as stopped early ([`Interruption`] is the reason it records) and exits with
//!   [`Interruption::exit_status`] (128 + the signal number: 130 for SIGINT, 143 for SIGTERM);
//! - a second signal exits at once with the status of that signal;
//! - if the command has not exited [`GRACE`] after the first signal (it is stuck in code that
//!   does not check the token), the process exits with the first signal's status anyway.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

use crate::warning::warn;

/// How long a command has after the first signal to write its outputs and exit before the
/// process exits without it. The work itself stops within a fraction of a second; writing a
/// large partial run (its CSV and plot) can take a second or two.
pub const GRACE: Duration = Duration::from_secs(3);

/// Why work stopped early: the signal that asked it to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interruption {
    signal: i32,
}

impl Interruption {
    /// An interruption by signal number `signal` (e.g. `libc` SIGTERM = 15).
    pub fn by_signal(signal: i32) -> Self {
        Self { signal }
    }

    /// The signal's name (`SIGINT`, `SIGTERM`, `SIGHUP`, or `signal N`).
    pub fn signal_name(self) -> String {
        match self.signal {
            SIGINT => "SIGINT".to_string(),
            SIGTERM => "SIGTERM".to_string(),
            SIGHUP => "SIGHUP".to_string(),
            n => format!("signal {n}"),
        }
    }

    /// The process exit status the shell convention gives a process ended by this signal:
    /// 128 + the signal number (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP).
    pub fn exit_status(self) -> u8 {
        u8::try_from(128 + self.signal).unwrap_or(u8::MAX)
    }
}

/// Written as its description, e.g. `"interrupted by SIGTERM"`.
impl serde::Serialize for Interruption {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl std::fmt::Display for Interruption {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted by {}", self.signal_name())
    }
}

/// A cancellation flag shared by a command and all of its workers (clones share the flag).
///
/// Cheap to check: workers call [`CancelToken::interruption`] (or
/// [`CancelToken::is_cancelled`]) between steps, as often as every exchange.
#[derive(Debug, Clone, Default)]
pub struct CancelToken {
    /// 0 while running, else the number of the signal that cancelled it.
    signal: Arc<AtomicI32>,
}

impl CancelToken {
    /// A token nobody has cancelled yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The token of this process, the one the handlers of [`cancel_on_signals`] trip. Library
    /// entry points whose callers pass no token (e.g. `studies::closed_loop::run_on_bus`)
    /// check this one; the CLI hands it to every command.
    pub fn process() -> Self {
        static PROCESS: OnceLock<CancelToken> = OnceLock::new();
        PROCESS.get_or_init(Self::new).clone()
    }

    /// Cancels every holder of this token; the first reason given is kept.
    pub fn cancel(&self, reason: Interruption) {
        let _ = self
            .signal
            .compare_exchange(0, reason.signal, Ordering::SeqCst, Ordering::SeqCst);
    }

    /// Why the work was cancelled, if it was.
    pub fn interruption(&self) -> Option<Interruption> {
        match self.signal.load(Ordering::Relaxed) {
            0 => None,
            signal => Some(Interruption { signal }),
        }
    }

    /// Whether the work was cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.interruption().is_some()
    }
}

/// Installs the handlers of SIGINT, SIGTERM and SIGHUP described in the [module
/// documentation](self): a thread that cancels [`CancelToken::process`] at the first signal and
/// ends the process at a second one or after [`GRACE`]. Returns the process's token.
pub fn cancel_on_signals() -> std::io::Result<CancelToken> {
    let token = CancelToken::process();
    let mut signals = Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    let cancelled = token.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            let Some(first) = signals.forever().next() else {
                return;
            };
            let first = Interruption::by_signal(first);
            cancelled.cancel(first);
            warn(&format!(
                "{first}: stopping, writing what was finished (a second signal exits at once)"
            ));
            // The grace period runs on a thread of its own, so that this one waits for a
            // second signal without polling and acts on it at once.
            let backstop = std::thread::Builder::new()
                .name("signal-grace".into())
                .spawn(move || {
                    std::thread::sleep(GRACE);
                    warn(&format!(
                        "{first}: still not stopped {} s later, exiting without the rest of its \
                         outputs",
                        GRACE.as_secs_f64()
                    ));
                    std::process::exit(i32::from(first.exit_status()));
                });
            if backstop.is_err() {
                warn(&format!("{first}: no grace-period thread: exiting at once"));
                std::process::exit(i32::from(first.exit_status()));
            }
            if let Some(second) = signals.forever().next() {
                let second = Interruption::by_signal(second);
                warn(&format!("{second} again: exiting at once"));
                std::process::exit(i32::from(second.exit_status()));
            }
        })?;
    Ok(token)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_keeps_the_first_reason_for_all_its_clones() {
        let token = CancelToken::new();
        let worker = token.clone();
        assert_eq!(worker.interruption(), None);
        token.cancel(Interruption::by_signal(SIGTERM));
        token.cancel(Interruption::by_signal(SIGINT));
        assert_eq!(
            worker.interruption(),
            Some(Interruption::by_signal(SIGTERM))
        );
        assert!(worker.is_cancelled());
    }

    #[test]
    fn exit_status_follows_the_shell_convention() {
        assert_eq!(Interruption::by_signal(SIGINT).exit_status(), 130);
        assert_eq!(Interruption::by_signal(SIGTERM).exit_status(), 143);
        assert_eq!(
            Interruption::by_signal(SIGTERM).to_string(),
            "interrupted by SIGTERM"
        );
    }
}
