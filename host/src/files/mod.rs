//! How the host opens files: every input as a regular file within a size cap, never blocking
//! ([`input`]); every output without following a symbolic link, whole files replaced in one
//! rename ([`output`]).

pub mod a2l;
pub mod input;
pub mod output;
