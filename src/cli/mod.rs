//! Subcommands, one module each.

pub mod render;
pub mod trace;
