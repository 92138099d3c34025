//! Tracing a caller's ray stream: read rays from a file, trace them through a [`Bvh`] with any [`Kernel`] on a
//! pool of threads, write the answers.
//!
//! File formats (all little-endian, no header):
//!
//! - rays: 8 `f32` per ray, `ox oy oz dx dy dz tnear tfar` (32 bytes);
//! - hits: per ray an `f32` distance (`+inf` on a miss) then a `u32` triangle index (`0xFFFFFFFF` on a miss);
//! - occlusion: one byte per ray, 1 when occluded.

use crate::bvh::wide::PacketScratch;
use crate::bvh::Bvh;
use crate::ray::{Hit, PacketRays, Ray, RaySoa, MAX_PACKET};
use crate::{Error, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;

pub use crate::traverse::{packet_options, Kernel, Workload};

/// The packet size used when none is given: 4x4 pixels.
pub const DEFAULT_PACKET: usize = 16;

/// Bytes per ray in a ray file.
const RAY_BYTES: usize = 32;

/// Rays handed to one task: large enough to amortise scheduling, small enough to balance two threads.
const CHUNK: usize = 4096;

/// Reads a ray file. Values are taken as they are; rays that are not [`is_valid`] are answered as misses by
/// [`trace_closest`] and [`trace_occluded`].
pub fn read_rays(path: impl AsRef<Path>) -> Result<Vec<Ray>> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.len() % RAY_BYTES != 0 {
        return Err(Error::invalid(
            path,
            format!("{} bytes is not a whole number of rays ({RAY_BYTES} bytes each)", bytes.len()),
        ));
    }
    let f = |b: &[u8], i: usize| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
    Ok(bytes
        .chunks_exact(RAY_BYTES)
        .map(|b| Ray {
            origin: Vec3::new(f(b, 0), f(b, 1), f(b, 2)),
            direction: Vec3::new(f(b, 3), f(b, 4), f(b, 5)),
            tnear: f(b, 6),
            tfar: f(b, 7),
        })
        .collect())
}

/// Writes hits in the hits format, through a temporary file renamed into place, so a failed write never leaves a
/// partial file under `path`.
pub fn write_hits(path: impl AsRef<Path>, hits: &[Hit]) -> Result<()> {
    let mut bytes = Vec::with_capacity(hits.len() * 8);
    for h in hits {
        bytes.extend_from_slice(&h.t.to_le_bytes());
        bytes.extend_from_slice(&h.prim.to_le_bytes());
    }
    crate::output::write_atomic(path.as_ref(), &bytes)
}

/// Writes occlusion answers, one byte per ray, through a temporary file as [`write_hits`] does.
pub fn write_occluded(path: impl AsRef<Path>, occluded: &[bool]) -> Result<()> {
    let bytes: Vec<u8> = occluded.iter().map(|&o| o as u8).collect();
    crate::output::write_atomic(path.as_ref(), &bytes)
}

/// Whether `ray` is one the kernels answer: finite origin and direction, a direction that is not zero, and an
/// interval `tnear <= tfar` within `[0, +inf]` (Embree's rule: an interval may not start behind the origin).
/// [`trace_closest`] and [`trace_occluded`] answer every other ray with a miss (not occluded), whatever the
/// kernel would make of it.
pub fn is_valid(ray: &Ray) -> bool {
    // Both comparisons fail for NaN, so a NaN in either end of the interval makes the ray invalid.
    ray.origin.is_finite()
        && ray.direction.is_finite()
        && ray.direction != Vec3::ZERO
        && ray.tnear >= 0.0
        && ray.tnear <= ray.tfar
}

/// What tracing `rays` in packets of `packet` consecutive rays is, for [`Kernel::resolve`]: the default tests, and
/// coherent when at least half of the packets hold rays whose directions all share their signs (a camera, shadow
/// or mirror ray set in pixel-block order; a set of diffuse bounces has almost no such packet). It is the
/// hybrid's own coherence test ([`Kernel::Hybrid`] sends the other packets ray by ray from the root), run once
/// over the directions.
pub fn workload(rays: &[Ray], packet: usize) -> Workload {
    let signs = |r: &Ray| r.direction.to_array().map(f32::is_sign_negative);
    let packets = rays.chunks(packet.max(1));
    let total = packets.len();
    let coherent = packets.filter(|p| p.iter().all(|r| signs(r) == signs(&p[0]))).count();
    // A set smaller than a packet is traced in one packet of its own size.
    let packet_rays = packet.min(rays.len());
    Workload { packet_rays, coherent: 2 * coherent >= total, ..Workload::packets(packet_rays) }
}

/// `kernel` made concrete for tracing `rays` in packets of `packet`: `auto` by the ray set's [`workload`] (the
/// scan of the directions is made for `auto` only).
///
/// # Errors
/// As [`Kernel::resolve`].
pub fn resolve_for(kernel: Kernel, rays: &[Ray], packet: usize) -> Result<Kernel> {
    let work = if kernel == Kernel::Auto { workload(rays, packet) } else { Workload::packets(packet) };
    kernel.resolve(work)
}

/// Overwrites the answers of invalid rays with `miss`.
fn answer_invalid_as<T: Copy + Send + Sync>(rays: &[Ray], out: &mut [T], miss: T) {
    out.par_iter_mut().zip(rays).filter(|(_, r)| !is_valid(r)).for_each(|(o, _)| *o = miss);
}

/// A pool of `threads` worker threads (0: one per core) for [`trace_closest_in`] and [`trace_occluded_in`], built
/// once so that repeated traces do not pay for (or time) starting threads.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Setting(format!("cannot start {threads} threads: {e}")))
}

fn check_packet(packet: usize) -> Result<()> {
    if (1..=MAX_PACKET).contains(&packet) {
        Ok(())
    } else {
        Err(Error::Setting(format!("packet size {packet} is outside 1..={MAX_PACKET}")))
    }
}

/// Closest hits of `rays`, in order, traced with `kernel` on `threads` threads (0: one per core). The packet
/// kernel takes consecutive rays in packets of `packet` (1 to [`MAX_PACKET`]). The answers are the same bit for
/// bit whatever the kernel, packet size and thread count; rays that are not [`is_valid`] get [`Hit::NONE`].
pub fn trace_closest(bvh: &Bvh, rays: &[Ray], kernel: Kernel, packet: usize, threads: usize) -> Result<Vec<Hit>> {
    trace_closest_in(&pool(threads)?, bvh, rays, kernel, packet)
}

/// [`trace_closest`] on the threads of `pool`.
pub fn trace_closest_in(
    pool: &rayon::ThreadPool,
    bvh: &Bvh,
    rays: &[Ray],
    kernel: Kernel,
    packet: usize,
) -> Result<Vec<Hit>> {
    let mut hits = vec![Hit::NONE; rays.len()];
    let packet_hits = |p: PacketRays, out: &mut [Hit]| {
        let (mut t, mut prim) = ([0.0f32; MAX_PACKET], [0u32; MAX_PACKET]);
        let n = out.len();
        bvh.intersect_packet(p, &mut t[..n], &mut prim[..n]);
        for (i, h) in out.iter_mut().enumerate() {
            *h = Hit { t: t[i], prim: prim[i] };
        }
    };
    let wide_hits = |r: &[Ray], out: &mut [Hit]| bvh.wide().intersect_batch(r, out);
    let simd_hits = |p: PacketRays, size: usize, out: &mut [Hit], kernel: Kernel, sc: &mut PacketScratch| {
        let (mut t, mut prim) = (vec![0.0f32; out.len()], vec![0u32; out.len()]);
        let opts = packet_options(bvh, kernel);
        bvh.wide().intersect_packets(p, size, &mut t, &mut prim, opts, sc, None);
        for (i, h) in out.iter_mut().enumerate() {
            *h = Hit { t: t[i], prim: prim[i] };
        }
    };
    let kernels =
        Kernels { single: |r: &Ray| bvh.intersect(r), packets: packet_hits, batch: wide_hits, simd: simd_hits };
    trace_into(pool, rays, &mut hits, Hit::NONE, kernel, packet, kernels)?;
    Ok(hits)
}

/// Occlusion of `rays` within their intervals, in order; kernels, packets and threads as for [`trace_closest`].
/// Rays that are not [`is_valid`] are not occluded.
pub fn trace_occluded(bvh: &Bvh, rays: &[Ray], kernel: Kernel, packet: usize, threads: usize) -> Result<Vec<bool>> {
    trace_occluded_in(&pool(threads)?, bvh, rays, kernel, packet)
}

/// [`trace_occluded`] on the threads of `pool`.
pub fn trace_occluded_in(
    pool: &rayon::ThreadPool,
    bvh: &Bvh,
    rays: &[Ray],
    kernel: Kernel,
    packet: usize,
) -> Result<Vec<bool>> {
    let mut occluded = vec![false; rays.len()];
    let packet_occluded = |p: PacketRays, out: &mut [bool]| bvh.occluded_packet(p, out);
    let wide_occluded = |r: &[Ray], out: &mut [bool]| bvh.wide().occluded_batch(r, out);
    let simd_occluded = |p: PacketRays, size: usize, out: &mut [bool], kernel: Kernel, sc: &mut PacketScratch| {
        bvh.wide().occluded_packets(p, size, out, packet_options(bvh, kernel), sc, None)
    };
    let kernels = Kernels {
        single: |r: &Ray| bvh.occluded(r),
        packets: packet_occluded,
        batch: wide_occluded,
        simd: simd_occluded,
    };
    trace_into(pool, rays, &mut occluded, false, kernel, packet, kernels)?;
    Ok(occluded)
}

/// The ways of answering rays [`trace_into`] chooses from.
struct Kernels<S, P, B, W> {
    /// One ray.
    single: S,
    /// One packet in structure of arrays.
    packets: P,
    /// A run of rays with one call (one SIMD dispatch).
    batch: B,
    /// A run of rays in SIMD packets of a given size, with one call.
    simd: W,
}

/// Answers every ray of `rays` into `answers`, chunk by chunk on `pool`: one at a time with `single`, in packets
/// of `packet` consecutive rays with `packets` (each chunk copied once into structure of arrays), or a chunk at a
/// time with `batch`; then answers the rays that are not [`is_valid`] with `miss`.
fn trace_into<A: Copy + Send + Sync>(
    pool: &rayon::ThreadPool,
    rays: &[Ray],
    answers: &mut [A],
    miss: A,
    kernel: Kernel,
    packet: usize,
    k: Kernels<
        impl Fn(&Ray) -> A + Sync,
        impl Fn(PacketRays, &mut [A]) + Sync,
        impl Fn(&[Ray], &mut [A]) + Sync,
        impl Fn(PacketRays, usize, &mut [A], Kernel, &mut PacketScratch) + Sync,
    >,
) -> Result<()> {
    let Kernels { single, packets, batch, simd } = k;
    check_packet(packet)?;
    let kernel = resolve_for(kernel, rays, packet)?;
    // A multiple of the packet size, so no packet straddles two chunks.
    let chunk = CHUNK.div_ceil(packet) * packet;
    pool.install(|| {
        answers.par_chunks_mut(chunk).zip(rays.par_chunks(chunk)).for_each(|(out, rays)| match kernel {
            // `resolve` never returns `Auto`; the reference would answer alike.
            Kernel::Single | Kernel::Auto => out.iter_mut().zip(rays).for_each(|(a, r)| *a = single(r)),
            Kernel::Wide => batch(rays, out),
            Kernel::WidePacket | Kernel::Hybrid => {
                let soa = RaySoa::new(rays);
                simd(soa.packet(0..rays.len()), packet, out, kernel, &mut PacketScratch::default())
            }
            Kernel::Packet => {
                let soa = RaySoa::new(rays);
                for (k, out) in out.chunks_mut(packet).enumerate() {
                    let start = k * packet;
                    packets(soa.packet(start..start + out.len()), out);
                }
            }
        });
        answer_invalid_as(rays, answers, miss);
    });
    Ok(())
}
