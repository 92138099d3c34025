//! raystream: a data-oriented ray-stream engine for Whitted and distribution ray tracing.
//!
//! (Overview written at the end of the first milestone.)

pub mod bvh;
pub mod error;
pub mod output;
pub mod ray;
pub mod scene;
pub mod trace;

pub use error::{Error, Result};
