//! Subcommands, one module each.

pub mod bench;
pub mod render;
pub mod trace;
