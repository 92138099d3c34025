//! Stage 2, traverse: a batch's packets through the BVH, closest hit or occlusion.
//!
//! A packet of one ray goes to the single-ray kernel, anything larger to the packet kernel; both give the same
//! answer for every ray, so the choice is purely one of speed.

use bumpalo::collections::Vec as BVec;

use crate::bvh::{Bvh, TriangleTest};
use crate::ray::Hit;
use crate::stats::BounceStats;
use crate::stream::{HitStream, Packet, RayStream};

/// Closest hits of every ray in `rays`, packet by packet, into `hits` (resized to the batch).
pub fn closest(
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
        if packet.len == 1 {
            let hit = bvh.intersect_with(&rays.packet(range.clone()).ray(0), test, None);
            hits.t[range.start] = hit.t;
            hits.prim[range.start] = hit.prim;
        } else {
            bvh.intersect_packet_with(
                rays.packet(range.clone()),
                &mut hits.t[range.clone()],
                &mut hits.prim[range],
                test,
                None,
            );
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
    occluded.clear();
    occluded.resize(rays.len(), false);
    for &packet in packets {
        let range = packet.range();
        if packet.len == 1 {
            occluded[range.start] = bvh.occluded_with(&rays.packet(range.clone()).ray(0), test, None);
        } else {
            bvh.occluded_packet_with(rays.packet(range.clone()), &mut occluded[range], test, None);
        }
    }
    stats.rays += rays.len() as u64;
    stats.packets += packets.len() as u64;
    stats.hits += occluded.iter().filter(|&&o| o).count() as u64;
}
