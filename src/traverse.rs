//! Stage 2, traverse: a batch's packets through the BVH, closest hit or occlusion.
//!
//! A packet of one ray goes to the single-ray kernel, anything larger to the packet kernel; both give the same
//! answer for every ray, so the choice is purely one of speed. With `COUNT` the kernels' work counters are added
//! to the batch's statistics; without it the counting is a separate monomorphisation, compiled out.

use std::ops::Range;

use bumpalo::collections::Vec as BVec;

use crate::bvh::{Bvh, IntersectionTests, TraversalCounters};
use crate::ray::Hit;
use crate::stats::BounceStats;
use crate::stream::{HitStream, Packet, RayStream};

/// Closest hits of every ray in `rays`, packet by packet, into `hits` (resized to the batch).
pub fn closest<const COUNT: bool>(
    bvh: &Bvh,
    tests: IntersectionTests,
    rays: &RayStream<'_>,
    packets: &[Packet],
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    hits.reset(rays.len());
    each_packet::<COUNT>(rays, packets, stats, |range, counters| {
        if range.len() == 1 {
            let hit = bvh.intersect_with(&rays.packet(range.clone()).ray(0), tests, counters);
            hits.t[range.start] = hit.t;
            hits.prim[range.start] = hit.prim;
        } else {
            let (t, prim) = (&mut hits.t[range.clone()], &mut hits.prim[range.clone()]);
            bvh.intersect_packet_with(rays.packet(range), t, prim, tests, counters);
        }
    });
    stats.hits += hits.prim.iter().filter(|&&p| p != Hit::MISS).count() as u64;
}

/// Whether each ray in `rays` is occluded, packet by packet, into `occluded` (resized to the batch).
pub fn occluded<const COUNT: bool>(
    bvh: &Bvh,
    tests: IntersectionTests,
    rays: &RayStream<'_>,
    packets: &[Packet],
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    occluded.clear();
    occluded.resize(rays.len(), false);
    each_packet::<COUNT>(rays, packets, stats, |range, counters| {
        if range.len() == 1 {
            occluded[range.start] = bvh.occluded_with(&rays.packet(range.clone()).ray(0), tests, counters);
        } else {
            bvh.occluded_packet_with(rays.packet(range.clone()), &mut occluded[range], tests, counters);
        }
    });
    stats.hits += occluded.iter().filter(|&&o| o).count() as u64;
}

/// Calls `trace` on each packet's range, with counters when `COUNT`, and adds the work and the batch's rays and
/// packets to `stats`; `lane_slots` grows by the packet's size per node visit, so that
/// `active_lanes / lane_slots` is the occupancy over visits.
#[inline(always)]
fn each_packet<const COUNT: bool>(
    rays: &RayStream<'_>,
    packets: &[Packet],
    stats: &mut BounceStats,
    mut trace: impl FnMut(Range<usize>, Option<&mut TraversalCounters>),
) {
    for &packet in packets {
        let mut c = TraversalCounters::default();
        trace(packet.range(), if COUNT { Some(&mut c) } else { None });
        if COUNT {
            stats.box_tests += c.box_tests;
            stats.prim_tests += c.prim_tests;
            stats.packet_nodes += c.packet_nodes;
            stats.active_lanes += c.active_lanes;
            stats.lane_slots += c.packet_nodes * u64::from(packet.len);
        }
    }
    stats.rays += rays.len() as u64;
    stats.packets += packets.len() as u64;
}
