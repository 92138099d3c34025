//! Subcommands, one module each.

pub mod accuracy;
pub mod bench;
pub mod render;
pub mod trace;
