//! Stage 4, spawn: turn shaded hits into shadow, reflection and refraction rays and queue them by type and depth.
//!
//! This is where the ray tree is pruned. A reflection or refraction ray is spawned only below `max_depth` and only
//! when its throughput reaches the attenuation cutoff in some channel. It is also where runs are numbered: consecutive
//! hits of one packet that share a material form a run, and every ray they spawn carries the run's key, which
//! [`crate::policy::RunsPolicy`] reads.

use bumpalo::collections::Vec as BVec;
use glam::Vec3;

use crate::queue::{QueueSet, RayQueue};
use crate::scene::{PointLight, TreeSettings};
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
    for packet in packets {
        let mut previous = None;
        for i in packet.range() {
            let m = shaded.material[i];
            if previous != Some(m) {
                *next_run = next_run.wrapping_add(1);
                previous = Some(m);
            }
            runs[i] = *next_run;
        }
    }
}

/// Where a batch's children go and what limits them.
pub struct SpawnLimits<'s> {
    /// The scene's lights, in the order of [`Shaded::light_weight`].
    pub lights: &'s [PointLight],
    /// Depth and attenuation limits.
    pub tree: &'s TreeSettings,
}

#[inline]
fn worth_tracing(weight: Vec3, cutoff: f32) -> bool {
    weight.is_finite() && weight.max_element() >= cutoff && weight.max_element() > 0.0
}

/// Spawns the children of a shaded batch at `depth`: shadow rays into the shadow queue of `depth` (calling
/// `flush_shadows` on it whenever it lacks room for another light's rays), reflection and refraction rays into the
/// queues of `depth + 1`, which the deepest-first schedule guarantees are empty.
///
/// # Errors
/// The first error `flush_shadows` returns; the batch's remaining children are then not spawned.
pub fn spawn_children(
    parents: &RayStream<'_>,
    runs: &[u32],
    shaded: &Shaded<'_>,
    depth: u32,
    limits: &SpawnLimits<'_>,
    queues: &mut QueueSet<'_>,
    mut flush_shadows: impl FnMut(&mut RayQueue<'_>) -> crate::Result<()>,
) -> crate::Result<()> {
    let n = parents.len();
    let lights = limits.lights.len() as u32;
    let child = |i: usize, kind: RayType, origin: Vec3, direction: Vec3, tfar: f32, weight: Vec3, run: u32| RayRecord {
        origin,
        direction,
        tnear: 0.0,
        tfar,
        weight,
        pixel: parents.pixel[i],
        sample: parents.sample[i],
        depth: depth as u16,
        kind,
        medium: parents.medium[i],
        run,
    };
    for (l, light) in limits.lights.iter().enumerate() {
        let weights = &shaded.light_weight[l * n..(l + 1) * n];
        let count = weights.iter().filter(|w| **w != Vec3::ZERO).count();
        if count == 0 {
            continue;
        }
        let queue = queues.queue(depth, RayType::Shadow);
        if queue.remaining() < count {
            flush_shadows(queue)?;
        }
        for (i, &w) in weights.iter().enumerate().filter(|(_, w)| **w != Vec3::ZERO) {
            let origin = offset_origin_scaled(shaded.position[i], shaded.normal[i], shaded.extent[i]);
            let run = runs[i].wrapping_mul(lights).wrapping_add(l as u32);
            queue.push(child(i, RayType::Shadow, origin, light.position - origin, SHADOW_TFAR, w, run));
        }
    }
    if depth >= limits.tree.max_depth {
        return Ok(());
    }
    let cutoff = limits.tree.cutoff;
    let reflections = queues.queue(depth + 1, RayType::Reflection);
    for i in (0..n).filter(|&i| shaded.material[i] != NO_MATERIAL) {
        let w = shaded.reflect_weight[i];
        if worth_tracing(w, cutoff) {
            let origin = offset_origin_scaled(shaded.position[i], shaded.normal[i], shaded.extent[i]);
            let mut ray = child(i, RayType::Reflection, origin, shaded.reflect_dir[i], f32::INFINITY, w, runs[i]);
            ray.depth = (depth + 1) as u16;
            reflections.push(ray);
        }
    }
    let refractions = queues.queue(depth + 1, RayType::Refraction);
    for i in (0..n).filter(|&i| shaded.material[i] != NO_MATERIAL) {
        let w = shaded.refract_weight[i];
        if worth_tracing(w, cutoff) {
            let origin = offset_origin_scaled(shaded.position[i], -shaded.normal[i], shaded.extent[i]);
            let mut ray = child(i, RayType::Refraction, origin, shaded.refract_dir[i], f32::INFINITY, w, runs[i]);
            ray.depth = (depth + 1) as u16;
            ray.medium = shaded.refract_medium[i];
            refractions.push(ray);
        }
    }
    Ok(())
}
