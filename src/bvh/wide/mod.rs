//! Wide BVHs (4 or 8 children per node) collapsed from the binary SAH tree, and their SIMD single-ray kernels.
//!
//! [`Bvh8`] and [`Bvh4`] are built from a [`Bvh`] by [`WideBvh::from_bvh`]: the binary tree is collapsed top-down,
//! each wide node adopting, among its candidate children, the interior one with the largest surface area until it
//! has `N` (tinybvh's `MBVH::ConvertFrom`). Every box of the wide tree is a box of the binary tree, bit for bit.
//!
//! # Layout
//!
//! One layout serves every ISA path (the SSE path runs an 8-wide node as two 4-lane halves):
//!
//! - **Nodes** ([`WideNode`], `#[repr(C, align(64))]`): the child boxes in structure-of-arrays form,
//!   `planes[k][lane]` with `k = 0, 1, 2` the lower x, y, z bounds and `k = 3, 4, 5` the upper ones, then the
//!   `N` child references. A BVH8 node is 256 bytes (four cache lines), a BVH4 node 128. A ray picks its entry and
//!   exit planes once per traversal from its direction signs (`k = axis` or `axis + 3`), so a node test loads six
//!   plane vectors and swaps nothing. Empty slots have an inverted box (`+inf` lower, `-inf` upper bounds), which
//!   every finite ray misses, and the reference [`ChildRef::EMPTY`], which names no triangles, so kernels need no
//!   valid-lane mask. Node 0 is the root; it is always an interior node (a single-leaf tree has a root with one
//!   child).
//! - **Child references** ([`ChildRef`], 64 bits): an interior child is its node index (high word 0); a leaf is
//!   `count << 32 | first_block`, with `count >= 1` its number of triangles.
//! - **Leaves** are runs of [`TriBlock`]s: four triangles in structure-of-arrays form, `v[corner][axis][lane]`
//!   (the three corners as stored, not edges, because the watertight test works on corners), and the four
//!   triangles' original indices. A leaf's triangles fill `ceil(count / 4)` consecutive blocks; the last block's
//!   unused lanes repeat its last triangle, so a kernel tests whole blocks and never masks lanes (a repeated
//!   triangle gives the same `(t, index)` twice, which the tie rule makes harmless).
//!
//! A packet kernel reads the same arrays: a node's six plane vectors splat per lane of rays, and a block's corners
//! broadcast per triangle.
//!
//! # Kernels
//!
//! Closest hit and any hit, one ray at a time ([`Bvh8::intersect`], [`Bvh8::occluded`]) or over a batch with a
//! single dispatch ([`Bvh8::intersect_batch`], [`Bvh8::occluded_batch`]). A node step tests all children's boxes in
//! one SIMD step, orders the hit children by entry distance (nearest visited first, the others pushed with their
//! entry distance), and culls popped entries entered beyond the best hit. A leaf step tests two blocks (8 lanes)
//! or one (4 lanes) against the ray at once. See [`kernel`](self) sources for the details.
//!
//! # Exactness
//!
//! Every kernel, on every [`Isa`] path, returns the same `(t, triangle)` bit for bit as [`Bvh::intersect`] and the
//! brute-force reference, and the same occlusion as [`Bvh::occluded`]:
//!
//! - each lane of the box test is the binary kernels' conservative slab test (Ize's padding, the spatial slack),
//!   operation for operation, so the wide tree culls a box exactly when the binary kernels would cull that same
//!   box; ties and near-ties are never culled;
//! - each lane of the triangle test is the scalar watertight test operation for operation: no fused multiply-add,
//!   IEEE division, the same double-precision fallback on zero edge functions and the same double-precision
//!   refinement of accepted hits;
//! - the closest candidate is chosen by the same total order (`t`, then the lower original triangle index).
//!
//! FMA is not used anywhere in these kernels, on any path: a fused triangle test would round differently from the
//! scalar reference, and a fused box test would make the tree's traversal (and so the work counters) differ
//! between paths. The node test costs 6 subtractions and 6 multiplications where FMA would take 6 fused ops.
//!
//! # Counters
//!
//! With `*_counted`, a node visit adds one box test per non-empty child slot (all of a node's children are
//! tested in one SIMD step), and a leaf visit adds one triangle test per triangle of the leaf for closest hit;
//! an any-hit leaf adds the triangles of each group of blocks it tests (two blocks, then one) up to and including
//! the group that hits. Padding lanes are never counted. The counts are the same on every ISA path.

mod collapse;
mod kernel;
mod lanes;
mod packet;
mod refit;

pub use packet::{PacketOptions, PacketScratch, PacketWidth, HYBRID_SINGLE_AT};

use super::triangle::Tri;
use super::{Bvh, TraversalCounters};
use crate::ray::{Hit, PacketRays, Ray};
use crate::simd::{Arch, Isa};
use std::time::Duration;

/// A BVH with 8 children per node: the layout for incoherent rays, and Embree's default on AVX machines.
pub type Bvh8 = WideBvh<8>;
/// A BVH with 4 children per node.
pub type Bvh4 = WideBvh<4>;

/// Triangles per leaf block.
pub const BLOCK: usize = 4;

/// A reference to a child of a wide node: an interior node or a leaf (a run of [`TriBlock`]s).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChildRef(u64);

impl ChildRef {
    /// An empty slot: a leaf whose block range lies past every tree's blocks, so it names no triangle.
    pub const EMPTY: ChildRef = ChildRef(u64::MAX);

    /// The interior node `index`.
    #[inline(always)]
    pub(crate) fn node(index: u32) -> ChildRef {
        ChildRef(index as u64)
    }

    /// A leaf of `count >= 1` triangles in the blocks from `first_block` on.
    #[inline(always)]
    pub(crate) fn leaf(first_block: u32, count: u32) -> ChildRef {
        debug_assert!(count >= 1);
        ChildRef((count as u64) << 32 | first_block as u64)
    }

    /// True for a leaf (and for [`ChildRef::EMPTY`]).
    #[inline(always)]
    pub fn is_leaf(self) -> bool {
        self.0 >> 32 != 0
    }

    /// An interior node's index, or a leaf's first block.
    #[inline(always)]
    pub fn index(self) -> u32 {
        self.0 as u32
    }

    /// A leaf's triangle count; 0 for an interior node.
    #[inline(always)]
    pub fn count(self) -> u32 {
        (self.0 >> 32) as u32
    }
}

/// A wide node: `N` child boxes in structure-of-arrays form, then the `N` child references (see the module docs).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub struct WideNode<const N: usize> {
    /// `planes[k][lane]`: lower x, y, z bounds for `k = 0, 1, 2`, upper ones for `k = 3, 4, 5`.
    pub planes: [[f32; N]; 6],
    /// The children; empty slots hold [`ChildRef::EMPTY`] and an inverted box.
    pub child: [ChildRef; N],
}

const _: () = assert!(size_of::<WideNode<8>>() == 256 && size_of::<WideNode<4>>() == 128);

impl<const N: usize> WideNode<N> {
    /// A node with every slot empty.
    pub(crate) const EMPTY: WideNode<N> = WideNode {
        planes: [
            [f32::INFINITY; N],
            [f32::INFINITY; N],
            [f32::INFINITY; N],
            [f32::NEG_INFINITY; N],
            [f32::NEG_INFINITY; N],
            [f32::NEG_INFINITY; N],
        ],
        child: [ChildRef::EMPTY; N],
    };

    /// Number of non-empty child slots.
    pub fn children(&self) -> usize {
        self.child.iter().filter(|c| **c != ChildRef::EMPTY).count()
    }
}

/// Four triangles in structure-of-arrays form, with their original indices (see the module docs).
#[repr(C, align(32))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriBlock {
    /// `v[corner][axis][lane]`.
    pub v: [[[f32; BLOCK]; 3]; 3],
    /// Index of each lane's triangle in the list given to [`Bvh::build`].
    pub id: [u32; BLOCK],
}

const _: () = assert!(size_of::<TriBlock>() == 160);

impl TriBlock {
    /// Lane `k`'s triangle in the form the scalar tests take.
    #[inline(always)]
    pub(crate) fn tri(&self, k: usize) -> Tri {
        let c = |i: usize| [self.v[i][0][k], self.v[i][1][k], self.v[i][2][k]];
        Tri { v: [c(0), c(1), c(2)], id: self.id[k] }
    }
}

/// How [`WideBvh::from_bvh_with`] collapses the binary tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CollapseOptions {
    /// Merge sibling leaves of a wide node while the SAH estimate of their cost drops and the merged leaf holds at
    /// most 8 triangles (two blocks): fewer, fuller blocks. On by default.
    pub merge_leaves: bool,
}

impl Default for CollapseOptions {
    fn default() -> Self {
        CollapseOptions { merge_leaves: true }
    }
}

/// What the collapse made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WideStats {
    /// Children per node of this tree (4 or 8).
    pub width: usize,
    /// Wide nodes (interior; leaves are child references).
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Non-empty child slots over all nodes: `children / (width * nodes)` is the node fill.
    pub children: usize,
    /// Triangle blocks: `triangles / (4 * blocks)` is the block fill.
    pub blocks: usize,
    /// Triangles in the leaves.
    pub triangles: usize,
    /// Depth of the deepest leaf (the root's children have depth 1).
    pub max_depth: usize,
    /// Wall-clock time of the collapse (not of the binary build).
    pub collapse_time: Duration,
}

/// A BVH with `N` (4 or 8) children per node, and the SIMD path its kernels run on (see the module docs).
#[derive(Clone, Debug)]
pub struct WideBvh<const N: usize> {
    nodes: Vec<WideNode<N>>,
    blocks: Vec<TriBlock>,
    /// The binary tree's coordinate scale, for the culling slack (the same per-ray data as its kernels).
    scale: f32,
    arch: Arch,
    stats: WideStats,
}

impl<const N: usize> WideBvh<N> {
    /// The nodes; node 0 is the root.
    pub fn nodes(&self) -> &[WideNode<N>] {
        &self.nodes
    }

    /// The triangle blocks the leaves refer to.
    pub fn blocks(&self) -> &[TriBlock] {
        &self.blocks
    }

    /// Statistics of the collapse.
    pub fn stats(&self) -> &WideStats {
        &self.stats
    }

    /// The SIMD path the kernels run on.
    pub fn isa(&self) -> Isa {
        self.arch.isa()
    }

    /// The collapse of `bvh` with default options, its kernels on `arch`.
    pub(crate) fn from_bvh_on(bvh: &Bvh, arch: Arch) -> Self {
        collapse::collapse::<N>(bvh, arch, &CollapseOptions::default())
    }

    /// Moves the kernels to the path of `arch`.
    pub(crate) fn set_arch(&mut self, arch: Arch) {
        self.arch = arch;
    }

    /// This tree with its kernels on the path `isa`.
    ///
    /// # Errors
    /// If this CPU cannot run `isa`.
    pub fn with_isa(mut self, isa: Isa) -> crate::Result<Self> {
        self.arch = Arch::require(isa)?;
        Ok(self)
    }

    /// True when the tree holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }
}

/// The public kernels, one impl block per width (the SIMD lane type depends on it).
macro_rules! wide_kernels {
    ($n:literal, $alias:ident) => {
        impl WideBvh<$n> {
            /// Collapses `bvh` into a tree of this width. Its kernels run on the path `RAYSTREAM_ISA` names when
            /// that is valid and supported, else on the widest the CPU has ([`Arch::from_env_or_best`]); see
            /// [`WideBvh::with_isa`].
            pub fn from_bvh(bvh: &Bvh) -> Self {
                Self::from_bvh_with(bvh, &CollapseOptions::default())
            }

            /// [`WideBvh::from_bvh`] with the given collapse options.
            pub fn from_bvh_with(bvh: &Bvh, options: &CollapseOptions) -> Self {
                collapse::collapse::<$n>(bvh, Arch::from_env_or_best(), options)
            }

            #[doc = concat!("The closest hit of `ray`: bit for bit [`Bvh::intersect`]'s answer.")]
            pub fn intersect(&self, ray: &Ray) -> Hit {
                let mut hit = [Hit::NONE];
                self.intersect_batch(std::slice::from_ref(ray), &mut hit);
                hit[0]
            }

            #[doc = concat!("[`", stringify!($alias), "::intersect`], adding the work done to `counters`.")]
            pub fn intersect_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> Hit {
                let mut hit = [Hit::NONE];
                self.intersect_batch_counted(std::slice::from_ref(ray), &mut hit, counters);
                hit[0]
            }

            /// True when anything lies on `ray` within `[tnear, tfar]`: [`Bvh::occluded`]'s answer.
            pub fn occluded(&self, ray: &Ray) -> bool {
                let mut occ = [false];
                self.occluded_batch(std::slice::from_ref(ray), &mut occ);
                occ[0]
            }

            #[doc = concat!("[`", stringify!($alias), "::occluded`], adding the work done to `counters`.")]
            pub fn occluded_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> bool {
                let mut occ = [false];
                self.occluded_batch_counted(std::slice::from_ref(ray), &mut occ, counters);
                occ[0]
            }

            /// Closest hits of `rays` into `hits`, ray by ray, with one dispatch to the SIMD path for the batch.
            ///
            /// # Panics
            /// If `rays` and `hits` differ in length.
            pub fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
                assert_eq!(rays.len(), hits.len(), "one hit per ray");
                let mut c = TraversalCounters::default();
                self.arch.run(kernel::Closest::<_, _, $n, false> { bvh: self, rays, hits, counters: &mut c });
            }

            #[doc = concat!("[`", stringify!($alias), "::intersect_batch`], adding the work done to `counters`.")]
            ///
            /// # Panics
            /// If `rays` and `hits` differ in length.
            pub fn intersect_batch_counted(&self, rays: &[Ray], hits: &mut [Hit], counters: &mut TraversalCounters) {
                assert_eq!(rays.len(), hits.len(), "one hit per ray");
                self.arch.run(kernel::Closest::<_, _, $n, true> { bvh: self, rays, hits, counters });
            }

            /// Occlusion of `rays` into `occluded`, ray by ray, with one dispatch for the batch.
            ///
            /// # Panics
            /// If `rays` and `occluded` differ in length.
            pub fn occluded_batch(&self, rays: &[Ray], occluded: &mut [bool]) {
                assert_eq!(rays.len(), occluded.len(), "one answer per ray");
                let mut c = TraversalCounters::default();
                self.arch.run(kernel::Occluded::<_, $n, false> { bvh: self, rays, occluded, counters: &mut c });
            }

            #[doc = concat!("[`", stringify!($alias), "::occluded_batch`], adding the work done to `counters`.")]
            ///
            /// # Panics
            /// If `rays` and `occluded` differ in length.
            pub fn occluded_batch_counted(
                &self,
                rays: &[Ray],
                occluded: &mut [bool],
                counters: &mut TraversalCounters,
            ) {
                assert_eq!(rays.len(), occluded.len(), "one answer per ray");
                self.arch.run(kernel::Occluded::<_, $n, true> { bvh: self, rays, occluded, counters });
            }

            /// Closest hits of a structure-of-arrays stream (the render pipeline's batches), ray `i`'s distance to
            /// `t[i]` (`+inf` on a miss) and triangle to `prim[i]` ([`Hit::MISS`]), with one dispatch for the
            /// whole stream; the work is added to `counters` when given.
            ///
            /// # Panics
            /// If the slices of `rays`, `t` and `prim` differ in length.
            pub fn intersect_stream(
                &self,
                rays: PacketRays<'_>,
                t: &mut [f32],
                prim: &mut [u32],
                counters: Option<&mut TraversalCounters>,
            ) {
                assert!(rays.len() == t.len() && rays.len() == prim.len(), "one hit per ray");
                let hits = (t, prim);
                match counters {
                    Some(counters) => {
                        self.arch.run(kernel::Closest::<_, _, $n, true> { bvh: self, rays, hits, counters })
                    }
                    None => {
                        let counters = &mut TraversalCounters::default();
                        self.arch.run(kernel::Closest::<_, _, $n, false> { bvh: self, rays, hits, counters })
                    }
                }
            }

            /// Occlusion of a structure-of-arrays stream into `occluded`, with one dispatch for the whole stream;
            /// the work is added to `counters` when given.
            ///
            /// # Panics
            /// If `rays` and `occluded` differ in length.
            pub fn occluded_stream(
                &self,
                rays: PacketRays<'_>,
                occluded: &mut [bool],
                counters: Option<&mut TraversalCounters>,
            ) {
                assert_eq!(rays.len(), occluded.len(), "one answer per ray");
                match counters {
                    Some(counters) => {
                        self.arch.run(kernel::Occluded::<_, $n, true> { bvh: self, rays, occluded, counters })
                    }
                    None => {
                        let counters = &mut TraversalCounters::default();
                        self.arch.run(kernel::Occluded::<_, $n, false> { bvh: self, rays, occluded, counters })
                    }
                }
            }
        }
    };
}

wide_kernels!(4, Bvh4);
wide_kernels!(8, Bvh8);
