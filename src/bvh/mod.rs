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

mod aabb;
mod build;
mod node;
mod packet;
mod single;
mod triangle;
pub mod wide;

pub use node::Node;
pub use wide::{Bvh4, Bvh8, WideBvh};

use crate::ray::{Hit, PacketRays, Ray};
use glam::Vec3;
use node::NodePair;
use std::time::Duration;
use triangle::{MollerTrumbore, Tri, Watertight};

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

/// Which ray/box test traversal uses. Stored with the tree ([`Bvh::with_box_test`]) and read once per traversal
/// call, when the per-ray data are set up; the per-box code is the same either way.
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

/// Work counters for profiling. Only the `*_counted` and `*_with` kernels given `Some(counters)` fill them; the
/// plain kernels are separate monomorphisations with the counting compiled out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounters {
    /// Ray/box tests, one per ray per box.
    pub box_tests: u64,
    /// Ray/triangle tests, one per ray per triangle.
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

/// What the build made and how long it took.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BuildStats {
    /// Triangles given to the build.
    pub triangles: usize,
    /// Of those, left out of the tree: zero area or a non-finite coordinate.
    pub degenerate: usize,
    /// Nodes in the tree (interior and leaves).
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Depth of the deepest leaf (the root has depth 0).
    pub max_depth: usize,
    /// Wall-clock build time.
    pub build_time: Duration,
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
    /// The box test of every traversal of this tree.
    boxes: BoxTest,
    stats: BuildStats,
}

impl Bvh {
    /// Builds a BVH over `triangles` (binned SAH, in parallel on the current rayon pool). The tree is the same
    /// whatever the number of threads. An empty list (or one of degenerate triangles only) gives a BVH that hits
    /// nothing.
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        let b = build::build(triangles);
        Bvh { pairs: b.pairs, tris: b.tris, scale: b.scale, boxes: BoxTest::Conservative, stats: b.stats }
    }

    /// This tree with every traversal using `boxes` (the tree itself is unchanged).
    pub fn with_box_test(mut self, boxes: BoxTest) -> Bvh {
        self.boxes = boxes;
        self
    }

    /// The box test traversals of this tree use.
    pub fn box_test(&self) -> BoxTest {
        self.boxes
    }

    /// Per-ray traversal data for this tree.
    #[inline(always)]
    pub(crate) fn pre(&self, ray: &Ray) -> triangle::RayPre {
        triangle::RayPre::with_boxes(ray, self.scale, self.boxes)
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

    /// True when the tree holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The closest hit of `ray` (watertight test), or [`Hit::NONE`].
    pub fn intersect(&self, ray: &Ray) -> Hit {
        single::intersect::<Watertight, false>(self, ray, &mut TraversalCounters::default())
    }

    /// [`Bvh::intersect`], adding the work done to `counters`.
    pub fn intersect_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> Hit {
        single::intersect::<Watertight, true>(self, ray, counters)
    }

    /// The closest hit of `ray` with the given triangle test, counting the work when `counters` is given.
    pub fn intersect_with(&self, ray: &Ray, test: TriangleTest, counters: Option<&mut TraversalCounters>) -> Hit {
        match (test, counters) {
            (TriangleTest::Watertight, None) => self.intersect(ray),
            (TriangleTest::Watertight, Some(c)) => single::intersect::<Watertight, true>(self, ray, c),
            (TriangleTest::MollerTrumbore, None) => {
                single::intersect::<MollerTrumbore, false>(self, ray, &mut TraversalCounters::default())
            }
            (TriangleTest::MollerTrumbore, Some(c)) => single::intersect::<MollerTrumbore, true>(self, ray, c),
        }
    }

    /// True when anything lies on `ray` within `[tnear, tfar]` (watertight test). Stops at the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        single::occluded::<Watertight, false>(self, ray, &mut TraversalCounters::default())
    }

    /// [`Bvh::occluded`], adding the work done to `counters`.
    pub fn occluded_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> bool {
        single::occluded::<Watertight, true>(self, ray, counters)
    }

    /// [`Bvh::occluded`] with the given triangle test, counting the work when `counters` is given.
    pub fn occluded_with(&self, ray: &Ray, test: TriangleTest, counters: Option<&mut TraversalCounters>) -> bool {
        match (test, counters) {
            (TriangleTest::Watertight, None) => self.occluded(ray),
            (TriangleTest::Watertight, Some(c)) => single::occluded::<Watertight, true>(self, ray, c),
            (TriangleTest::MollerTrumbore, None) => {
                single::occluded::<MollerTrumbore, false>(self, ray, &mut TraversalCounters::default())
            }
            (TriangleTest::MollerTrumbore, Some(c)) => single::occluded::<MollerTrumbore, true>(self, ray, c),
        }
    }

    /// Closest hits of a packet (watertight test): ray `i`'s hit distance goes to `t[i]` (`+inf` on a miss) and
    /// its triangle to `prim[i]` ([`Hit::MISS`] on a miss). Any length works; packets longer than
    /// [`MAX_PACKET`](crate::ray::MAX_PACKET) are traced in consecutive packets of that size.
    ///
    /// # Panics
    /// If the slices of `rays`, `t` and `prim` differ in length.
    pub fn intersect_packet(&self, rays: PacketRays, t: &mut [f32], prim: &mut [u32]) {
        packet::intersect::<Watertight, false>(self, rays, t, prim, &mut TraversalCounters::default())
    }

    /// [`Bvh::intersect_packet`], adding the work done to `counters`.
    pub fn intersect_packet_counted(
        &self,
        rays: PacketRays,
        t: &mut [f32],
        prim: &mut [u32],
        counters: &mut TraversalCounters,
    ) {
        packet::intersect::<Watertight, true>(self, rays, t, prim, counters)
    }

    /// [`Bvh::intersect_packet`] with the given triangle test, counting the work when `counters` is given.
    pub fn intersect_packet_with(
        &self,
        rays: PacketRays,
        t: &mut [f32],
        prim: &mut [u32],
        test: TriangleTest,
        counters: Option<&mut TraversalCounters>,
    ) {
        let mut none = TraversalCounters::default();
        match (test, counters) {
            (TriangleTest::Watertight, None) => packet::intersect::<Watertight, false>(self, rays, t, prim, &mut none),
            (TriangleTest::Watertight, Some(c)) => packet::intersect::<Watertight, true>(self, rays, t, prim, c),
            (TriangleTest::MollerTrumbore, None) => {
                packet::intersect::<MollerTrumbore, false>(self, rays, t, prim, &mut none)
            }
            (TriangleTest::MollerTrumbore, Some(c)) => {
                packet::intersect::<MollerTrumbore, true>(self, rays, t, prim, c)
            }
        }
    }

    /// Occlusion of a packet (watertight test): `occluded[i]` is true when anything lies on ray `i` within its
    /// interval. Any length works, as for [`Bvh::intersect_packet`].
    ///
    /// # Panics
    /// If the slices of `rays` and `occluded` differ in length.
    pub fn occluded_packet(&self, rays: PacketRays, occluded: &mut [bool]) {
        packet::occluded::<Watertight, false>(self, rays, occluded, &mut TraversalCounters::default())
    }

    /// [`Bvh::occluded_packet`], adding the work done to `counters`.
    pub fn occluded_packet_counted(&self, rays: PacketRays, occluded: &mut [bool], counters: &mut TraversalCounters) {
        packet::occluded::<Watertight, true>(self, rays, occluded, counters)
    }

    /// [`Bvh::occluded_packet`] with the given triangle test, counting the work when `counters` is given.
    pub fn occluded_packet_with(
        &self,
        rays: PacketRays,
        occluded: &mut [bool],
        test: TriangleTest,
        counters: Option<&mut TraversalCounters>,
    ) {
        let mut none = TraversalCounters::default();
        match (test, counters) {
            (TriangleTest::Watertight, None) => packet::occluded::<Watertight, false>(self, rays, occluded, &mut none),
            (TriangleTest::Watertight, Some(c)) => packet::occluded::<Watertight, true>(self, rays, occluded, c),
            (TriangleTest::MollerTrumbore, None) => {
                packet::occluded::<MollerTrumbore, false>(self, rays, occluded, &mut none)
            }
            (TriangleTest::MollerTrumbore, Some(c)) => {
                packet::occluded::<MollerTrumbore, true>(self, rays, occluded, c)
            }
        }
    }
}

/// One ray/triangle test, exactly as the kernels run it: the hit distance if `ray` hits `triangle` within
/// `[tnear, tfar]`. Degenerate triangles are tested like any other here (the BVH leaves them out).
pub fn intersect_triangle(ray: &Ray, triangle: &[Vec3; 3], test: TriangleTest) -> Option<f32> {
    let pre = triangle::RayPre::new(ray, 0.0);
    let tri = Tri::new(triangle, 0);
    match test {
        TriangleTest::Watertight => <Watertight as triangle::TriTest>::intersect(&pre, &tri),
        TriangleTest::MollerTrumbore => <MollerTrumbore as triangle::TriTest>::intersect(&pre, &tri),
    }
}

/// Brute force: the closest hit over every non-degenerate triangle of `triangles`, with the kernels' test and tie
/// rule. The reference the kernels are tested against; linear in the triangle count.
pub fn brute_force_intersect(triangles: &[[Vec3; 3]], ray: &Ray, test: TriangleTest) -> Hit {
    match test {
        TriangleTest::Watertight => single::brute_force::<Watertight>(triangles, ray),
        TriangleTest::MollerTrumbore => single::brute_force::<MollerTrumbore>(triangles, ray),
    }
}

/// Brute force any-hit over every non-degenerate triangle of `triangles`: the reference for [`Bvh::occluded`].
pub fn brute_force_occluded(triangles: &[[Vec3; 3]], ray: &Ray, test: TriangleTest) -> bool {
    match test {
        TriangleTest::Watertight => single::brute_force_occluded::<Watertight>(triangles, ray),
        TriangleTest::MollerTrumbore => single::brute_force_occluded::<MollerTrumbore>(triangles, ray),
    }
}
