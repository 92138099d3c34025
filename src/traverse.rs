//! Stage 2, traverse: a batch's packets through the BVH, closest hit or occlusion, with one [`Kernel`].
//!
//! Every kernel gives the same answer for every ray, so the choice is purely one of speed. The kernel is chosen
//! once per batch: [`Kernel::Wide`] takes the whole batch in one call (one SIMD dispatch), the others go packet
//! by packet. With `COUNT` the kernels' work counters are added to the batch's statistics; without it the
//! counting is a separate monomorphisation, compiled out.
//!
//! Counting rules, the same in every kernel: a box test per ray per child box tested (the wide kernel tests all
//! of a node's children in one SIMD step and counts each child box it holds), a triangle test per ray per
//! triangle tested (the wide kernel's 4-wide leaf blocks count their real triangles, not the padding). Packet
//! node visits and active lanes are counted by the packet kernels only; the single-ray kernels leave them 0.

use std::fmt;
use std::ops::Range;
use std::str::FromStr;

use bumpalo::collections::Vec as BVec;

use crate::bvh::wide::{PacketOptions, PacketScratch};
use crate::bvh::{Bvh, IntersectionTests, MotionBvh, TraversalCounters};
use crate::error::{Error, Result};
use crate::ray::Hit;
use crate::stats::BounceStats;
use crate::stream::{HitStream, Packet, RayStream};

/// A traversal kernel. All answer every ray alike, bit for bit (see [`crate::bvh`]); they differ in speed only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// The fastest kernel for the tests asked: [`Kernel::Wide`] with the default tests (it beats the binary
    /// packet kernel on every ray set measured, docs/kernels.md), else [`Kernel::Packet`].
    #[default]
    Auto,
    /// The binary BVH one ray at a time: the scalar reference every other kernel is tested against.
    Single,
    /// The binary BVH in packets (first-hit and interval-arithmetic tests); packets of one ray take the
    /// single-ray kernel.
    Packet,
    /// The BVH8 ([`Bvh::wide`]) one ray at a time, all children of a node in one SIMD step, on the tree's SIMD
    /// path ([`Bvh::isa`]). Runs the default tests only (watertight triangles, conservative boxes).
    Wide,
    /// The BVH8 in packets with the rays in SIMD lanes ([`crate::bvh::Bvh8::intersect_packets`]): the paper's
    /// first-hit and interval-arithmetic tests over the wide tree, 4, 8 or 16 rays per vector. Default tests only.
    WidePacket,
    /// [`Kernel::WidePacket`] that goes on ray by ray ([`Kernel::Wide`]'s walk) once a stacked entry holds at
    /// most [`crate::bvh::wide::HYBRID_SINGLE_AT`] active rays: the switch point measured in docs/kernels.md. Default tests only.
    Hybrid,
}

impl Kernel {
    /// Every kernel, in the order `--kernel` lists them.
    pub const ALL: [Kernel; 6] =
        [Kernel::Single, Kernel::Wide, Kernel::Packet, Kernel::WidePacket, Kernel::Hybrid, Kernel::Auto];

    /// Whether the kernel walks the BVH8 ([`Bvh::wide`]), which is collapsed on first use: callers that time a
    /// traversal collapse it before their clock starts.
    pub fn uses_wide_tree(self) -> bool {
        matches!(self, Kernel::Wide | Kernel::WidePacket | Kernel::Hybrid)
    }

    /// The name with the SIMD path `isa` for the BVH8 kernels (`hybrid/avx512`, `packet`): how reports and
    /// summaries name the kernel that ran.
    pub fn label(self, isa: crate::simd::Isa) -> String {
        if self.uses_wide_tree() {
            format!("{self}/{isa}")
        } else {
            self.to_string()
        }
    }

    /// The name `--kernel` takes.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::Single => "single",
            Kernel::Packet => "packet",
            Kernel::Wide => "wide",
            Kernel::WidePacket => "wide-packet",
            Kernel::Hybrid => "hybrid",
        }
    }

    /// The kernel that runs for `tests`: [`Kernel::Auto`] made concrete; never `Auto`.
    ///
    /// # Errors
    /// [`Error::Setting`] for a BVH8 kernel ([`Kernel::Wide`], [`Kernel::WidePacket`], [`Kernel::Hybrid`]) with
    /// tests it does not run.
    pub fn resolve(self, tests: IntersectionTests) -> Result<Kernel> {
        let default_tests = tests == IntersectionTests::default();
        match self {
            Kernel::Auto if default_tests => Ok(Kernel::Wide),
            Kernel::Auto => Ok(Kernel::Packet),
            Kernel::Wide | Kernel::WidePacket | Kernel::Hybrid if !default_tests => Err(Error::Setting(format!(
                "the {self} kernel runs only the watertight triangle test with conservative boxes, not {:?} with {:?}",
                tests.triangle, tests.boxes
            ))),
            k => Ok(k),
        }
    }
}

impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Kernel {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Kernel, String> {
        Kernel::ALL.into_iter().find(|k| k.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
            let names: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
            format!("unknown kernel `{s}` (expected one of {})", names.join(", "))
        })
    }
}

/// How the traversals of a render run: the kernel, resolved ([`Kernel::resolve`]: never `Auto` or `Hybrid`), and
/// the ray/triangle and ray/box tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Traversal {
    /// The kernel.
    pub kernel: Kernel,
    /// The tests.
    pub tests: IntersectionTests,
}

/// Closest hits of every ray in `rays`, traced as `how` says, into `hits` (resized to the batch).
pub fn closest<const COUNT: bool>(
    bvh: &Bvh,
    how: Traversal,
    rays: &RayStream<'_>,
    packets: &[Packet],
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    hits.reset(rays.len());
    let Traversal { kernel, tests } = how;
    if let Some(opts) = simd_packets(bvh, kernel) {
        let (wide, mut scratch) = (bvh.wide(), PacketScratch::default());
        each_packet::<COUNT>(rays, packets, stats, |range, counters| {
            let (t, prim) = (&mut hits.t[range.clone()], &mut hits.prim[range.clone()]);
            wide.intersect_packets(rays.packet(range.clone()), range.len(), t, prim, opts, &mut scratch, counters);
        });
    } else if kernel == Kernel::Wide {
        let mut c = TraversalCounters::default();
        let all = rays.packet(0..rays.len());
        bvh.wide().intersect_stream(all, &mut hits.t, &mut hits.prim, COUNT.then_some(&mut c));
        add_batch::<COUNT>(rays, packets, stats, c);
    } else {
        // `Auto` never gets here (`RenderOptions` resolves it); the reference would answer alike.
        let packets_kernel = kernel == Kernel::Packet;
        each_packet::<COUNT>(rays, packets, stats, |range, mut counters| {
            let p = rays.packet(range.clone());
            if packets_kernel && range.len() > 1 {
                let (t, prim) = (&mut hits.t[range.clone()], &mut hits.prim[range]);
                bvh.intersect_packet_with(p, t, prim, tests, counters);
            } else {
                for (k, i) in range.enumerate() {
                    let hit = bvh.intersect_with(&p.ray(k), tests, counters.as_deref_mut());
                    hits.t[i] = hit.t;
                    hits.prim[i] = hit.prim;
                }
            }
        });
    }
    stats.hits += hits.prim.iter().filter(|&&p| p != Hit::MISS).count() as u64;
}

/// Whether each ray in `rays` is occluded, traced as `how` says, into `occluded` (resized to the batch).
pub fn occluded<const COUNT: bool>(
    bvh: &Bvh,
    how: Traversal,
    rays: &RayStream<'_>,
    packets: &[Packet],
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    occluded.clear();
    occluded.resize(rays.len(), false);
    let Traversal { kernel, tests } = how;
    if let Some(opts) = simd_packets(bvh, kernel) {
        let (wide, mut scratch) = (bvh.wide(), PacketScratch::default());
        each_packet::<COUNT>(rays, packets, stats, |range, counters| {
            let p = rays.packet(range.clone());
            wide.occluded_packets(p, range.len(), &mut occluded[range], opts, &mut scratch, counters);
        });
    } else if kernel == Kernel::Wide {
        let mut c = TraversalCounters::default();
        bvh.wide().occluded_stream(rays.packet(0..rays.len()), occluded, COUNT.then_some(&mut c));
        add_batch::<COUNT>(rays, packets, stats, c);
    } else {
        let packets_kernel = kernel == Kernel::Packet;
        each_packet::<COUNT>(rays, packets, stats, |range, mut counters| {
            let p = rays.packet(range.clone());
            if packets_kernel && range.len() > 1 {
                bvh.occluded_packet_with(p, &mut occluded[range], tests, counters);
            } else {
                for (k, i) in range.enumerate() {
                    occluded[i] = bvh.occluded_with(&p.ray(k), tests, counters.as_deref_mut());
                }
            }
        });
    }
    stats.hits += occluded.iter().filter(|&&o| o).count() as u64;
}

/// The moving triangles' part of [`closest`]: each ray's hit in `hits` improved by the moving triangles of `motion`
/// it meets at its own time ([`MotionBvh`]), by the kernels' total order. One scalar routine for every kernel, so
/// the merged answer does not depend on the kernel, the packets or the SIMD path; its box and triangle tests are
/// counted into `stats` by the single-ray kernel's rules. Run after [`closest`] on the same batch.
pub fn closest_moving<const COUNT: bool>(
    motion: &MotionBvh,
    how: Traversal,
    rays: &RayStream<'_>,
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    let mut c = TraversalCounters::default();
    let (times, packet) = (rays.time(), rays.packet(0..rays.len()));
    let mut found = 0u64;
    for (i, &time) in times.iter().enumerate() {
        let best = Hit { t: hits.t[i], prim: hits.prim[i] };
        let hit = motion.closest_with(&packet.ray(i), time, best, how.tests, COUNT.then_some(&mut c));
        if hit != best {
            found += u64::from(best.prim == Hit::MISS);
            (hits.t[i], hits.prim[i]) = (hit.t, hit.prim);
        }
    }
    // `closest` counted the static hits; a ray the static part missed and a moving triangle hit is one more.
    stats.hits += found;
    if COUNT {
        stats.box_tests += c.box_tests;
        stats.prim_tests += c.prim_tests;
    }
}

/// The moving triangles' part of [`occluded`]: each ray not yet occluded is occluded when a moving triangle of
/// `motion` lies on it at its own time. As [`closest_moving`], one scalar routine for every kernel.
pub fn occluded_moving<const COUNT: bool>(
    motion: &MotionBvh,
    how: Traversal,
    rays: &RayStream<'_>,
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    let mut c = TraversalCounters::default();
    let (times, packet) = (rays.time(), rays.packet(0..rays.len()));
    for (i, &time) in times.iter().enumerate() {
        if !occluded[i] && motion.occluded_with(&packet.ray(i), time, how.tests, COUNT.then_some(&mut c)) {
            occluded[i] = true;
            stats.hits += 1;
        }
    }
    if COUNT {
        stats.box_tests += c.box_tests;
        stats.prim_tests += c.prim_tests;
    }
}

/// The options of the SIMD packet kernels for `kernel` ([`Kernel::WidePacket`], [`Kernel::Hybrid`]) at the
/// native lane width of `bvh`'s SIMD path; `None` for the other kernels.
fn simd_packets(bvh: &Bvh, kernel: Kernel) -> Option<PacketOptions> {
    matches!(kernel, Kernel::WidePacket | Kernel::Hybrid).then(|| packet_options(bvh, kernel))
}

/// [`Kernel::Hybrid`]'s options for the hybrid, else the pure SIMD packet kernel's, at the native lane width of
/// `bvh`'s SIMD path.
pub fn packet_options(bvh: &Bvh, kernel: Kernel) -> PacketOptions {
    if kernel == Kernel::Hybrid {
        PacketOptions::hybrid(bvh.isa())
    } else {
        PacketOptions::packet(bvh.isa())
    }
}

/// Adds the work of a batch traced in one call, and its rays and packets, to `stats`. A single-ray kernel visits
/// no node as a packet, so `packet_nodes`, `active_lanes` and `lane_slots` stay as they are.
fn add_batch<const COUNT: bool>(
    rays: &RayStream<'_>,
    packets: &[Packet],
    stats: &mut BounceStats,
    c: TraversalCounters,
) {
    if COUNT {
        stats.box_tests += c.box_tests;
        stats.prim_tests += c.prim_tests;
    }
    stats.rays += rays.len() as u64;
    stats.packets += packets.len() as u64;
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
