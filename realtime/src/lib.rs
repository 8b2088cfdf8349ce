//! Real-time grade loops on Linux, for `damper-host` and `damper-node` on a PREEMPT_RT PC
//! (the settings a rig engineer reaches for first, as with `cyclictest`):
//!
//! - [`options`]: [`RealTimeOptions`], the command-line options both binaries flatten
//!   (`--sched-fifo`, `--cpu`, `--mlockall`, `--prefault-stack-kib`).
//! - [`apply`](mod@apply): [`apply()`] puts them in force for the calling thread and process and
//!   says what is in force ([`AppliedRealTime`]) or, in one line, why it cannot
//!   ([`RealTimeError`]).
//! - [`helper_thread`]: [`leave_real_time`], for the loggers and writers a loop thread starts:
//!   they go back to the ordinary policy and the process's CPUs.
//! - [`clock`]: [`DeadlineClock`], absolute deadlines t0 + k·T on `CLOCK_MONOTONIC` slept to with
//!   `clock_nanosleep(TIMER_ABSTIME)`, also as [`std::time::Instant`]s.
//! - [`tick`]: [`TickTimer`], a periodic `timerfd` with absolute expirations that counts the
//!   ticks it missed.
//! - [`waiter`]: [`Waiter`], sleeps until a file descriptor (e.g. a CAN socket) is readable or
//!   the next tick is due, whichever comes first.
//!
//! Nothing in the per-cycle calls allocates or formats; only errors do.

pub mod apply;
pub mod clock;
pub mod helper_thread;
pub mod options;
pub mod tick;
pub mod waiter;

pub use apply::{apply, disable_transparent_huge_pages, AppliedRealTime, RealTimeError};
pub use clock::{DeadlineClock, Wake};
pub use helper_thread::{become_idle_priority, leave_real_time};
pub use options::RealTimeOptions;
pub use tick::TickTimer;
pub use waiter::{Readiness, Waiter};

/// The errno type of the system calls (re-exported from `nix`).
pub use nix::errno::Errno;
