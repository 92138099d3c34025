//! Stage 4, spawn: turn shaded hits into shadow, reflection and refraction rays and queue them by type and depth,
//! each with its path key (its parent's, hashed with its slot: the light and light sample of a shadow ray, the
//! child number of a reflection or refraction).
//!
//! This is where the ray tree is pruned. A reflection or refraction ray is spawned only below `max_depth` and only
//! when its throughput reaches the attenuation cutoff in some channel. It is also where runs are numbered: consecutive
//! hits of one packet that share a material form a run, and every ray they spawn carries the run's key, which
//! [`crate::policy::RunsPolicy`] reads.

use bumpalo::collections::Vec as BVec;
use glam::Vec3;

use crate::queue::{QueueSet, RayQueue};
use crate::scene::TreeSettings;
use crate::shade::{Shaded, NO_MATERIAL};
use crate::stream::{Packet, RayRecord, RayStream, RayType};

/// Shadow rays end just short of the light, so that geometry at the light itself cannot occlude it.
pub const SHADOW_TFAR: f32 = 1.0 - 4.0 * f32::EPSILON;

/// Moves a hit point off its surface along the normal `n` (pointing to the side the new ray leaves on), by a
/// number of float ULPs rather than a fixed distance, so the offset scales with the magnitude of the coordinates
/// (Wächter & Binder, "A Fast and Robust Method for Avoiding Self-Intersection", Ray Tracing Gems 2019), for a hit
/// on a triangle whose largest corner coordinate magnitude is `extent`.
///
/// The chapter switches to a fixed offset (`2^-16` along the normal) within `1/32` of the origin, where ULPs of
/// the hit point become finer than its error. Those two constants are in scene units: on a triangle `1e-4` across
/// the fixed offset is 15% of the whole object, so contact shadows leak and thin glass loses its back face. The
/// hit point's error is proportional to its corners' magnitude (it is rebuilt from barycentrics), so for
/// triangles smaller than 1 both constants are scaled by `extent`; from 1 up the chapter's constants are kept
/// as they are (the chapter's own form is `extent = 1`), and its ULP branch is scale-free anyway.
///
/// The chapter moves each coordinate by its own number of ULPs, so its step is not along `n`: where coordinates
/// differ in magnitude it has a tangential part as large as the step. Near an edge that part carries the origin
/// across the plane of the neighbouring triangle, and the child hits that triangle from the wrong side at a tiny
/// `t`: a refracted ray entering a rotated box there was recorded as leaving it, corrupting its medium stack (one
/// hit in 200,000 in `scenes/glass_and_metal.toml`, each a bright or dark speckle). So the step is taken along
/// `n`, as long as the chapter's: at least as far from the plane, with no drift along it.
#[inline]
pub fn offset_origin_scaled(p: Vec3, n: Vec3, extent: f32) -> Vec3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    // A NaN extent falls back to the chapter's constants; a zero one (a triangle at the origin has no area) to the
    // smallest normal float, so the offset never vanishes.
    let s = if extent < 1.0 { extent.max(f32::MIN_POSITIVE) } else { 1.0 };
    let (origin, float_scale) = (ORIGIN * s, FLOAT_SCALE * s);
    let offset = |p: f32, n: f32| {
        if p.abs() < origin {
            p + float_scale * n
        } else {
            let ulps = (INT_SCALE * n) as i32;
            let bits = p.to_bits() as i32;
            f32::from_bits(if p < 0.0 { bits.wrapping_sub(ulps) } else { bits.wrapping_add(ulps) } as u32)
        }
    };
    let step = Vec3::new(offset(p.x, n.x), offset(p.y, n.y), offset(p.z, n.z)) - p;
    p + n * step.length()
}

/// Numbers the runs of a batch: `runs[i]` is the key of ray `i`'s run. A run ends at a packet boundary or where
/// the hit material changes; keys come from `next_run`, which the whole tile shares, so runs of different batches
/// never share a key.
pub fn number_runs(packets: &[Packet], shaded: &Shaded<'_>, next_run: &mut u32, runs: &mut BVec<'_, u32>) {
    runs.clear();
    runs.resize(shaded.len(), 0);
    let material = shaded.material();
    for packet in packets {
        let mut previous = None;
        for i in packet.range() {
            let m = material[i];
            if previous != Some(m) {
                *next_run = next_run.wrapping_add(1);
                previous = Some(m);
            }
            runs[i] = *next_run;
        }
    }
}

/// What limits a batch's children.
pub struct SpawnLimits<'s> {
    /// Depth and attenuation limits, and the branching factors.
    pub tree: &'s TreeSettings,
}

#[inline]
fn worth_tracing(weight: Vec3, cutoff: f32) -> bool {
    weight.is_finite() && weight.max_element() >= cutoff && weight.max_element() > 0.0
}

/// The slot of light sample `j` of light `l` among a hit's shadow rays: distinct for every pair, since `j` is below
/// [`crate::scene::MAX_BRANCHING`] (256).
#[inline]
fn shadow_slot(l: usize, j: u32) -> u32 {
    ((l as u32) << 8) | j
}

/// Spawns the shadow rays of light sample `j` of light `l` that [`crate::shade::shade_light`] left in `shaded`'s
/// light slot, into the `kind` shadow queue of `depth`, calling `flush_shadows` on it first when it lacks room for
/// all of them.
///
/// # Errors
/// The error `flush_shadows` returns; the rays are then not spawned.
#[allow(clippy::too_many_arguments)] // the stage's inputs, each a different stream or setting
pub fn spawn_shadows(
    parents: &RayStream<'_>,
    runs: &[u32],
    shaded: &Shaded<'_>,
    depth: u32,
    (l, j, lights, samples): (usize, u32, usize, u32),
    kind: RayType,
    queues: &mut QueueSet<'_>,
    mut flush_shadows: impl FnMut(&mut RayQueue<'_>) -> crate::Result<()>,
) -> crate::Result<()> {
    let weights = shaded.light_weight();
    let count = weights.iter().filter(|w| **w != Vec3::ZERO).count();
    if count == 0 {
        return Ok(());
    }
    let queue = queues.queue(depth, kind);
    if queue.remaining() < count {
        flush_shadows(queue)?;
    }
    let (position, normal, extent, target) =
        (shaded.position(), shaded.normal(), shaded.extent(), shaded.light_target());
    let slot = shadow_slot(l, j);
    queue.append_with(count, |rays| {
        for (i, &w) in weights.iter().enumerate().filter(|(_, w)| **w != Vec3::ZERO) {
            let origin = offset_origin_scaled(position[i], normal[i], extent[i]);
            let run = runs[i].wrapping_mul(lights as u32).wrapping_add(l as u32).wrapping_mul(samples).wrapping_add(j);
            rays.push(RayRecord {
                origin,
                direction: target[i] - origin,
                tnear: 0.0,
                tfar: SHADOW_TFAR,
                weight: w,
                pixel: parents.pixel()[i],
                sample: parents.sample()[i],
                depth: depth as u16,
                kind,
                medium: parents.medium()[i],
                run,
                key: parents.key()[i].child(kind, slot),
                lobe_pdf: 0.0,
                time: parents.time()[i],
            });
        }
    });
    Ok(())
}

/// The first of `n` parents that `spawns` a `kind` child, or `None`, without looking at a single parent when the
/// plan has no `kind` queue: a kind of an effect the scene does not use costs no pass over the batch. (The shading
/// stage, derived from the same scene, never makes such a child; debug builds check it.)
#[inline]
fn first_spawn(n: usize, kind: RayType, queues: &QueueSet<'_>, spawns: impl Fn(usize) -> bool) -> Option<usize> {
    if !queues.has(kind) {
        debug_assert!(!(0..n).any(&spawns), "a {} child, which the render plan has no queue for", kind.name());
        return None;
    }
    (0..n).position(spawns)
}

/// What a batch's children inherit from their parents: [`Family::child`] makes child slot `k` of parent `i`.
struct Family<'p, 'a> {
    parents: &'p RayStream<'a>,
    runs: &'p [u32],
    /// The children's depth.
    depth: u16,
    k: u32,
}

impl Family<'_, '_> {
    /// The reflection or refraction child of parent `i`. A function and not a closure of
    /// [`spawn_children`]'s, so that it is inlined into the loop inside [`RayQueue::append_with`]'s closure, where
    /// the compiler kept a closure of the enclosing function out of line (returning the record through memory).
    #[inline(always)]
    fn child(&self, i: usize, kind: RayType, origin: Vec3, direction: Vec3, weight: Vec3) -> RayRecord {
        let parents = self.parents;
        RayRecord {
            origin,
            direction,
            tnear: 0.0,
            tfar: f32::INFINITY,
            weight,
            pixel: parents.pixel()[i],
            sample: parents.sample()[i],
            depth: self.depth,
            kind,
            medium: parents.medium()[i],
            run: self.runs[i],
            key: parents.key()[i].child(kind, self.k),
            lobe_pdf: 0.0,
            time: parents.time()[i],
        }
    }
}

/// Spawns the reflection and refraction rays of child slot `k` that [`crate::shade::scatter`] left in `shaded`,
/// into the queues of `depth + 1` (which the deepest-first schedule guarantees are empty, and the batch size
/// guarantees are large enough for every slot), pruned by the attenuation cutoff. Nothing is spawned from
/// `max_depth`.
pub fn spawn_children(
    parents: &RayStream<'_>,
    runs: &[u32],
    shaded: &Shaded<'_>,
    depth: u32,
    k: u32,
    limits: &SpawnLimits<'_>,
    queues: &mut QueueSet<'_>,
) {
    if depth >= limits.tree.max_depth {
        return;
    }
    let cutoff = limits.tree.cutoff;
    let (material, position, normal, extent) = (shaded.material(), shaded.position(), shaded.normal(), shaded.extent());
    let family = Family { parents, runs, depth: (depth + 1) as u16, k };
    let (dir, weight, kinds, pdf) =
        (shaded.reflect_dir(), shaded.reflect_weight(), shaded.reflect_kind(), shaded.reflect_pdf());
    for kind in [RayType::Reflection, RayType::GlossyReflection] {
        let spawns = |i: usize| material[i] != NO_MATERIAL && kinds[i] == kind && worth_tracing(weight[i], cutoff);
        let Some(first) = first_spawn(parents.len(), kind, queues, spawns) else {
            continue;
        };
        let queue = queues.queue(depth + 1, kind);
        queue.append_with(parents.len() - first, |rays| {
            for i in (first..parents.len()).filter(|&i| spawns(i)) {
                let origin = offset_origin_scaled(position[i], normal[i], extent[i]);
                let mut ray = family.child(i, kind, origin, dir[i], weight[i]);
                ray.lobe_pdf = pdf[i];
                rays.push(ray);
            }
        });
    }
    let (dir, weight, kinds, medium) =
        (shaded.refract_dir(), shaded.refract_weight(), shaded.refract_kind(), shaded.refract_medium());
    for kind in [RayType::Refraction, RayType::GlossyRefraction] {
        let spawns = |i: usize| material[i] != NO_MATERIAL && kinds[i] == kind && worth_tracing(weight[i], cutoff);
        let Some(first) = first_spawn(parents.len(), kind, queues, spawns) else {
            continue;
        };
        let queue = queues.queue(depth + 1, kind);
        queue.append_with(parents.len() - first, |rays| {
            for i in (first..parents.len()).filter(|&i| spawns(i)) {
                let origin = offset_origin_scaled(position[i], -normal[i], extent[i]);
                let mut ray = family.child(i, kind, origin, dir[i], weight[i]);
                ray.medium = medium[i];
                rays.push(ray);
            }
        });
    }
}
