//! A render against its own traversals, trace-only: how much of the trace speed a full render with shading keeps
//! (issue 8: at least 60%), on the very rays the render traced.
//!
//! [`Renderer::record_traversals`] renders once and keeps every batch the traverse stage got: its rays, its
//! packets and its answers. [`TraceOnly`] lays those batches out again as the render's SoA streams, in one arena,
//! before any clock starts (so the trace-only side leaves out recording, copying, loading and tree building), and
//! [`TraceOnly::trace`] sends them through the traverse stage's own calls ([`traverse::closest_all`],
//! [`traverse::occluded_all`]), with the same kernel and tests ([`RenderOptions::traversal`]) and the same packets,
//! on the calling thread. [`compare`] first checks, untimed, that the replay answers every ray of every batch
//! exactly as the render did ([`TraceOnly::check`]: `t` bit for bit and the triangle for closest hits, the
//! occlusion for shadow rays), then times both sides, interleaved, each replay also checked against the render's
//! hit count; it refuses to report on any difference.

use std::time::Instant;

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use serde::Serialize;

use crate::bench::BenchClock;
use crate::error::{Error, Result};
use crate::policy::AssemblyPolicy;
use crate::ray::Hit;
use crate::render::{RenderOptions, Renderer, TracedAnswers, TracedBatch};
use crate::stats::{median, BounceStats};
use crate::stream::{HitStream, Packet, RayStream, RayType};
use crate::traverse::{self, Traversal};

/// A render's traced batches as SoA streams in an arena, ready to be traced again, with the render's answers.
pub struct TraceOnly<'a> {
    batches: Vec<ReplayBatch<'a>>,
    rays: u64,
}

/// One traced batch laid out again: its type, rays, packets and what the render answered for it.
struct ReplayBatch<'a> {
    kind: RayType,
    rays: RayStream<'a>,
    packets: BVec<'a, Packet>,
    answers: TracedAnswers,
}

impl<'a> TraceOnly<'a> {
    /// Lays `batches` out in `arena`, consuming them (each copy of the rays is freed once laid out).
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
                ReplayBatch { kind: b.kind, rays: stream, packets, answers: b.answers }
            })
            .collect();
        TraceOnly { batches, rays }
    }

    /// Rays in all the batches.
    pub fn rays(&self) -> u64 {
        self.rays
    }

    /// Traces every batch as the render did (closest hits, or occlusion for shadow types, with the moving
    /// triangles' part when the renderer has some), on this thread; returns the hits found (closest hits that
    /// hit, occluded shadow rays), which the render's statistics count alike. `scratch` holds the answers.
    pub fn trace(&self, renderer: &Renderer, how: Traversal, scratch: &Bump) -> u64 {
        let mut stats = BounceStats::default();
        self.each_traced(renderer, how, scratch, &mut stats, |_, _, _| ());
        stats.hits
    }

    /// Traces every batch as [`TraceOnly::trace`] does and compares every answer with the render's: for closest
    /// hits the distance bit for bit and the triangle, for shadow rays the occlusion.
    ///
    /// # Errors
    /// [`Error::Setting`] naming the first difference: the batch (its index in the record and its ray type), the
    /// ray (its index in the batch and its pixel), and both answers.
    pub fn check(&self, renderer: &Renderer, how: Traversal, scratch: &Bump) -> Result<()> {
        let mut first = None;
        self.each_traced(renderer, how, scratch, &mut BounceStats::default(), |index, batch, replayed| {
            if first.is_none() {
                first = difference(batch, replayed).map(|(i, render, replay)| {
                    let (kind, pixel) = (batch.kind.name(), batch.rays.pixel()[i]);
                    format!(
                        "the replay differs from the render in batch {index} ({kind} rays), ray {i} (pixel {pixel}): \
                         the render answered {render}, the replay {replay}"
                    )
                });
            }
        });
        first.map_or(Ok(()), |msg| Err(Error::Setting(msg)))
    }

    /// Traces every batch through the traverse stage's calls and hands each batch, with its index and the
    /// replay's answers, to `seen`.
    fn each_traced(
        &self,
        renderer: &Renderer,
        how: Traversal,
        scratch: &Bump,
        stats: &mut BounceStats,
        mut seen: impl FnMut(usize, &ReplayBatch<'a>, Answered<'_>),
    ) {
        let largest = self.batches.iter().map(|b| b.rays.len()).max().unwrap_or(0);
        let mut hits = HitStream::with_capacity_in(largest, scratch);
        let mut occluded = BVec::with_capacity_in(largest, scratch);
        let (bvh, motion) = (renderer.bvh(), renderer.motion());
        for (index, b) in self.batches.iter().enumerate() {
            if b.kind.is_shadow() {
                traverse::occluded_all::<false>(bvh, motion, how, &b.rays, &b.packets, &mut occluded, stats);
                seen(index, b, Answered::Occluded(&occluded));
            } else {
                traverse::closest_all::<false>(bvh, motion, how, &b.rays, &b.packets, &mut hits, stats);
                seen(index, b, Answered::Closest(&hits));
            }
        }
    }
}

/// The replay's answers for one batch, borrowed from its scratch.
enum Answered<'s> {
    Closest(&'s HitStream<'s>),
    Occluded(&'s [bool]),
}

/// The first ray of `batch` whose replayed answer differs from the render's, with both answers as text.
fn difference(batch: &ReplayBatch<'_>, replayed: Answered<'_>) -> Option<(usize, String, String)> {
    let hit = |h: Hit| match h.prim {
        Hit::MISS => format!("a miss (t {})", h.t),
        prim => format!("t {} ({:#010x}), triangle {prim}", h.t, h.t.to_bits()),
    };
    let n = batch.rays.len();
    match (&batch.answers, replayed) {
        (TracedAnswers::Closest(render), Answered::Closest(replay)) => {
            let at = |i: usize| Hit { t: replay.t[i], prim: replay.prim[i] };
            if render.len() != n || replay.t.len() != n {
                return Some((0, format!("{} answers", render.len()), format!("{} answers", replay.t.len())));
            }
            (0..n)
                .find(|&i| (render[i].t.to_bits(), render[i].prim) != (at(i).t.to_bits(), at(i).prim))
                .map(|i| (i, hit(render[i]), hit(at(i))))
        }
        (TracedAnswers::Occluded(render), Answered::Occluded(replay)) => {
            if render.len() != n || replay.len() != n {
                return Some((0, format!("{} answers", render.len()), format!("{} answers", replay.len())));
            }
            let word = |o: bool| if o { "occluded" } else { "unoccluded" }.to_string();
            (0..n).find(|&i| render[i] != replay[i]).map(|i| (i, word(render[i]), word(replay[i])))
        }
        (TracedAnswers::Closest(_), _) => Some((0, "closest hits".into(), "occlusion".into())),
        (TracedAnswers::Occluded(_), _) => Some((0, "occlusion".into(), "closest hits".into())),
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
/// Whatever the render refuses; [`Error::Setting`] when the clock cannot be read, the replay's ray count differs
/// from the render's, any replayed answer differs from the render's ([`TraceOnly::check`], before the timed
/// rounds), or a timed replay finds another number of hits.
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
    replay.check(renderer, how, &scratch)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Policy;

    fn recorded() -> (Renderer, RenderOptions, Vec<TracedBatch>) {
        let mut scene = crate::scene::default_scene();
        (scene.image.width, scene.image.height) = (48, 32);
        let renderer = Renderer::new(&scene).unwrap();
        let options = RenderOptions { threads: 1, ..RenderOptions::default() };
        let (_, batches) = renderer.record_traversals(&Policy::RayType, &options).unwrap();
        (renderer, options, batches)
    }

    /// The replay answers every recorded ray as the render did, on every kernel; and the check refuses a
    /// single changed answer of either kind (a distance one ulp off, another triangle, a flipped occlusion),
    /// naming the batch and the ray.
    #[test]
    fn the_replay_check_compares_every_answer_and_names_the_first_difference() {
        let (renderer, options, batches) = recorded();
        assert!(batches.iter().any(|b| b.kind.is_shadow()) && batches.iter().any(|b| !b.kind.is_shadow()));
        for kernel in crate::traverse::Kernel::ALL.into_iter().filter(|&k| k != crate::traverse::Kernel::Auto) {
            let how = Traversal { kernel, ..options.traversal(&Policy::RayType) };
            let arena = Bump::new();
            TraceOnly::new_in(batches.clone(), &arena).check(&renderer, how, &Bump::new()).unwrap();
        }
        let how = options.traversal(&Policy::RayType);
        let closest = batches
            .iter()
            .position(|b| matches!(&b.answers, TracedAnswers::Closest(h) if h.iter().any(Hit::is_hit)))
            .unwrap();
        let shadow = batches.iter().position(|b| b.kind.is_shadow()).unwrap();
        let tampered = |edit: &dyn Fn(&mut TracedAnswers) -> usize, batch: usize| {
            let mut changed = batches.clone();
            let ray = edit(&mut changed[batch].answers);
            let arena = Bump::new();
            let err = TraceOnly::new_in(changed, &arena).check(&renderer, how, &Bump::new()).unwrap_err().to_string();
            let pixel = batches[batch].rays[ray].pixel;
            assert!(
                err.contains(&format!("batch {batch} (")) && err.contains(&format!("ray {ray} (pixel {pixel})")),
                "{err}"
            );
        };
        let first_hit = |a: &mut TracedAnswers| match a {
            TracedAnswers::Closest(h) => h.iter().position(Hit::is_hit).unwrap(),
            TracedAnswers::Occluded(_) => unreachable!(),
        };
        tampered(
            &|a| {
                let i = first_hit(a);
                if let TracedAnswers::Closest(h) = a {
                    h[i].t = f32::from_bits(h[i].t.to_bits() + 1);
                }
                i
            },
            closest,
        );
        tampered(
            &|a| {
                let i = first_hit(a);
                if let TracedAnswers::Closest(h) = a {
                    h[i].prim ^= 1;
                }
                i
            },
            closest,
        );
        tampered(
            &|a| {
                if let TracedAnswers::Occluded(o) = a {
                    o[3] = !o[3];
                }
                3
            },
            shadow,
        );
    }

    /// `compare` runs the check: a render and its replay agree on the embedded scene, and its counts are the
    /// render's.
    #[test]
    fn compare_reports_on_a_replay_that_agrees() {
        let (renderer, options, _) = recorded();
        let c = compare(&renderer, &Policy::RayType, &options, 1, BenchClock::Wall).unwrap();
        let out = renderer.render(&Policy::RayType, &options).unwrap();
        assert_eq!(c.rays, out.stats.total_rays());
        assert_eq!(c.hits, out.stats.by_type().iter().map(|b| b.hits).sum::<u64>());
    }
}
