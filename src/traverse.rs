//! Stage 2, traverse: a batch's packets through the BVH, closest hit or occlusion.
//!
//! A packet of one ray goes to the single-ray kernel, anything larger to the packet kernel; both give the same
//! answer for every ray, so the choice is purely one of speed.

use bumpalo::collections::Vec as BVec;

use crate::bvh::{Bvh, TraversalCounters, TriangleTest};
use crate::ray::Hit;
use crate::stats::BounceStats;
use crate::stream::{HitStream, Packet, RayStream};

/// Adds one packet's work to `stats`; `lane_slots` grows by the packet's size per node visit, so that
/// `active_lanes / lane_slots` is the occupancy over visits.
#[inline(always)]
fn add_work(stats: &mut BounceStats, c: &TraversalCounters, len: usize) {
    stats.box_tests += c.box_tests;
    stats.prim_tests += c.prim_tests;
    stats.packet_nodes += c.packet_nodes;
    stats.active_lanes += c.active_lanes;
    stats.lane_slots += c.packet_nodes * len as u64;
}

/// Closest hits of every ray in `rays`, packet by packet, into `hits` (resized to the batch).
pub fn closest(
    bvh: &Bvh,
    test: TriangleTest,
    rays: &RayStream<'_>,
    packets: &[Packet],
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    closest_with::<false>(bvh, test, rays, packets, hits, stats)
}

/// [`closest`], adding the kernels' work counters to `stats` when `COUNT` (a separate monomorphisation, so the
/// uncounted path has no counting code).
pub fn closest_with<const COUNT: bool>(
    bvh: &Bvh,
    test: TriangleTest,
    rays: &RayStream<'_>,
    packets: &[Packet],
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    hits.reset(rays.len());
    for &packet in packets {
        let range = packet.range();
        let mut c = TraversalCounters::default();
        let counters = if COUNT { Some(&mut c) } else { None };
        if packet.len == 1 {
            let hit = bvh.intersect_with(&rays.packet(range.clone()).ray(0), test, counters);
            hits.t[range.start] = hit.t;
            hits.prim[range.start] = hit.prim;
        } else {
            bvh.intersect_packet_with(
                rays.packet(range.clone()),
                &mut hits.t[range.clone()],
                &mut hits.prim[range],
                test,
                counters,
            );
        }
        if COUNT {
            add_work(stats, &c, packet.len as usize);
        }
    }
    stats.rays += rays.len() as u64;
    stats.packets += packets.len() as u64;
    stats.hits += hits.prim.iter().filter(|&&p| p != Hit::MISS).count() as u64;
}

/// Whether each ray in `rays` is occluded, packet by packet, into `occluded` (resized to the batch).
pub fn occluded(
    bvh: &Bvh,
    test: TriangleTest,
    rays: &RayStream<'_>,
    packets: &[Packet],
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    occluded_with::<false>(bvh, test, rays, packets, occluded, stats)
}

/// [`occluded`], adding the kernels' work counters to `stats` when `COUNT`.
pub fn occluded_with<const COUNT: bool>(
    bvh: &Bvh,
    test: TriangleTest,
    rays: &RayStream<'_>,
    packets: &[Packet],
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    occluded.clear();
    occluded.resize(rays.len(), false);
    for &packet in packets {
        let range = packet.range();
        let mut c = TraversalCounters::default();
        let counters = if COUNT { Some(&mut c) } else { None };
        if packet.len == 1 {
            occluded[range.start] = bvh.occluded_with(&rays.packet(range.clone()).ray(0), test, counters);
        } else {
            bvh.occluded_packet_with(rays.packet(range.clone()), &mut occluded[range], test, counters);
        }
        if COUNT {
            add_work(stats, &c, packet.len as usize);
        }
    }
    stats.rays += rays.len() as u64;
    stats.packets += packets.len() as u64;
    stats.hits += occluded.iter().filter(|&&o| o).count() as u64;
}
