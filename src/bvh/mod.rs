//! Bounding volume hierarchy over triangles: a binned-SAH build and the traversal kernels.
//!
//! The kernels follow the two traversal styles Boulos et al. (I3D 2007) compare:
//!
//! - **single ray** ([`Bvh::intersect`], [`Bvh::occluded`]): ordered depth-first traversal, both children's boxes
//!   tested at once, the nearer visited first, stacked nodes culled on pop once a closer hit is known;
//! - **packet** ([`Bvh::intersect_packet`], [`Bvh::occluded_packet`]): Wald, Boulos & Shirley, "Ray tracing
//!   deformable scenes using dynamic bounding volume hierarchies" (TOG 2007). A packet descends a node when its
//!   *first active ray* hits the box (the *first-hit test*); otherwise an *interval-arithmetic test* of the whole
//!   packet's bounds may cull the node at once; otherwise the remaining rays are tested one by one to find the
//!   new first active ray.
//!
//! # Exactness
//!
//! For every ray, all kernels (at every packet size and composition) return the same `(t, prim)` bit for bit, and
//! that answer is the one a brute-force loop over all triangles gives with the same [`TriangleTest`]:
//!
//! - each (ray, triangle) test is a pure function of the two, accepting hits within the ray's own `[tnear, tfar]`;
//! - a candidate replaces the current hit iff `t < best.t || (t == best.t && prim < best.prim)` (original triangle
//!   indices), a total order, so the winner does not depend on the order triangles are met;
//! - box culling is conservative: Ize's padded slab test, NaN slabs ignored, and a culling interval slightly wider
//!   than `[tnear, best.t]` (so `entry == best.t` is never culled, nor a box whose face a hit lies on).
//!
//! Triangles with zero area or a non-finite coordinate ([`is_degenerate`]) are left out of the tree: they cannot be
//! hit.
//!
//! # Deforming geometry
//!
//! [`Bvh::refit`] moves a built tree to new corners of the same triangles, keeping its topology; [`Bvh::update`]
//! refits and rebuilds instead when the refit tree's SAH cost has grown past an [`UpdatePolicy`]'s threshold
//! (measured in docs/refit.md). The exactness above holds on refit trees too (`tests/refit.rs`).

mod aabb;
mod build;
pub mod motion;
mod node;
mod packet;
mod refit;
mod single;
mod spatial;
mod triangle;
pub mod wide;

pub use motion::{MotionBvh, ShutterTimes};
pub use node::Node;
pub use refit::{RebuildReason, RefitError, RefitStats, UpdateAction, UpdatePolicy, UpdateReport};
pub use wide::{Bvh4, Bvh8, WideBvh};

use crate::ray::{Hit, PacketRays, Ray};
use aabb::{BoxRule, Conservative, Plain};
use glam::Vec3;
use node::NodePair;
use std::time::Duration;
use triangle::{MollerTrumbore, Tri, TriTest, Watertight};

/// Deepest leaf the build makes; the traversal stacks are sized from it.
pub(crate) const MAX_DEPTH: usize = 64;

/// Which ray/triangle test a traversal call uses. Chosen once per call: each choice is its own monomorphised
/// kernel, so there is no per-triangle branch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TriangleTest {
    /// Woop, Benthin & Wald, "Watertight Ray/Triangle Intersection" (JCGT 2013): no ray slips through a shared
    /// edge or vertex. The default.
    #[default]
    Watertight,
    /// Möller & Trumbore (JGT 1997): the classic test, not watertight.
    MollerTrumbore,
}

/// Which ray/box test a traversal call uses. Like [`TriangleTest`], chosen once per call: each choice is its own
/// monomorphised kernel, so there is no per-box branch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BoxTest {
    /// Ize, "Robust BVH Ray Traversal" (JCGT 2013): the exit distance padded by `2 gamma(3)`, plus boxes seen
    /// enlarged by the triangle test's own error, so no box that holds a hit is ever culled and every kernel gives
    /// every ray the same answer. The default.
    #[default]
    Conservative,
    /// The textbook slab test with no padding at all. Rays grazing a box face or edge can lose hits, and kernels can
    /// then disagree with each other; it exists to measure what conservativeness costs.
    Plain,
}

/// The ray/triangle and ray/box tests of one traversal call: what the `*_with` kernels take. The default is what
/// the plain kernels ([`Bvh::intersect`], ...) run: watertight triangles, conservative boxes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntersectionTests {
    /// The ray/triangle test.
    pub triangle: TriangleTest,
    /// The ray/box test.
    pub boxes: BoxTest,
}

impl From<TriangleTest> for IntersectionTests {
    /// `triangle` with conservative box tests.
    fn from(triangle: TriangleTest) -> Self {
        IntersectionTests { triangle, boxes: BoxTest::Conservative }
    }
}

/// Work counters for profiling. Only the `*_counted` and `*_with` kernels given `Some(counters)` fill them; the
/// plain kernels are separate monomorphisations with the counting compiled out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounters {
    /// Ray/box tests, one per ray per box (the packet kernels' interval-arithmetic test of a whole packet is not
    /// counted: it tests no ray).
    pub box_tests: u64,
    /// Ray/triangle tests, one per ray per triangle tested: the single-ray kernels test every triangle of a leaf
    /// they visit (any-hit stops at the first hit); the packet kernels test each triangle against the open rays of
    /// every group of four they do not cull (from the first active ray's group; any-hit rays close at their hit).
    pub prim_tests: u64,
    /// Node visits by a packet (one per node a packet kernel pops, whatever the packet's size); 0 for the
    /// single-ray kernels.
    pub packet_nodes: u64,
    /// Summed over packet node visits: the rays the packet still carries into the node (from its first active
    /// ray on), so `active_lanes / packet_nodes` is the mean number of rays along per visit; 0 for the single-ray
    /// kernels.
    pub active_lanes: u64,
}

impl std::ops::AddAssign for TraversalCounters {
    fn add_assign(&mut self, o: TraversalCounters) {
        self.box_tests += o.box_tests;
        self.prim_tests += o.prim_tests;
        self.packet_nodes += o.packet_nodes;
        self.active_lanes += o.active_lanes;
    }
}

/// How much work the BVH build puts into the tree. Every quality gives a tree on which every kernel returns the
/// same `(t, triangle)` as brute force, and the same tree whatever the thread count; they differ in build time and
/// in how much traversal the tree costs (measured in `docs/bvh.md`).
///
/// The default is [`BuildQuality::Fast`]: its leaf cost is the one the binary kernels pay (they test a leaf's
/// triangles one by one), and on the conference room's ray sets it traces faster than the other two with every
/// binary kernel, single rays and packets. Medium and High cost leaves in blocks of four, for kernels that test
/// four triangles in one step; pick them for such kernels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BuildQuality {
    /// Binned SAH counting each triangle of a leaf as one test: what the binary kernels do. The default.
    #[default]
    Fast,
    /// Binned SAH counting leaf tests in blocks of four triangles, the width of a wide leaf test (Embree's
    /// `sahBlockSize = 4`): a leaf of three costs what a leaf of four does, so the build stops splitting small
    /// sets a 4-wide leaf test takes in one step anyway. Leaves are about twice as large as Fast's, so the tree
    /// has fewer nodes and builds faster, but the binary kernels test twice the triangles.
    Medium,
    /// Medium plus spatial splits (Stich et al. 2009, with Embree's high-quality limits): a node whose object-split
    /// children overlap may instead be cut by a plane, triangles crossing it referenced on both sides, at most
    /// 1.2 references per triangle over the tree. About twice Medium's build time.
    High,
}

impl BuildQuality {
    /// Every quality: fast, medium, high.
    pub const ALL: [BuildQuality; 3] = [BuildQuality::Fast, BuildQuality::Medium, BuildQuality::High];

    /// The name scene files and the command line use: `fast`, `medium` or `high`.
    pub fn name(self) -> &'static str {
        match self {
            BuildQuality::Fast => "fast",
            BuildQuality::Medium => "medium",
            BuildQuality::High => "high",
        }
    }

    /// The quality called `name` (see [`BuildQuality::name`]).
    pub fn from_name(name: &str) -> Option<BuildQuality> {
        BuildQuality::ALL.into_iter().find(|q| q.name() == name)
    }
}

impl std::fmt::Display for BuildQuality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the build made and how long it took.
///
/// The SAH costs are the expected cost of a random ray that hits the root box, in units of one triangle test:
/// `(sum over interior nodes n of A(n) * C_trav + sum over leaves l of A(l) * C_tri(l)) / A(root)`, with `A` the
/// surface area, `C_trav = 1` (testing a node's two children), and `C_tri(l)` the number of triangles of leaf
/// `l` ([`BuildStats::sah_cost`], the binary kernels' cost) or of blocks of four ([`BuildStats::sah_block_cost`],
/// the wide kernels' leaf test). A root of zero area gives 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BuildStats {
    /// Triangles given to the build.
    pub triangles: usize,
    /// Of those, left out of the tree: zero area or a non-finite coordinate.
    pub degenerate: usize,
    /// Triangle references in the leaves: `triangles - degenerate` plus those spatial splits added.
    pub references: usize,
    /// Nodes in the tree (interior and leaves).
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Depth of the deepest leaf (the root has depth 0).
    pub max_depth: usize,
    /// SAH cost, leaves counted per triangle (see above).
    pub sah_cost: f32,
    /// SAH cost, leaves counted per block of four triangles (see above).
    pub sah_block_cost: f32,
    /// The quality built at.
    pub quality: BuildQuality,
    /// Wall-clock build time.
    pub build_time: Duration,
}

impl BuildStats {
    /// References per triangle in the tree: 1 without spatial splits, at most 1.2 with them (1 for a tree
    /// without triangles).
    pub fn replication(&self) -> f64 {
        let tris = self.triangles - self.degenerate;
        if tris == 0 {
            1.0
        } else {
            self.references as f64 / tris as f64
        }
    }
}

/// True when a triangle can never be hit and is left out of the BVH: a non-finite coordinate, or zero area
/// (the cross product of its edges, computed in double precision, is exactly zero).
pub fn is_degenerate(t: &[Vec3; 3]) -> bool {
    if !(t[0].is_finite() && t[1].is_finite() && t[2].is_finite()) {
        return true;
    }
    let a = t[0].as_dvec3();
    let n = (t[1].as_dvec3() - a).cross(t[2].as_dvec3() - a);
    n == glam::DVec3::ZERO
}

/// A BVH over a triangle list, with triangles stored in leaf order. Hits report indices into the list given to
/// [`Bvh::build`].
#[derive(Clone, Debug)]
pub struct Bvh {
    /// Sibling pairs; the root is `pairs[0].0[0]`.
    pairs: Vec<NodePair>,
    tris: Vec<Tri>,
    /// Largest coordinate magnitude in the tree, for the culling slack (see `RayPre::new`).
    scale: f32,
    stats: BuildStats,
    /// The triangles the build left out as degenerate (increasing): [`Bvh::refit`] cannot place them.
    dropped: Vec<u32>,
    /// The wide tree of [`Bvh::wide`], collapsed from this one on first use.
    wide: std::sync::OnceLock<Bvh8>,
    /// The SIMD path of the wide tree's kernels ([`Bvh::set_isa`]).
    arch: crate::simd::Arch,
}

impl Bvh {
    /// Builds a BVH over `triangles` at the default [`BuildQuality`]; see [`Bvh::build_with`].
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        Bvh::build_with(triangles, BuildQuality::default())
    }

    /// Builds a BVH over `triangles` at `quality` (binned SAH, in parallel on the current rayon pool). The tree is
    /// the same whatever the number of threads. An empty list (or one of degenerate triangles only) gives a BVH
    /// that hits nothing.
    pub fn build_with(triangles: &[[Vec3; 3]], quality: BuildQuality) -> Bvh {
        let b = build::build(triangles, quality);
        Bvh {
            pairs: b.pairs,
            tris: b.tris,
            scale: b.scale,
            stats: b.stats,
            dropped: b.dropped,
            wide: std::sync::OnceLock::new(),
            arch: crate::simd::Arch::from_env_or_best(),
        }
    }

    /// This tree as a BVH8 ([`wide`]), collapsed on first use (not by [`Bvh::build`]: only the wide kernels need
    /// it); its kernels run on the SIMD path [`Bvh::isa`].
    pub fn wide(&self) -> &Bvh8 {
        self.wide.get_or_init(|| Bvh8::from_bvh_on(self, self.arch))
    }

    /// Runs the wide kernels on the SIMD path `isa` (the default is `RAYSTREAM_ISA` when valid, else the widest
    /// the CPU has). Answers do not depend on it, only speed.
    ///
    /// # Errors
    /// If this CPU cannot run `isa`.
    pub fn set_isa(&mut self, isa: crate::simd::Isa) -> crate::Result<()> {
        self.arch = crate::simd::Arch::require(isa)?;
        if let Some(w) = self.wide.get_mut() {
            w.set_arch(self.arch);
        }
        Ok(())
    }

    /// The SIMD path the wide kernels run on.
    pub fn isa(&self) -> crate::simd::Isa {
        self.arch.isa()
    }

    /// Per-ray traversal data for this tree and box tests `B`.
    #[inline(always)]
    pub(crate) fn pre<B: BoxRule>(&self, ray: &Ray) -> triangle::RayPre {
        triangle::RayPre::new::<B>(ray, self.scale)
    }

    /// Statistics of the build.
    pub fn stats(&self) -> &BuildStats {
        &self.stats
    }

    /// Node `i`; the root is node 0 and an interior node's children are `index` and `index + 1`.
    ///
    /// # Panics
    /// If `i` is out of range (`2 * pairs`): only indices read from the tree itself are valid.
    #[inline(always)]
    pub fn node(&self, i: u32) -> &Node {
        &self.pairs[i as usize >> 1].0[i as usize & 1]
    }

    /// Both children of an interior node whose `index` is `first`.
    #[inline(always)]
    pub(crate) fn children(&self, first: u32) -> &[Node; 2] {
        &self.pairs[first as usize >> 1].0
    }

    /// The indices (into the list given to the build) of the triangles leaf `leaf` references, in leaf order; empty
    /// for an interior node. With spatial splits a triangle may be referenced by several leaves.
    ///
    /// # Panics
    /// If `leaf` is not a node of this tree.
    pub fn leaf_triangles(&self, leaf: &Node) -> impl Iterator<Item = u32> + '_ {
        let first = leaf.index as usize;
        let count = leaf.count() as usize;
        self.tris.get(first..first + count).unwrap_or(&[]).iter().map(|t| t.id)
    }

    /// True when the tree holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The closest hit of `ray` (watertight test), or [`Hit::NONE`].
    pub fn intersect(&self, ray: &Ray) -> Hit {
        single::traverse::<Watertight, Conservative, false, false>(self, ray, &mut TraversalCounters::default())
    }

    /// [`Bvh::intersect`], adding the work done to `counters`.
    pub fn intersect_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> Hit {
        single::traverse::<Watertight, Conservative, true, false>(self, ray, counters)
    }

    /// The closest hit of `ray` with the given tests, counting the work when `counters` is given.
    pub fn intersect_with(&self, ray: &Ray, tests: IntersectionTests, counters: Option<&mut TraversalCounters>) -> Hit {
        dispatch(SingleRay::<false>(self, ray), tests, counters)
    }

    /// True when anything lies on `ray` within `[tnear, tfar]` (watertight test). Stops at the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        single::traverse::<Watertight, Conservative, false, true>(self, ray, &mut TraversalCounters::default()).is_hit()
    }

    /// [`Bvh::occluded`], adding the work done to `counters`.
    pub fn occluded_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> bool {
        single::traverse::<Watertight, Conservative, true, true>(self, ray, counters).is_hit()
    }

    /// [`Bvh::occluded`] with the given tests, counting the work when `counters` is given.
    pub fn occluded_with(&self, ray: &Ray, tests: IntersectionTests, counters: Option<&mut TraversalCounters>) -> bool {
        dispatch(SingleRay::<true>(self, ray), tests, counters).is_hit()
    }

    /// Closest hits of a packet (watertight test): ray `i`'s hit distance goes to `t[i]` (`+inf` on a miss) and
    /// its triangle to `prim[i]` ([`Hit::MISS`] on a miss). Any length works; packets longer than
    /// [`MAX_PACKET`](crate::ray::MAX_PACKET) are traced in consecutive packets of that size.
    ///
    /// # Panics
    /// If the slices of `rays`, `t` and `prim` differ in length.
    pub fn intersect_packet(&self, rays: PacketRays, t: &mut [f32], prim: &mut [u32]) {
        packet::closest::<Watertight, Conservative, false>(self, rays, t, prim, &mut TraversalCounters::default())
    }

    /// [`Bvh::intersect_packet`], adding the work done to `counters`.
    pub fn intersect_packet_counted(
        &self,
        rays: PacketRays,
        t: &mut [f32],
        prim: &mut [u32],
        counters: &mut TraversalCounters,
    ) {
        packet::closest::<Watertight, Conservative, true>(self, rays, t, prim, counters)
    }

    /// [`Bvh::intersect_packet`] with the given tests, counting the work when `counters` is given.
    pub fn intersect_packet_with(
        &self,
        rays: PacketRays,
        t: &mut [f32],
        prim: &mut [u32],
        tests: IntersectionTests,
        counters: Option<&mut TraversalCounters>,
    ) {
        dispatch(ClosestPacket(self, rays, t, prim), tests, counters)
    }

    /// Occlusion of a packet (watertight test): `occluded[i]` is true when anything lies on ray `i` within its
    /// interval. Any length works, as for [`Bvh::intersect_packet`].
    ///
    /// # Panics
    /// If the slices of `rays` and `occluded` differ in length.
    pub fn occluded_packet(&self, rays: PacketRays, occluded: &mut [bool]) {
        packet::occluded::<Watertight, Conservative, false>(self, rays, occluded, &mut TraversalCounters::default())
    }

    /// [`Bvh::occluded_packet`], adding the work done to `counters`.
    pub fn occluded_packet_counted(&self, rays: PacketRays, occluded: &mut [bool], counters: &mut TraversalCounters) {
        packet::occluded::<Watertight, Conservative, true>(self, rays, occluded, counters)
    }

    /// [`Bvh::occluded_packet`] with the given tests, counting the work when `counters` is given.
    pub fn occluded_packet_with(
        &self,
        rays: PacketRays,
        occluded: &mut [bool],
        tests: IntersectionTests,
        counters: Option<&mut TraversalCounters>,
    ) {
        dispatch(OccludedPacket(self, rays, occluded), tests, counters)
    }
}

/// A traversal call whose triangle test, box test and counting are type parameters: [`dispatch`] turns their
/// run-time choice into one of eight monomorphised kernels.
trait Kernel {
    type Out;
    fn run<T: TriTest, B: BoxRule, const COUNT: bool>(self, counters: &mut TraversalCounters) -> Self::Out;
}

/// Runs `kernel` with `tests` and `counters` as chosen at run time; decided once per call.
#[inline(always)]
fn dispatch<K: Kernel>(kernel: K, tests: IntersectionTests, counters: Option<&mut TraversalCounters>) -> K::Out {
    fn counting<K: Kernel, T: TriTest, B: BoxRule>(k: K, counters: Option<&mut TraversalCounters>) -> K::Out {
        match counters {
            Some(c) => k.run::<T, B, true>(c),
            None => k.run::<T, B, false>(&mut TraversalCounters::default()),
        }
    }
    fn boxes<K: Kernel, T: TriTest>(k: K, boxes: BoxTest, counters: Option<&mut TraversalCounters>) -> K::Out {
        match boxes {
            BoxTest::Conservative => counting::<K, T, Conservative>(k, counters),
            BoxTest::Plain => counting::<K, T, Plain>(k, counters),
        }
    }
    match tests.triangle {
        TriangleTest::Watertight => boxes::<K, Watertight>(kernel, tests.boxes, counters),
        TriangleTest::MollerTrumbore => boxes::<K, MollerTrumbore>(kernel, tests.boxes, counters),
    }
}

/// [`single::traverse`] of one ray; `ANY` for occlusion.
struct SingleRay<'a, const ANY: bool>(&'a Bvh, &'a Ray);

impl<const ANY: bool> Kernel for SingleRay<'_, ANY> {
    type Out = Hit;
    fn run<T: TriTest, B: BoxRule, const COUNT: bool>(self, c: &mut TraversalCounters) -> Hit {
        single::traverse::<T, B, COUNT, ANY>(self.0, self.1, c)
    }
}

/// [`packet::closest`].
struct ClosestPacket<'a, 'r>(&'a Bvh, PacketRays<'r>, &'a mut [f32], &'a mut [u32]);

impl Kernel for ClosestPacket<'_, '_> {
    type Out = ();
    fn run<T: TriTest, B: BoxRule, const COUNT: bool>(self, c: &mut TraversalCounters) {
        packet::closest::<T, B, COUNT>(self.0, self.1, self.2, self.3, c)
    }
}

/// [`packet::occluded`].
struct OccludedPacket<'a, 'r>(&'a Bvh, PacketRays<'r>, &'a mut [bool]);

impl Kernel for OccludedPacket<'_, '_> {
    type Out = ();
    fn run<T: TriTest, B: BoxRule, const COUNT: bool>(self, c: &mut TraversalCounters) {
        packet::occluded::<T, B, COUNT>(self.0, self.1, self.2, c)
    }
}

/// One ray/triangle test, exactly as the kernels run it: the hit distance if `ray` hits `triangle` within
/// `[tnear, tfar]`. Degenerate triangles are tested like any other here (the BVH leaves them out).
pub fn intersect_triangle(ray: &Ray, triangle: &[Vec3; 3], test: TriangleTest) -> Option<f32> {
    let pre = triangle::RayPre::new::<Conservative>(ray, 0.0);
    let tri = Tri::new(triangle, 0);
    match test {
        TriangleTest::Watertight => Watertight::intersect(&pre, &tri),
        TriangleTest::MollerTrumbore => MollerTrumbore::intersect(&pre, &tri),
    }
}

/// Brute force: the closest hit over every non-degenerate triangle of `triangles`, with the kernels' test and tie
/// rule. The reference the kernels are tested against; linear in the triangle count.
pub fn brute_force_intersect(triangles: &[[Vec3; 3]], ray: &Ray, test: TriangleTest) -> Hit {
    match test {
        TriangleTest::Watertight => single::brute_force::<Watertight, false>(triangles, ray),
        TriangleTest::MollerTrumbore => single::brute_force::<MollerTrumbore, false>(triangles, ray),
    }
}

/// Brute force any-hit over every non-degenerate triangle of `triangles`: the reference for [`Bvh::occluded`].
pub fn brute_force_occluded(triangles: &[[Vec3; 3]], ray: &Ray, test: TriangleTest) -> bool {
    match test {
        TriangleTest::Watertight => single::brute_force::<Watertight, true>(triangles, ray).is_hit(),
        TriangleTest::MollerTrumbore => single::brute_force::<MollerTrumbore, true>(triangles, ray).is_hit(),
    }
}
