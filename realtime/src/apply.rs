//! Putting [`RealTimeOptions`] in force, and saying what is in force or why it cannot be.

use std::fmt;
use std::sync::OnceLock;

use nix::errno::Errno;
use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
use nix::sys::mman::{mlockall, MlockAllFlags};
use nix::sys::prctl;
use nix::unistd::Pid;
use serde::Serialize;
use thread_priority::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
    ThreadPriorityValue, ThreadSchedulePolicy,
};

use crate::options::RealTimeOptions;

/// How the loops of this crate keep time, whatever the options.
pub const CLOCK: &str = "CLOCK_MONOTONIC, absolute deadlines (clock_nanosleep TIMER_ABSTIME)";

/// Timer slack [ns] set for the calling thread whatever the options: Linux lets an ordinary
/// thread's timers fire up to 50 us late by default (to batch wake-ups), which would add up
/// to 50 us to every absolute deadline (measured: 54 us wake-up lateness in the VM).
pub const TIMER_SLACK_NS: u64 = 1;

/// What [`apply`] put in force.
///
/// Its `Display` is one line of "name value" word pairs, e.g.
/// `sched_fifo 50 cpu 1 mlocked 1 stack_prefault_kib 256 timer_slack_ns 1 thp_disabled 1`, with `-` for an option not in
/// force: fit for appending to a summary line that is parsed by words.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct AppliedRealTime {
    /// The clock and sleeping method of the periodic loops ([`CLOCK`]).
    pub clock: &'static str,
    /// The SCHED_FIFO priority of the calling thread, or `None` for the ordinary policy.
    pub sched_fifo_priority: Option<u8>,
    /// The one CPU the calling thread is pinned to, or `None` if unpinned.
    pub cpu: Option<usize>,
    /// Whether all current and future memory is locked (mlockall).
    pub memory_locked: bool,
    /// How much stack was touched once at start, in KiB.
    pub stack_prefaulted_kib: u32,
    /// The calling thread's timer slack [ns] ([`TIMER_SLACK_NS`]), `None` if the kernel
    /// refused it (the default 50 us then applies).
    pub timer_slack_ns: Option<u64>,
    /// Whether transparent huge pages are off for this process (prctl PR_SET_THP_DISABLE),
    /// false if the kernel refused (no THP support, or a sandbox).
    pub transparent_huge_pages_disabled: bool,
}

impl fmt::Display for AppliedRealTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.sched_fifo_priority {
            Some(priority) => write!(f, "sched_fifo {priority}")?,
            None => f.write_str("sched_fifo -")?,
        }
        match self.cpu {
            Some(cpu) => write!(f, " cpu {cpu}")?,
            None => f.write_str(" cpu -")?,
        }
        write!(
            f,
            " mlocked {} stack_prefault_kib {}",
            u8::from(self.memory_locked),
            self.stack_prefaulted_kib
        )?;
        match self.timer_slack_ns {
            Some(ns) => write!(f, " timer_slack_ns {ns}")?,
            None => f.write_str(" timer_slack_ns -")?,
        }
        write!(
            f,
            " thp_disabled {}",
            u8::from(self.transparent_huge_pages_disabled)
        )
    }
}

/// An option that could not be put in force. Its `Display` is one line naming the option
/// and the cause, e.g. `--sched-fifo 80: not permitted (needs root or CAP_SYS_NICE / an
/// rtprio limit)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RealTimeError {
    /// `--sched-fifo`: sched_setscheduler (pthread_setschedparam) failed.
    SchedFifo {
        /// The priority asked for.
        priority: u8,
        /// Why it failed.
        errno: Errno,
    },
    /// `--cpu`: sched_setaffinity failed.
    Cpu {
        /// The CPU asked for.
        cpu: usize,
        /// Why it failed (EINVAL: no such CPU, or not one this process may use).
        errno: Errno,
        /// The CPUs this process may use, as a list such as `0-1`.
        allowed: String,
    },
    /// `--mlockall`: mlockall failed.
    MemoryLock {
        /// Why it failed.
        errno: Errno,
    },
}

impl fmt::Display for RealTimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SchedFifo {
                priority,
                errno: Errno::EPERM,
            } => write!(
                f,
                "--sched-fifo {priority}: not permitted (needs root or CAP_SYS_NICE / an rtprio \
                 limit, ulimit -r; a container or a cgroup without real-time budget refuses it \
                 even to root)"
            ),
            Self::SchedFifo { priority, errno } => write!(f, "--sched-fifo {priority}: {errno}"),
            Self::Cpu {
                cpu,
                errno: Errno::EINVAL,
                allowed,
            } => write!(
                f,
                "--cpu {cpu}: no such CPU (this process may use CPUs {allowed})"
            ),
            Self::Cpu {
                cpu,
                errno: Errno::EPERM,
                ..
            } => write!(f, "--cpu {cpu}: not permitted (needs root or CAP_SYS_NICE)"),
            Self::Cpu { cpu, errno, .. } => write!(f, "--cpu {cpu}: {errno}"),
            Self::MemoryLock {
                errno: Errno::EPERM,
            } => f.write_str("--mlockall: not permitted (needs root or CAP_IPC_LOCK)"),
            Self::MemoryLock {
                errno: Errno::ENOMEM,
            } => f.write_str(
                "--mlockall: the locked-memory limit is too small (ulimit -l; root or \
                 CAP_IPC_LOCK lifts it)",
            ),
            Self::MemoryLock { errno } => write!(f, "--mlockall: {errno}"),
        }
    }
}

impl std::error::Error for RealTimeError {}

/// Turns transparent huge pages off for the whole calling process and the processes it starts
/// afterwards (prctl `PR_SET_THP_DISABLE`, inherited across fork and exec); [`apply()`] always
/// does it.
///
/// With THP on (Debian's default is "always"), the kernel's khugepaged collapses a process's
/// 4 KiB pages into a 2 MiB page in the background, holding the process's memory-map lock while
/// it copies 2 MiB, and every thread of the process that faults or maps memory meanwhile waits;
/// on a machine with one core, the copy also holds up every other process. In the VM's virtual
/// time a collapse in the host's own memory stalled its loop for 3.2-3.6 ms (10-26 late frames
/// in a 10 s run; the runs without a collapse had none), and one in the test harness's memory,
/// with one vCPU, for 1.5-2.0 ms. A huge-page fault likewise zeroes 2 MiB in one go.
pub fn disable_transparent_huge_pages() -> Result<(), Errno> {
    prctl::set_thp_disable(true)
}

/// Puts `options` in force: CPU affinity, then memory locking, then the stack prefault, then
/// SCHED_FIFO (last, so that the setup itself does not run at real-time priority). The
/// scheduling policy and the affinity are those of the calling thread (threads it starts
/// later inherit them); memory locking is for the whole process.
///
/// Stops at the first option that fails; the ones before it stay in force (a binary is
/// expected to print the error and exit).
pub fn apply(options: &RealTimeOptions) -> Result<AppliedRealTime, RealTimeError> {
    if let Some(cpu) = options.cpu {
        if let Ok(cpus) = sched_getaffinity(Pid::from_raw(0)) {
            let _ = CPUS_BEFORE_APPLY.set(cpus);
        }
        pin_to_cpu(cpu).map_err(|errno| RealTimeError::Cpu {
            cpu,
            errno,
            allowed: allowed_cpus(),
        })?;
    }
    if options.mlockall {
        mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE)
            .map_err(|errno| RealTimeError::MemoryLock { errno })?;
    }
    let stack_prefaulted_kib = options.stack_to_prefault_kib();
    prefault_stack(stack_prefaulted_kib);
    if let Some(priority) = options.sched_fifo {
        set_sched_fifo(priority).map_err(|errno| RealTimeError::SchedFifo { priority, errno })?;
    }
    // Not an option: a refusal (no kernel does, but a sandbox might) is recorded, not fatal.
    let timer_slack_ns = prctl::set_timerslack(TIMER_SLACK_NS)
        .ok()
        .map(|()| TIMER_SLACK_NS);
    // Not an option either (see disable_transparent_huge_pages).
    let transparent_huge_pages_disabled = disable_transparent_huge_pages().is_ok();
    Ok(AppliedRealTime {
        transparent_huge_pages_disabled,
        timer_slack_ns,
        clock: CLOCK,
        sched_fifo_priority: options.sched_fifo,
        cpu: options.cpu,
        memory_locked: options.mlockall,
        stack_prefaulted_kib,
    })
}

/// The CPUs the process could use before the first [`apply`] that pinned a thread.
static CPUS_BEFORE_APPLY: OnceLock<CpuSet> = OnceLock::new();

/// The CPUs before the first pinning [`apply`], `None` if nothing was pinned.
pub(crate) fn cpus_before_apply() -> Option<CpuSet> {
    CPUS_BEFORE_APPLY.get().copied()
}

fn pin_to_cpu(cpu: usize) -> Result<(), Errno> {
    let mut set = CpuSet::new();
    set.set(cpu)?;
    sched_setaffinity(Pid::from_raw(0), &set)
}

/// The CPUs of the calling thread's affinity mask, as ranges: `0-3`, `0,2-3`.
fn allowed_cpus() -> String {
    let Ok(set) = sched_getaffinity(Pid::from_raw(0)) else {
        return "?".to_owned();
    };
    let allowed: Vec<usize> = (0..CpuSet::count())
        .filter(|&cpu| set.is_set(cpu).unwrap_or(false))
        .collect();
    let mut ranges: Vec<String> = Vec::new();
    let mut start = 0;
    while let Some(&first) = allowed.get(start) {
        let mut end = start;
        while allowed.get(end + 1) == Some(&(allowed.get(end).copied().unwrap_or(0) + 1)) {
            end += 1;
        }
        let last = allowed.get(end).copied().unwrap_or(first);
        ranges.push(if last == first {
            first.to_string()
        } else {
            format!("{first}-{last}")
        });
        start = end + 1;
    }
    ranges.join(",")
}

/// Sets SCHED_FIFO at `priority` for the calling thread (pthread_setschedparam: musl's
/// sched_setscheduler is a stub that fails with ENOSYS).
fn set_sched_fifo(priority: u8) -> Result<(), Errno> {
    let value = ThreadPriorityValue::try_from(priority).map_err(|_| Errno::EINVAL)?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| match e {
        thread_priority::Error::OS(code) => Errno::from_raw(code),
        _ => Errno::EINVAL,
    })
}

/// Touches `kib` KiB of stack (in 4 KiB frames) so that those pages are mapped (and locked,
/// after mlockall) before the cycle needs them.
fn prefault_stack(kib: u32) {
    const CHUNK_KIB: u32 = 4;
    #[inline(never)]
    fn touch(left_kib: u32) {
        let mut page = [0u8; 4096];
        std::hint::black_box(&mut page);
        if left_kib > CHUNK_KIB {
            touch(left_kib - CHUNK_KIB);
        }
        std::hint::black_box(&page);
    }
    if kib > 0 {
        touch(kib);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn applied(sched_fifo_priority: Option<u8>, cpu: Option<usize>) -> AppliedRealTime {
        AppliedRealTime {
            clock: CLOCK,
            sched_fifo_priority,
            cpu,
            memory_locked: cpu.is_some(),
            stack_prefaulted_kib: if cpu.is_some() { 256 } else { 0 },
            timer_slack_ns: cpu.map(|_| 1),
            transparent_huge_pages_disabled: cpu.is_some(),
        }
    }

    #[test]
    fn displays_as_word_pairs() {
        assert_eq!(
            applied(Some(50), Some(1)).to_string(),
            "sched_fifo 50 cpu 1 mlocked 1 stack_prefault_kib 256 timer_slack_ns 1 thp_disabled 1"
        );
        assert_eq!(
            applied(None, None).to_string(),
            "sched_fifo - cpu - mlocked 0 stack_prefault_kib 0 timer_slack_ns - thp_disabled 0"
        );
    }

    #[test]
    fn serializes_what_is_in_force() {
        let json = serde_json::to_value(applied(Some(50), Some(1))).unwrap();
        assert_eq!(
            json,
            serde_json::json!({
                "clock": CLOCK,
                "sched_fifo_priority": 50,
                "cpu": 1,
                "memory_locked": true,
                "stack_prefaulted_kib": 256,
                "timer_slack_ns": 1,
                "transparent_huge_pages_disabled": true,
            })
        );
        let json = serde_json::to_value(applied(None, None)).unwrap();
        assert!(json["sched_fifo_priority"].is_null() && json["cpu"].is_null());
    }

    #[test]
    fn errors_are_one_line_naming_the_option_and_the_cause() {
        let fifo = RealTimeError::SchedFifo {
            priority: 80,
            errno: Errno::EPERM,
        };
        assert!(fifo
            .to_string()
            .starts_with("--sched-fifo 80: not permitted (needs root or CAP_SYS_NICE"));
        let cpu = RealTimeError::Cpu {
            cpu: 7,
            errno: Errno::EINVAL,
            allowed: "0-1".to_owned(),
        };
        assert_eq!(
            cpu.to_string(),
            "--cpu 7: no such CPU (this process may use CPUs 0-1)"
        );
        let lock = RealTimeError::MemoryLock {
            errno: Errno::EPERM,
        };
        assert_eq!(
            lock.to_string(),
            "--mlockall: not permitted (needs root or CAP_IPC_LOCK)"
        );
        for e in [fifo, cpu, lock] {
            assert!(!e.to_string().contains('\n'));
        }
    }

    #[test]
    fn nothing_asked_nothing_applied() {
        let applied = apply(&RealTimeOptions::default()).unwrap();
        let expected = AppliedRealTime {
            timer_slack_ns: Some(TIMER_SLACK_NS),
            transparent_huge_pages_disabled: true,
            ..self::applied(None, None)
        };
        assert_eq!(applied, expected);
        // What the kernel says of this process, not what apply() recorded.
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        assert!(status.contains("THP_enabled:\t0"), "{status}");
    }

    #[test]
    fn a_cpu_that_does_not_exist_is_refused_in_one_line() {
        let options = RealTimeOptions {
            cpu: Some(CpuSet::count() + 1),
            ..RealTimeOptions::default()
        };
        let e = apply(&options).unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with(&format!("--cpu {}: no such CPU", CpuSet::count() + 1)),
            "{text}"
        );
        assert!(!allowed_cpus().is_empty() && !text.contains('?'), "{text}");
    }

    #[test]
    fn prefaulting_the_stack_returns() {
        prefault_stack(256);
        prefault_stack(1);
    }
}
