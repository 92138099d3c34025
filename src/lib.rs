//! raystream: a data-oriented ray-stream engine for Whitted and distribution ray tracing.
//!
//! (Overview written at the end of the first milestone.)

pub mod bvh;
pub mod error;
pub mod film;
pub mod generate;
pub mod output;
pub mod policy;
pub mod queue;
pub mod ray;
pub mod render;
pub mod rng;
pub mod scene;
pub mod shade;
pub mod spawn;
pub mod stats;
pub mod stream;
pub mod traverse;

pub use error::{Error, Result};
