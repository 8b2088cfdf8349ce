//! Emulated time: the CPU's cycle count, one cycle per executed instruction at 168 MHz.

/// A count of CPU cycles since power-on.
pub type Cycles = u64;

/// The core clock the emulated time runs at [Hz].
pub const CPU_HZ: u64 = 168_000_000;

/// Emulated time of `cycles` [ns].
pub fn to_ns(cycles: Cycles) -> u64 {
    (u128::from(cycles) * 1_000_000_000 / u128::from(CPU_HZ)) as u64
}

/// Cycles in `ns` nanoseconds (rounded down).
pub fn from_ns(ns: u64) -> Cycles {
    (u128::from(ns) * u128::from(CPU_HZ) / 1_000_000_000) as Cycles
}

/// Cycles in `ms` milliseconds.
pub fn from_ms(ms: u64) -> Cycles {
    ms.saturating_mul(CPU_HZ / 1000)
}
