//! What the report and run-record tests share: the binary, and a run that is sure to be
//! degraded.

mod binary;

pub use binary::damper_host;

/// `run` in real time over the loopback at 100 kHz, far past what the loop keeps up with:
/// late Force frames, a degraded run (holding forces never aborts it); `--out` and any
/// damper choice are the caller's.
pub const DEGRADED_RUN: [&str; 10] = [
    "run",
    "--bus",
    "loopback",
    "--rate",
    "100000",
    "--ignore-budget",
    "--max-held-steps",
    "1000000",
    "--duration",
    "0.02",
];
