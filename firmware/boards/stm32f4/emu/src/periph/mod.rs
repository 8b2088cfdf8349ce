//! The STM32F405's peripherals the board binary touches, each a register model after RM0090
//! with its documented reset values. A register a model does not implement is an
//! [`Unmodelled`] access: the emulator stops on it instead of returning a silent zero.

pub mod flash;
pub mod gpio;
pub mod iwdg;
pub mod pwr;
pub mod rcc;
pub mod scs;
pub mod timer;

/// An access to a register offset that the peripheral's model does not implement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unmodelled;

/// Result of a register access.
pub type Access<T> = Result<T, Unmodelled>;
