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
    /// The fastest kernel for the work ([`Kernel::resolve`] with a [`Workload`]): [`Kernel::Hybrid`] for packets
    /// of at least [`HYBRID_AUTO_MIN`] coherent rays, [`Kernel::Wide`] for smaller packets, single rays and
    /// incoherent ones, [`Kernel::Packet`] for tests other than the default (docs/kernels.md has the figures).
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

    /// The kernel that runs `work`: [`Kernel::Auto`] made concrete (never `Auto`), any other kernel checked.
    ///
    /// `auto` is where the measurements put it (docs/kernels.md, "Packets and the hybrid"): the hybrid beats the
    /// single-ray BVH8 kernel on coherent packets of 4x4 and more (trace: 1.1-1.45x on camera, mirror and shadow
    /// rays; full WRT renders 1.06x / 1.09x / 1.11x at 4x4 / 8x8 / 16x16), and loses on 2x2 packets (0.57-0.90x)
    /// and on packets of diffuse bounces (about 0.91x, its per-packet setup paid before they go ray by ray). So
    /// packets smaller than [`HYBRID_AUTO_MIN`] rays, single rays and incoherent packets get [`Kernel::Wide`];
    /// tests other than the default get the binary packet kernel, the only fast one that runs them.
    ///
    /// # Errors
    /// [`Error::Setting`] for a BVH8 kernel ([`Kernel::Wide`], [`Kernel::WidePacket`], [`Kernel::Hybrid`]) with
    /// tests it does not run.
    pub fn resolve(self, work: Workload) -> Result<Kernel> {
        let tests = work.tests;
        let default_tests = tests == IntersectionTests::default();
        match self {
            Kernel::Auto if !default_tests => Ok(Kernel::Packet),
            Kernel::Auto if work.packet_rays >= HYBRID_AUTO_MIN && work.coherent => Ok(Kernel::Hybrid),
            Kernel::Auto => Ok(Kernel::Wide),
            Kernel::Wide | Kernel::WidePacket | Kernel::Hybrid if !default_tests => Err(Error::Setting(format!(
                "the {self} kernel runs only the watertight triangle test with conservative boxes, not {:?} with {:?}",
                tests.triangle, tests.boxes
            ))),
            k => Ok(k),
        }
    }
}

/// The smallest packet, in rays, for which `auto` picks [`Kernel::Hybrid`]: 4x4. At 2x2 one lane group is half
/// an AVX register and the per-packet setup is paid for four rays; the hybrid was slower than the single-ray
/// kernel there on every ray set measured (docs/kernels.md).
pub const HYBRID_AUTO_MIN: usize = 16;

/// What [`Kernel::Auto`] resolves from: the tests and what the traced packets are like.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Workload {
    /// The ray/triangle and ray/box tests every traversal runs.
    pub tests: IntersectionTests,
    /// The most rays a traced packet holds: 1 when every ray is traced alone (the single policy, `--packet 1x1`).
    pub packet_rays: usize,
    /// Whether the packets' rays mostly share their direction signs (camera, shadow and mirror rays), where
    /// packets pay; false for packets of diffuse bounces, which the hybrid would only send ray by ray.
    pub coherent: bool,
}

impl Workload {
    /// Coherent packets of at most `packet_rays` rays, with the default tests.
    pub fn packets(packet_rays: usize) -> Workload {
        Workload { tests: IntersectionTests::default(), packet_rays, coherent: true }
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

/// How the traversals of a render run: the kernel, resolved ([`Kernel::resolve`]: never `Auto`), and
/// the ray/triangle and ray/box tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Traversal {
    /// The kernel.
    pub kernel: Kernel,
    /// The tests.
    pub tests: IntersectionTests,
}

/// The traverse stage's closest hits for a batch: every ray in `rays` against the static triangles of `bvh`
/// ([`closest`]), then, when `motion` holds moving triangles, against those at the ray's time ([`closest_moving`]),
/// into `hits`. The render and its trace-only replay ([`crate::replay`]) both call this, so they cannot traverse
/// differently.
pub fn closest_all<const COUNT: bool>(
    bvh: &Bvh,
    motion: Option<&MotionBvh>,
    how: Traversal,
    rays: &RayStream<'_>,
    packets: &[Packet],
    hits: &mut HitStream<'_>,
    stats: &mut BounceStats,
) {
    closest::<COUNT>(bvh, how, rays, packets, hits, stats);
    if let Some(motion) = motion {
        closest_moving::<COUNT>(motion, how, rays, hits, stats);
    }
}

/// The traverse stage's occlusion answers for a batch of shadow rays: [`occluded`] on the static triangles, then
/// [`occluded_moving`] when `motion` holds moving triangles, into `occluded`. Like [`closest_all`], the one call of
/// the render and of its replay.
pub fn occluded_all<const COUNT: bool>(
    bvh: &Bvh,
    motion: Option<&MotionBvh>,
    how: Traversal,
    rays: &RayStream<'_>,
    packets: &[Packet],
    occluded: &mut BVec<'_, bool>,
    stats: &mut BounceStats,
) {
    self::occluded::<COUNT>(bvh, how, rays, packets, occluded, stats);
    if let Some(motion) = motion {
        occluded_moving::<COUNT>(motion, how, rays, occluded, stats);
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{BoxTest, TriangleTest};
    use crate::generate::PacketShape;
    use crate::policy::Policy;
    use crate::render::RenderOptions;

    fn coherent(packet_rays: usize) -> Workload {
        Workload::packets(packet_rays)
    }

    /// `auto` where the measurements put it; never `auto` itself; the other kernels stay as asked.
    #[test]
    fn auto_resolves_by_packet_size_coherence_and_tests() {
        let resolve = |w| Kernel::Auto.resolve(w).unwrap();
        assert_eq!(resolve(coherent(16)), Kernel::Hybrid);
        assert_eq!(resolve(coherent(64)), Kernel::Hybrid);
        assert_eq!(resolve(coherent(256)), Kernel::Hybrid);
        assert_eq!(resolve(coherent(HYBRID_AUTO_MIN - 1)), Kernel::Wide);
        assert_eq!(resolve(coherent(4)), Kernel::Wide);
        assert_eq!(resolve(coherent(1)), Kernel::Wide);
        assert_eq!(resolve(Workload { coherent: false, ..coherent(64) }), Kernel::Wide);
        let moller = IntersectionTests { triangle: TriangleTest::MollerTrumbore, boxes: BoxTest::default() };
        assert_eq!(resolve(Workload { tests: moller, ..coherent(64) }), Kernel::Packet);
        assert_eq!(resolve(Workload { tests: moller, ..coherent(1) }), Kernel::Packet);
        for k in Kernel::ALL.into_iter().filter(|&k| k != Kernel::Auto) {
            assert_eq!(k.resolve(coherent(1)).unwrap(), k);
            assert_eq!(k.resolve(Workload { coherent: false, ..coherent(64) }).unwrap(), k);
        }
        for k in [Kernel::Wide, Kernel::WidePacket, Kernel::Hybrid] {
            assert!(k.resolve(Workload { tests: moller, ..coherent(64) }).is_err(), "{k}");
        }
    }

    /// A render's `auto` by its packet and policy: the hybrid for ray-type and runs packets of 4x4 and more, the
    /// single-ray BVH8 kernel for smaller packets and the single policy, in either layout.
    #[test]
    fn a_render_resolves_auto_by_packet_and_policy() {
        let shape = |width, height| PacketShape { width, height };
        let with = |packet, layout| RenderOptions { packet, layout, ..RenderOptions::default() };
        for layout in [crate::generate::PacketLayout::Pixels, crate::generate::PacketLayout::Samples] {
            for (packet, policy, kernel) in [
                (shape(8, 8), Policy::RayType, Kernel::Hybrid),
                (shape(4, 4), Policy::Runs, Kernel::Hybrid),
                (shape(16, 16), Policy::RayType, Kernel::Hybrid),
                (shape(32, 8), Policy::Runs, Kernel::Hybrid),
                (shape(2, 2), Policy::RayType, Kernel::Wide),
                (shape(1, 1), Policy::RayType, Kernel::Wide),
                (shape(8, 8), Policy::Single, Kernel::Wide),
                (shape(16, 16), Policy::Single, Kernel::Wide),
            ] {
                let options = with(packet, layout);
                assert_eq!(options.resolved_kernel(&policy), kernel, "{packet} {policy:?} {layout}");
                assert_eq!(options.resolved_kernel_checked(&policy).unwrap(), kernel);
            }
        }
        let moller = RenderOptions { triangle_test: TriangleTest::MollerTrumbore, ..RenderOptions::default() };
        assert_eq!(moller.resolved_kernel(&Policy::RayType), Kernel::Packet);
        let hybrid = RenderOptions { kernel: Kernel::Hybrid, ..with(shape(1, 1), Default::default()) };
        assert_eq!(hybrid.resolved_kernel(&Policy::Single), Kernel::Hybrid, "an explicit kernel is kept");
    }

    /// `trace`'s `auto` by the ray set: coherent when at least half of its packets share direction signs.
    #[test]
    fn a_ray_set_is_coherent_when_half_its_packets_share_signs() {
        use crate::ray::Ray;
        use glam::Vec3;
        let ray = |d: Vec3| Ray { origin: Vec3::ZERO, direction: d, tnear: 0.0, tfar: f32::INFINITY };
        let down = vec![ray(Vec3::new(0.1, 0.2, -1.0)); 64];
        let w = crate::trace::workload(&down, 16);
        assert_eq!((w.packet_rays, w.coherent), (16, true));
        assert_eq!(crate::trace::resolve_for(Kernel::Auto, &down, 16).unwrap(), Kernel::Hybrid);
        assert_eq!(crate::trace::resolve_for(Kernel::Auto, &down, 4).unwrap(), Kernel::Wide);
        // A set smaller than a packet is one packet of its size.
        assert_eq!(crate::trace::workload(&down[..8], 16).packet_rays, 8);
        assert_eq!(crate::trace::resolve_for(Kernel::Auto, &down[..8], 16).unwrap(), Kernel::Wide);
        // Two of four packets with one ray flipped in x: still half coherent; three of four: not.
        let mut mixed = down.clone();
        for p in [0, 1] {
            mixed[16 * p + 5].direction.x = -0.1;
        }
        assert!(crate::trace::workload(&mixed, 16).coherent);
        mixed[16 * 2 + 9].direction.y = -0.2;
        assert!(!crate::trace::workload(&mixed, 16).coherent);
        assert_eq!(crate::trace::resolve_for(Kernel::Auto, &mixed, 16).unwrap(), Kernel::Wide);
        // A negative zero is a sign, as the kernels' reciprocals see it.
        let mut zero = down.clone();
        zero[3].direction.x = -0.0;
        zero[3 + 16].direction.x = -0.0;
        zero[3 + 32].direction.x = -0.0;
        assert!(!crate::trace::workload(&zero, 16).coherent);
    }
}
