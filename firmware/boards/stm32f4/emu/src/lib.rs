//! An emulated STM32F405 that runs the flashed board binary (`firmware/boards/stm32f4`)
//! unchanged, its bxCAN a node on a SocketCAN interface or on an in-memory bus.
//!
//! Layers, bottom up (no module imports one above it):
//! - [`clock`]: emulated time in CPU cycles at 168 MHz;
//! - [`bxcan`]: the CAN controller as a pure register model (filters, mailboxes, FIFOs);
//! - [`periph`]: the other peripherals' register models (RCC, FLASH, PWR, GPIO, TIM, IWDG, SCS);
//! - [`peripherals`]: all of them at their addresses, with the cross-peripheral effects;
//! - [`events`]: the events log and the statistics;
//! - [`exceptions`] and [`machine`]: the Unicorn CPU, exception entry/return, the run loop;
//! - [`bus`]: SocketCAN and the in-memory bus; [`elf`]: loading the board ELF.
#![deny(missing_docs)]

pub mod bus;
pub mod bxcan;
pub mod clock;
pub mod elf;
pub mod events;
pub mod exceptions;
pub mod machine;
pub mod periph;
pub mod peripherals;
