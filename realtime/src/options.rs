//! The real-time command-line options shared by `damper-host` and `damper-node`.

/// Stack prefaulted by default when `--mlockall` is given without `--prefault-stack-kib`.
pub const DEFAULT_PREFAULT_STACK_KIB: u32 = 256;

/// Real-time settings of a process; flatten into a binary's arguments with
/// `#[command(flatten)]`. All are off by default: the process then runs as an ordinary one.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
#[command(next_help_heading = "Real time")]
pub struct RealTimeOptions {
    /// Run the cycle under SCHED_FIFO at this priority, 1 (lowest) to 99 (highest); 50 to 80
    /// is usual on a PREEMPT_RT PC. Needs root, CAP_SYS_NICE or an rtprio limit
    /// (ulimit -r) [default: the ordinary policy].
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub sched_fifo: Option<u8>,
    /// Pin the process to this one CPU (numbered from 0), e.g. one kept free of other work
    /// with isolcpus= [default: not pinned].
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Lock all current and future memory in RAM (mlockall MCL_CURRENT | MCL_FUTURE) so that
    /// the cycle never waits for a page to be brought in. Needs root, CAP_IPC_LOCK or a large
    /// enough memlock limit (ulimit -l).
    #[arg(long)]
    pub mlockall: bool,
    /// Touch this much stack once at start so that the cycle never faults on a fresh stack
    /// page (rounded up to 4 KiB) [default: 256 with --mlockall, else 0].
    #[arg(long, value_name = "KIB", value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub prefault_stack_kib: Option<u32>,
}

impl RealTimeOptions {
    /// The stack to prefault, in KiB: the option, else its default.
    pub fn stack_to_prefault_kib(&self) -> u32 {
        self.prefault_stack_kib.unwrap_or(if self.mlockall {
            DEFAULT_PREFAULT_STACK_KIB
        } else {
            0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        realtime: RealTimeOptions,
    }

    fn parse(args: &[&str]) -> Result<RealTimeOptions, clap::Error> {
        Cli::try_parse_from(std::iter::once("test").chain(args.iter().copied())).map(|c| c.realtime)
    }

    #[test]
    fn all_off_by_default() {
        let options = parse(&[]).unwrap();
        assert_eq!(options, RealTimeOptions::default());
        assert_eq!(options.stack_to_prefault_kib(), 0);
    }

    #[test]
    fn parses_every_option() {
        let options = parse(&["--sched-fifo", "50", "--cpu", "1", "--mlockall"]).unwrap();
        assert_eq!(options.sched_fifo, Some(50));
        assert_eq!(options.cpu, Some(1));
        assert!(options.mlockall);
        assert_eq!(options.stack_to_prefault_kib(), DEFAULT_PREFAULT_STACK_KIB);
        let options = parse(&["--mlockall", "--prefault-stack-kib", "64"]).unwrap();
        assert_eq!(options.stack_to_prefault_kib(), 64);
    }

    #[test]
    fn rejects_priorities_out_of_range() {
        assert!(parse(&["--sched-fifo", "0"]).is_err());
        assert!(parse(&["--sched-fifo", "100"]).is_err());
        assert!(parse(&["--prefault-stack-kib", "5000"]).is_err());
    }
}
