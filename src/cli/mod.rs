//! Subcommands, one module each.

pub mod accuracy;
pub mod render;
pub mod trace;
