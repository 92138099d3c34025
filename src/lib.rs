//! raystream: a data-oriented ray-stream engine for Whitted and distribution ray tracing.
//!
//! raystream reproduces Boulos et al., *Packet-based Whitted and Distribution Ray Tracing* (I3D 2007): every
//! bounce's rays are traced in packets, and how they are grouped into packets is an explicit, swappable
//! [assembly policy](policy::AssemblyPolicy).
//!
//! # Brief overview
//!
//! A [`Scene`](scene::Scene) (from [`scene::load_scene`], [`scene::default_scene`] or built in code) becomes a
//! [`Renderer`](render::Renderer), which builds the [`Bvh`](bvh::Bvh) once. [`Renderer::render`](render::Renderer::render)
//! then runs the pipeline, one module per stage:
//!
//! 1. [`generate`] lays out camera rays of a tile in `WxH` pixel blocks, as a structure-of-arrays
//!    [`RayStream`](stream::RayStream) in the tile's bumpalo arena;
//! 2. [`traverse`] sends each packet through the BVH (the packet kernel, or the single-ray kernel for packets of
//!    one), giving a [`HitStream`](stream::HitStream);
//! 3. [`shade`] groups hits by material and computes light weights, Fresnel splits and escaping radiance into the
//!    [`film`];
//! 4. [`spawn`] prunes the ray tree (max depth, attenuation cutoff) and pushes shadow, reflection and refraction rays
//!    into the per-depth [`queue`]s.
//!
//! The [`render`] loop drains the queues deepest first; the [`policy`] cuts each batch into packets
//! ([`RayTypePolicy`](policy::RayTypePolicy), [`RunsPolicy`](policy::RunsPolicy),
//! [`SinglePolicy`](policy::SinglePolicy), or one of your own). The image is the same, bit for bit, whatever the
//! policy, packet size or thread count. [`trace`] traces a caller's own rays; [`output`] writes EXR and PNG; [`split`] renders and merges parts of a render
//! exactly, for farms.
//!
//! Two measurements sit on top of the pipeline: [`bench`](mod@bench) sweeps policies and packet sizes, [`accuracy`] sweeps the
//! accuracy knobs against a reference render. Both return data (with [`stats::Stats`] per render); the `raystream`
//! binary writes their reports (Markdown, CSV, SVG, the machine's description). [`rng`] holds the keyed sample
//! hash and [`rng::Pcg32`], the one sequential generator of the tests, benches and examples.
//!
//! # Example
//!
//! Render the embedded default scene at a small size and write a linear EXR:
//!
//! ```
//! use raystream::policy::Policy;
//! use raystream::render::{RenderOptions, Renderer};
//!
//! let mut scene = raystream::scene::default_scene();
//! scene.image.width = 64;
//! scene.image.height = 48;
//! let renderer = Renderer::new(&scene)?;
//! let out = renderer.render(&Policy::RayType, &RenderOptions::default())?;
//! assert!(out.stats.total_rays() > 64 * 48);
//!
//! let path = std::env::temp_dir().join("raystream-doc-example.exr");
//! raystream::output::write_image(&path, out.image.width, out.image.height, &out.image.rgb)?;
//! # std::fs::remove_file(&path).ok();
//! # Ok::<(), raystream::Error>(())
//! ```

#![warn(missing_docs)]
// `unsafe` lives in one module, `simd`, where every block says why it is sound; nowhere else.
#![deny(unsafe_code)]

pub mod accuracy;
pub mod bench;
pub mod bsdf;
pub mod bvh;
pub mod cputime;
pub mod error;
pub mod film;
pub mod generate;
pub mod light;
pub mod output;
pub mod plan;
pub mod policy;
pub mod queue;
pub mod ray;
pub mod render;
pub mod replay;
pub mod rng;
pub mod scene;
pub mod shade;
// The SIMD paths wrap `std::arch` intrinsics and call `#[target_feature]` entry points, which needs `unsafe`;
// each block states its safety argument (a detected ISA token), see the module docs.
#[allow(unsafe_code)]
pub mod simd;
pub mod spawn;
pub mod split;
pub mod stats;
pub mod stream;
pub mod trace;
pub mod traverse;

pub use error::{Error, Result};
