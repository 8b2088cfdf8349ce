//! The runs behind the CLI's commands.

pub mod closed_loop;
pub mod dyno;
pub mod simulate;
pub mod transmissibility;
pub mod tune;
