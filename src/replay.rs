//! A render against its own traversals, trace-only: how much of the trace speed a full render with shading keeps
//! (issue 8: at least 60%), on the very rays the render traced.
//!
//! [`Renderer::record_traversals`] renders once and keeps every batch the traverse stage got: its rays and its
//! packets. [`TraceOnly`] lays those batches out again as the render's SoA streams, in one arena, before any clock
//! starts (so the trace-only side leaves out recording, copying, loading and tree building), and
//! [`TraceOnly::trace`] sends them through the same traverse stage calls ([`traverse::closest`],
//! [`traverse::occluded`]), with the same kernel and tests ([`RenderOptions::traversal`]) and the same packets, on
//! the calling thread. [`compare`] times both sides, interleaved, and checks that the trace-only side traces as
//! many rays and finds as many hits as the render counted (a count check: the answers themselves are not compared).

use std::time::Instant;

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use serde::Serialize;

use crate::bench::BenchClock;
use crate::error::{Error, Result};
use crate::policy::AssemblyPolicy;
use crate::render::{RenderOptions, Renderer, TracedBatch};
use crate::stats::{median, BounceStats};
use crate::stream::{HitStream, Packet, RayStream, RayType};
use crate::traverse::{self, Traversal};

/// A render's traced batches as SoA streams in an arena, ready to be traced again.
pub struct TraceOnly<'a> {
    batches: Vec<(RayType, RayStream<'a>, BVec<'a, Packet>)>,
    rays: u64,
}

impl<'a> TraceOnly<'a> {
    /// Lays `batches` out in `arena`, consuming them (each copy is freed once laid out).
    pub fn new_in(batches: Vec<TracedBatch>, arena: &'a Bump) -> TraceOnly<'a> {
        let mut rays = 0;
        let batches = batches
            .into_iter()
            .map(|b| {
                let mut stream = RayStream::with_capacity_in(b.rays.len(), arena);
                b.rays.iter().for_each(|&r| stream.push(r));
                let mut packets = BVec::with_capacity_in(b.packets.len(), arena);
                packets.extend_from_slice(&b.packets);
                rays += b.rays.len() as u64;
                (b.kind, stream, packets)
            })
            .collect();
        TraceOnly { batches, rays }
    }

    /// Rays in all the batches.
    pub fn rays(&self) -> u64 {
        self.rays
    }

    /// Traces every batch as the render did (closest hits, or occlusion for shadow types, and the moving
    /// triangles' part when the renderer has some), on this thread; returns the hits found (closest hits that
    /// hit, occluded shadow rays), which the render's statistics count alike. `scratch` holds the answers.
    pub fn trace(&self, renderer: &Renderer, how: Traversal, scratch: &Bump) -> u64 {
        let largest = self.batches.iter().map(|(_, s, _)| s.len()).max().unwrap_or(0);
        let mut hits = HitStream::with_capacity_in(largest, scratch);
        let mut occluded = BVec::with_capacity_in(largest, scratch);
        let mut stats = BounceStats::default();
        let (bvh, motion) = (renderer.bvh(), renderer.motion());
        for (kind, rays, packets) in &self.batches {
            if kind.is_shadow() {
                traverse::occluded::<false>(bvh, how, rays, packets, &mut occluded, &mut stats);
                if let Some(m) = motion {
                    traverse::occluded_moving::<false>(m, how, rays, &mut occluded, &mut stats);
                }
            } else {
                traverse::closest::<false>(bvh, how, rays, packets, &mut hits, &mut stats);
                if let Some(m) = motion {
                    traverse::closest_moving::<false>(m, how, rays, &mut hits, &mut stats);
                }
            }
        }
        stats.hits
    }
}

/// One render against its trace-only replay ([`compare`]).
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The kernel that ran on both sides, with its SIMD path (`hybrid/avx512`).
    pub kernel: String,
    /// Rays traced (the same on both sides).
    pub rays: u64,
    /// Hits found (the same on both sides: checked).
    pub hits: u64,
    /// Median seconds of the full render on the bench clock.
    pub render_seconds: f64,
    /// Median seconds of the trace-only replay on the bench clock.
    pub trace_seconds: f64,
    /// Every render's seconds, in round order.
    pub render_runs: Vec<f64>,
    /// Every replay's seconds, in round order.
    pub trace_runs: Vec<f64>,
}

impl Comparison {
    /// The render's speed, Mrays/s.
    pub fn render_mrays(&self) -> f64 {
        self.rays as f64 / self.render_seconds.max(1e-12) / 1e6
    }

    /// The trace-only speed, Mrays/s.
    pub fn trace_mrays(&self) -> f64 {
        self.rays as f64 / self.trace_seconds.max(1e-12) / 1e6
    }

    /// The share of the trace-only speed the render keeps (issue 8's target: at least 0.60).
    pub fn kept(&self) -> f64 {
        self.trace_seconds / self.render_seconds.max(1e-12)
    }
}

/// Times `reps` renders of `renderer` with `policy` and `options` against `reps` trace-only replays of the
/// batches one recording render traced, interleaved (render, replay, render, ...), on `clock`; medians.
/// `options.threads` should be 1: the replay runs on the calling thread.
///
/// # Errors
/// Whatever the render refuses; [`Error::Setting`] when the clock cannot be read or the replay's ray or hit count
/// differs from the render's (then it did not trace the same rays).
pub fn compare<P: AssemblyPolicy>(
    renderer: &Renderer,
    policy: &P,
    options: &RenderOptions,
    reps: usize,
    clock: BenchClock,
) -> Result<Comparison> {
    let how = options.traversal(policy);
    if how.kernel.uses_wide_tree() {
        renderer.bvh().wide();
    }
    let (recorded, batches) = renderer.record_traversals(policy, options)?;
    let arena = Bump::new();
    let replay = TraceOnly::new_in(batches, &arena);
    let (rays, hits) = (recorded.stats.total_rays(), recorded.stats.by_type().iter().map(|b| b.hits).sum::<u64>());
    if replay.rays() != rays {
        return Err(Error::Setting(format!("the replay holds {} rays, the render traced {rays}", replay.rays())));
    }
    let scratch = Bump::new();
    let (mut render_runs, mut trace_runs) = (Vec::with_capacity(reps), Vec::with_capacity(reps));
    for _ in 0..reps.max(1) {
        render_runs.push(clock.seconds(&renderer.render(policy, options)?)?);
        let (cpu, start) = (crate::cputime::thread(), Instant::now());
        let found = replay.trace(renderer, how, &scratch);
        let wall = start.elapsed();
        if found != hits {
            return Err(Error::Setting(format!("the replay found {found} hits, the render {hits}")));
        }
        trace_runs.push(match clock {
            BenchClock::Wall => wall.as_secs_f64(),
            BenchClock::Cpu => crate::cputime::since(cpu, crate::cputime::thread())
                .ok_or_else(|| Error::Setting("this system does not tell a thread's CPU time".into()))?
                .as_secs_f64(),
        });
    }
    Ok(Comparison {
        kernel: how.kernel.label(renderer.bvh().isa()),
        rays,
        hits,
        render_seconds: median(&render_runs).expect("at least one round"),
        trace_seconds: median(&trace_runs).expect("at least one round"),
        render_runs,
        trace_runs,
    })
}
