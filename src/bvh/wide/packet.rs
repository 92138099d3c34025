//! Packet traversal of a [`Bvh8`] with the packet's rays in SIMD lanes (4, 8 or 16 rays per vector), and the
//! hybrid that continues ray by ray once few of a packet's rays remain.
//!
//! # The walk
//!
//! A packet of up to [`MAX_PACKET`] rays walks the tree as one, after Wald, Boulos & Shirley (TOG 2007) as the
//! binary packet kernel does, with an *active mask* per stacked entry: the rays that may still hit the entry's
//! box. Its lowest ray is the entry's *first active ray*. At an interior node:
//!
//! 1. *first-hit test*: the first active ray is tested against all eight children in one SIMD step (the
//!    single-ray node test). Every child it hits is descended with the whole mask, no other ray tested;
//! 2. *interval-arithmetic test*: for the other children, when every ray's direction has the same signs, the
//!    packet's bounds (origins and reciprocal directions as intervals) are tested against the eight boxes in one
//!    SIMD step, and the boxes even those bounds miss are culled;
//! 3. for each child left, the mask's rays are tested against its box a group of 4, 8 or 16 at a time (rays in
//!    lanes, the box broadcast) until a group has a hit: the rays of that group that hit, and every ray of the
//!    later groups, form the child's mask.
//!
//! Children are stacked by their first active ray's entry distance, nearest on top. A popped closest-hit entry
//! whose first active ray has meanwhile found a hit nearer than the entry's box drops that ray and looks again
//! (step 3) for one that still needs the box. At a leaf each group of the mask first drops the rays that miss the
//! leaf's box (by their current culling bound), then tests the leaf's triangles one at a time against its rays
//! in lanes.
//!
//! Lane tests need one box-plane choice and one watertight axis permutation for all lanes of a group. A group
//! whose rays disagree on direction signs or permutation (rare in coherent packets) takes the same decisions ray
//! by ray: the scalar slab test, and the single-ray leaf test with four or eight triangles in lanes.
//!
//! # The hybrid
//!
//! With [`PacketOptions::single_at`] `= k > 0` the walk changes in three ways, each measured (docs/kernels.md,
//! "packets and the hybrid"):
//!
//! - *coherence at the root*: a packet whose directions differ in sign on some axis (the interval test cannot run
//!   for it: diffuse bounces, mostly) goes ray by ray from the root, and so does a packet of at most `k` rays;
//! - *exact masks*: at an interior node every active ray is tested against every child box (in lanes), so each
//!   child's mask holds exactly the rays that hit it and its popcount is the lane occupancy;
//! - *the switch*: an entry popped with at most `k` active rays is finished ray by ray, each ray continuing the
//!   single-ray BVH8 walk from that child with its best hit so far. Embree's hybrid kernels switch on a fixed
//!   popcount the same way.

//! # Exactness
//!
//! Each lane of every test here is the single-ray kernels' test operation for operation: the conservative slab
//! test with the same per-ray data and culling bound, and the watertight test with its double-precision fallback
//! and refinement, so each (ray, box) and (ray, triangle) decision has the single-ray bits. A ray leaves a mask
//! only when its own box test misses or the interval test (conservative by its padding) proves it would; extra
//! rays carried along cost work, never an answer. Hits are folded with the one tie rule. So every ray gets
//! bit for bit the `(t, triangle)` of [`Bvh8::intersect`] and [`crate::bvh::Bvh::intersect`], on every ISA path
//! and at every packet size, width and hybrid threshold.
//!
//! # Counters
//!
//! A packet node visit (interior or leaf) adds one to `packet_nodes` and the mask's ray count to `active_lanes`.
//! The first-hit test adds one box test per non-empty child; a group test adds one per mask ray of the group
//! tested (lanes outside the mask are not counted), and so does the scalar fallback. At a leaf each triangle adds
//! one test per mask ray of each group tested (any hit: rays close at their first hit); the fallback counts as the
//! single-ray kernels do, and so does the hybrid's single-ray part.

use super::kernel::{
    self, closest_from, leaf_any, leaf_blocks, leaf_closest, node_ray, node_test, occluded_from, OneRay,
};
use super::lanes::{watertight_lanes, LanePairs, LaneRays, TriRay};
use super::{Bvh8, ChildRef, TriBlock, WideNode, BLOCK};
use crate::bvh::aabb::{BoxRule, Conservative};
use crate::bvh::packet::{PacketBounds, IA_PAD};
use crate::bvh::triangle::{better, widen, RayCore, RayPre, Tri, TriTest, Watertight};
use crate::bvh::TraversalCounters;
use crate::ray::{Hit, PacketRays, Ray, MAX_PACKET};
use crate::simd::{F32s, Isa, Kernel, Lanes, Mask, Simd};
use std::fmt;
use std::str::FromStr;

/// Children per node of the tree the packet kernels walk.
const N: usize = 8;

/// Rays per SIMD vector in the packet kernels' lane tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PacketWidth {
    /// Four rays (one SSE register).
    Four,
    /// Eight rays (one AVX register, two SSE ones).
    Eight,
    /// Sixteen rays (two AVX registers).
    Sixteen,
}

impl PacketWidth {
    /// Every width, narrowest first.
    pub const ALL: [PacketWidth; 3] = [PacketWidth::Four, PacketWidth::Eight, PacketWidth::Sixteen];

    /// Rays per vector.
    pub fn lanes(self) -> usize {
        match self {
            PacketWidth::Four => 4,
            PacketWidth::Eight => 8,
            PacketWidth::Sixteen => 16,
        }
    }

    /// The default width on the path `isa`: one native register of rays (four on SSE and the portable path,
    /// eight on AVX2 and AVX-512).
    pub fn for_isa(isa: Isa) -> PacketWidth {
        match isa {
            Isa::Scalar | Isa::Sse41 => PacketWidth::Four,
            Isa::Avx2 | Isa::Avx512 => PacketWidth::Eight,
        }
    }
}

impl fmt::Display for PacketWidth {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.lanes())
    }
}

impl FromStr for PacketWidth {
    type Err = String;

    /// `4`, `8` or `16`.
    fn from_str(s: &str) -> Result<PacketWidth, String> {
        match s {
            "4" => Ok(PacketWidth::Four),
            "8" => Ok(PacketWidth::Eight),
            "16" => Ok(PacketWidth::Sixteen),
            _ => Err(format!("unknown packet lane width '{s}' (expected 4, 8 or 16)")),
        }
    }
}

/// The hybrid's default switch point: an entry with at most this many active rays goes on ray by ray. Chosen
/// from the threshold sweep in docs/kernels.md ("packets and the hybrid").
pub const HYBRID_SINGLE_AT: u32 = 2;

/// How the packet kernels run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketOptions {
    /// Rays per SIMD vector.
    pub width: PacketWidth,
    /// The hybrid's switch: an entry popped with at most this many active rays continues ray by ray with the
    /// single-ray walk. 0 is the pure packet kernel; [`MAX_PACKET`] or more is the single-ray kernel.
    pub single_at: u32,
}

impl PacketOptions {
    /// The pure packet kernel, at the native width of `isa`.
    pub fn packet(isa: Isa) -> PacketOptions {
        PacketOptions { width: PacketWidth::for_isa(isa), single_at: 0 }
    }

    /// The hybrid at its measured switch point [`HYBRID_SINGLE_AT`], at the native width of `isa`.
    pub fn hybrid(isa: Isa) -> PacketOptions {
        PacketOptions { width: PacketWidth::for_isa(isa), single_at: HYBRID_SINGLE_AT }
    }
}

/// Per-packet working memory of the packet kernels, reused from packet to packet: make one per batch (or per
/// thread) and pass it to every call, so no packet allocates.
pub struct PacketScratch {
    /// Per-ray data (the scalar values every kernel computes; no SIMD copies: the lanes are in `cols`).
    pre: Vec<RayCore>,
    best: Vec<Hit>,
    /// Per-ray lane data, one column per quantity ([`col`]); a group past the packet's last ray holds copies of
    /// its first ray.
    cols: Box<Cols>,
    meta: Vec<GroupMeta>,
    stack: Vec<Entry>,
    single: Box<kernel::Stack>,
}

impl Default for PacketScratch {
    fn default() -> Self {
        PacketScratch {
            pre: Vec::with_capacity(MAX_PACKET),
            best: Vec::with_capacity(MAX_PACKET),
            cols: Box::new([[0.0; MAX_PACKET]; COLS]),
            meta: Vec::with_capacity(MAX_PACKET / 4),
            stack: Vec::with_capacity(8 * crate::bvh::MAX_DEPTH),
            single: Box::new(kernel::Stack::new()),
        }
    }
}

impl fmt::Debug for PacketScratch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PacketScratch").field("rays", &self.pre.len()).finish_non_exhaustive()
    }
}

/// The columns of [`PacketScratch::cols`].
mod col {
    /// Slab origins of the entry planes, x y z.
    pub(super) const ORG_NEAR: usize = 0;
    /// Slab origins of the exit planes.
    pub(super) const ORG_FAR: usize = 3;
    /// Reciprocal directions.
    pub(super) const RCP: usize = 6;
    /// Lower culling bound.
    pub(super) const CULL_LO: usize = 9;
    /// Upper culling bound, shrinking as the ray finds hits.
    pub(super) const CULL_HI: usize = 10;
    /// Origin in watertight axis order (kx, ky, kz).
    pub(super) const ORG_K: usize = 11;
    /// Shear sx, sy, sz.
    pub(super) const SHEAR: usize = 14;
    /// The ray's interval.
    pub(super) const TNEAR: usize = 17;
    pub(super) const TFAR: usize = 18;
}
const COLS: usize = 19;

/// The lane columns of a packet, [`MAX_PACKET`] lanes each (a whole number of groups at every width).
type Cols = [[f32; MAX_PACKET]; COLS];

/// What the lane tests of a group need to know once: whether its real rays share direction signs and watertight
/// permutation, and which box planes and axes those are.
#[derive(Clone, Copy, Debug)]
struct GroupMeta {
    uniform: bool,
    near: [usize; 3],
    far: [usize; 3],
    k: [usize; 3],
}

/// A set of a packet's rays, bit `i` for ray `i`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct RayMask([u64; MAX_PACKET / 64]);

impl RayMask {
    /// Rays `0..n`.
    fn first_n(n: usize) -> RayMask {
        RayMask(std::array::from_fn(|w| {
            let left = n.saturating_sub(64 * w);
            if left >= 64 {
                u64::MAX
            } else {
                (1u64 << left) - 1
            }
        }))
    }

    fn is_empty(&self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }

    fn count(&self) -> u32 {
        self.0.iter().map(|w| w.count_ones()).sum()
    }

    fn first(&self) -> Option<usize> {
        self.0.iter().position(|&w| w != 0).map(|w| 64 * w + self.0[w].trailing_zeros() as usize)
    }

    fn contains(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 != 0
    }

    fn insert(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }

    fn remove(&mut self, i: usize) {
        self.0[i / 64] &= !(1 << (i % 64));
    }

    fn without(&self, o: &RayMask) -> RayMask {
        RayMask(std::array::from_fn(|w| self.0[w] & !o.0[w]))
    }

    /// The bits of group `g` of `w` rays (`w` divides 64).
    #[inline(always)]
    fn group(&self, g: usize, w: usize) -> u32 {
        let bit = g * w;
        (self.0[bit / 64] >> (bit % 64) & ((1u64 << w) - 1)) as u32
    }

    /// This set with group `g` replaced by `bits` and every earlier group cleared.
    #[inline(always)]
    fn narrowed_to(&self, g: usize, w: usize, bits: u32) -> RayMask {
        let bit = g * w;
        let mut m = *self;
        for word in 0..bit / 64 {
            m.0[word] = 0;
        }
        let ones = (1u64 << w) - 1;
        let word = &mut m.0[bit / 64];
        let keep_above = !((1u64 << (bit % 64)) - 1) & !(ones << (bit % 64));
        *word = (*word & keep_above) | (bits as u64) << (bit % 64);
        m
    }

    /// Adds `bits` as group `g`'s rays.
    #[inline(always)]
    fn add_group(&mut self, g: usize, w: usize, bits: u32) {
        let bit = g * w;
        self.0[bit / 64] |= (bits as u64) << (bit % 64);
    }

    fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.0.len()).flat_map(move |w| {
            let mut m = self.0[w];
            std::iter::from_fn(move || {
                (m != 0).then(|| {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    64 * w + i
                })
            })
        })
    }
}

/// A stacked child: its reference, its active rays and their first, that ray's entry distance, and where its
/// box is (`parent`'s slot `slot`; the root has no box).
#[derive(Clone, Copy, Debug)]
struct Entry {
    r: ChildRef,
    mask: RayMask,
    fa: u32,
    t: f32,
    parent: u32,
    slot: u32,
}

const NO_PARENT: u32 = u32::MAX;

/// A child box as six planes (lower x y z, upper x y z), as [`WideNode::planes`] holds them.
type ChildBox = [f32; 6];

#[inline(always)]
fn child_box(node: &WideNode<N>, k: usize) -> ChildBox {
    std::array::from_fn(|p| node.planes[p][k])
}

/// `a > b ? a : b`, `a < b ? a : b`: the lane rule of the SIMD `max`/`min`, for the scalar fallback.
#[inline(always)]
fn smax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn smin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// The slab test of one ray against one box, operation for operation one lane of the single-ray node test.
#[inline(always)]
fn slab1(r: &RayCore, cull_hi: f32, b: &ChildBox) -> (bool, f32) {
    let mut entry = r.cull_lo;
    let mut exit = f32::INFINITY;
    for a in 0..3 {
        let (near, far) = if r.neg[a] { (b[a + 3], b[a]) } else { (b[a], b[a + 3]) };
        entry = smax((near - r.org_near[a]) * r.rcp[a], entry);
        exit = smin((far - r.org_far[a]) * r.rcp[a], exit);
    }
    let exit = exit * Conservative::EXIT_PAD;
    (entry <= smin(exit, cull_hi), entry)
}

/// `W` lanes of column `c` from lane `g * W`.
#[inline(always)]
fn lanes_of<const W: usize>(cols: &Cols, c: usize, g: usize) -> &[f32; W] {
    let (chunks, _) = cols[c][g * W..].as_chunks::<W>();
    &chunks[0]
}

/// The slab test of group `g`'s rays against one box, rays in lanes; only valid for a uniform group. Lane for lane
/// exactly [`slab1`] and the single-ray node test: the same products, the same `max`/`min` order.
#[inline(always)]
fn group_box<S: Lanes<W>, const W: usize>(
    s: S,
    cols: &Cols,
    meta: &GroupMeta,
    g: usize,
    b: &ChildBox,
) -> (u32, <<S as Lanes<W>>::V as F32s>::Array) {
    // Macros, not closures: a closure is compiled without the SIMD path's target features (it does not inherit
    // them from the `#[target_feature]` entry its caller is inlined into), and its intrinsics then stay calls.
    macro_rules! ld {
        ($c:expr) => {
            <S as Lanes<W>>::load(s, lanes_of::<W>(cols, $c, g))
        };
    }
    macro_rules! sp {
        ($x:expr) => {
            <S as Lanes<W>>::splat(s, $x)
        };
    }
    macro_rules! tn {
        ($a:expr) => {
            (sp!(b[meta.near[$a]]) - ld!(col::ORG_NEAR + $a)) * ld!(col::RCP + $a)
        };
    }
    macro_rules! tf {
        ($a:expr) => {
            (sp!(b[meta.far[$a]]) - ld!(col::ORG_FAR + $a)) * ld!(col::RCP + $a)
        };
    }
    let entry = tn!(2).max(tn!(1).max(tn!(0).max(ld!(col::CULL_LO))));
    let exit = tf!(2).min(tf!(1).min(tf!(0).min(sp!(f32::INFINITY)))) * sp!(Conservative::EXIT_PAD);
    (entry.le(exit.min(ld!(col::CULL_HI))).bits(), entry.to_array())
}

/// The boxes of `node` the packet's interval bounds `b` cannot hit, one bit per child: the binary packet kernel's
/// interval-arithmetic test with the eight boxes in lanes (conservative by [`IA_PAD`]; empty slots may go either
/// way, they hold no triangle).
#[inline(always)]
fn ia_culled<S: Lanes<N>>(s: S, b: &PacketBounds, node: &WideNode<N>) -> u32 {
    macro_rules! sp {
        ($x:expr) => {
            <S as Lanes<N>>::splat(s, $x)
        };
    }
    macro_rules! ld {
        ($k:expr) => {
            <S as Lanes<N>>::load(s, &node.planes[$k])
        };
    }
    let mut entry = sp!(b.lo);
    let mut exit = sp!(b.hi);
    for a in 0..3 {
        let (near, far) = if b.neg[a] { (ld!(a + 3), ld!(a)) } else { (ld!(a), ld!(a + 3)) };
        let (rl, rh) = (sp!(b.rcp_lo[a]), sp!(b.rcp_hi[a]));
        let (x0, x1) = (near - sp!(b.near_hi[a]), near - sp!(b.near_lo[a]));
        entry = ((x0 * rl).min(x0 * rh).min(x1 * rl).min(x1 * rh)).max(entry);
        let (y0, y1) = (far - sp!(b.far_hi[a]), far - sp!(b.far_lo[a]));
        exit = ((y0 * rl).max(y0 * rh).max(y1 * rl).max(y1 * rh)).min(exit);
    }
    let pad = sp!(IA_PAD);
    (entry - entry.abs() * pad).gt(exit + exit.abs() * pad).bits()
}

#[inline(always)]
fn group_rays<S: Lanes<W>, const W: usize>(s: S, cols: &Cols, g: usize, k: [usize; 3]) -> LaneRays<<S as Lanes<W>>::V> {
    macro_rules! ld {
        ($c:expr) => {
            <S as Lanes<W>>::load(s, lanes_of::<W>(cols, $c, g))
        };
    }
    LaneRays {
        k,
        ok: [ld!(col::ORG_K), ld!(col::ORG_K + 1), ld!(col::ORG_K + 2)],
        sh: [ld!(col::SHEAR), ld!(col::SHEAR + 1), ld!(col::SHEAR + 2)],
        tnear: ld!(col::TNEAR),
        tfar: ld!(col::TFAR),
    }
}

/// The watertight test of one triangle (block `b`, lane `j`) against a uniform group's rays in lanes: the lanes of
/// `valid` that hit and their distances: the single-ray kernels' lane test ([`watertight_lanes`]) with the triangle
/// broadcast and the rays in lanes, so each lane has the scalar bits; lanes with a zero edge function, and the
/// accepted ones' refinement, take the scalar code with the lane's own ray (`pre[base + lane]`).
#[inline(always)]
fn group_tri<S: Lanes<W>, const W: usize>(
    s: S,
    r: &LaneRays<<S as Lanes<W>>::V>,
    pre: &[RayCore],
    base: usize,
    b: &TriBlock,
    j: usize,
    valid: u32,
) -> (u32, <<S as Lanes<W>>::V as F32s>::Array) {
    watertight_lanes(&GroupPairs { s, pre: &pre[base..], b, j }, r, valid)
}

/// One triangle (block `b`, lane `j`) against a group of rays (`pre[lane]`): the pairs of [`group_tri`].
struct GroupPairs<'a, S, const W: usize> {
    s: S,
    pre: &'a [RayCore],
    b: &'a TriBlock,
    j: usize,
}

impl<S: Lanes<W>, const W: usize> LanePairs for GroupPairs<'_, S, W> {
    type V = <S as Lanes<W>>::V;
    #[inline(always)]
    fn corner(&self, corner: usize, axis: usize) -> Self::V {
        <S as Lanes<W>>::splat(self.s, self.b.v[corner][axis][self.j])
    }
    #[inline(always)]
    fn ray(&self, k: usize) -> (&[f32; 3], &[f32; 3], f32, f32) {
        let p = &self.pre[k];
        (&p.org, &p.dir, p.tnear, p.tfar)
    }
    #[inline(always)]
    fn tri(&self, _k: usize) -> Tri {
        self.b.tri(self.j)
    }
    #[inline(always)]
    fn scalar(&self, k: usize) -> Option<f32> {
        let p = &self.pre[k];
        let pre = RayPre::for_triangles(p.org, p.dir, p.k, p.shear, p.tnear, p.tfar);
        Watertight::intersect(&pre, &self.tri(k))
    }
}

/// One packet's walk state (the scratch, borrowed apart so the borrow checker sees the columns and the answers
/// separately).
struct Walk<'a> {
    bvh: &'a Bvh8,
    pre: &'a [RayCore],
    best: &'a mut [Hit],
    cols: &'a mut Cols,
    meta: &'a [GroupMeta],
    single: &'a mut kernel::Stack,
    /// Any hit: the rays that have one.
    done: RayMask,
    /// Any hit: rays without one.
    open: usize,
    /// The columns and group data hold this packet (not so for a packet that goes ray by ray from the root).
    lanes: bool,
}

impl Walk<'_> {
    /// The first ray of `mask` (from group `from` on) whose own test hits box `b`, with the rays that may still
    /// hit it and the ray's entry distance: the group found keeps its lanes that hit, later groups stay whole.
    #[inline(always)]
    fn search<S: Simd + Lanes<W>, const W: usize, const COUNT: bool>(
        &self,
        s: S,
        mask: &RayMask,
        b: &ChildBox,
        c: &mut TraversalCounters,
    ) -> Option<(RayMask, usize, f32)> {
        let first = mask.first()?;
        for g in first / W..self.meta.len() {
            let bits = mask.group(g, W);
            if bits == 0 {
                continue;
            }
            if COUNT {
                c.box_tests += u64::from(bits.count_ones());
            }
            let (hits, t) = self.test_group::<S, W>(s, g, bits, b);
            if hits != 0 {
                let l = hits.trailing_zeros() as usize;
                return Some((mask.narrowed_to(g, W, hits), g * W + l, t[l]));
            }
        }
        None
    }

    /// Exactly the rays of `mask` that hit box `b` (every group tested), their first and its entry distance.
    #[inline(always)]
    fn exact<S: Simd + Lanes<W>, const W: usize, const COUNT: bool>(
        &self,
        s: S,
        mask: &RayMask,
        b: &ChildBox,
        c: &mut TraversalCounters,
    ) -> Option<(RayMask, usize, f32)> {
        let first = mask.first()?;
        let mut out = RayMask::default();
        let mut found = None;
        for g in first / W..self.meta.len() {
            let bits = mask.group(g, W);
            if bits == 0 {
                continue;
            }
            if COUNT {
                c.box_tests += u64::from(bits.count_ones());
            }
            let (hits, t) = self.test_group::<S, W>(s, g, bits, b);
            if hits != 0 {
                out.add_group(g, W, hits);
                let l = hits.trailing_zeros() as usize;
                found = found.or(Some((g * W + l, t[l])));
            }
        }
        found.map(|(fa, t)| (out, fa, t))
    }

    /// The lanes of `bits` in group `g` whose rays hit box `b`, and their entry distances.
    #[inline(always)]
    fn test_group<S: Simd + Lanes<W>, const W: usize>(
        &self,
        s: S,
        g: usize,
        bits: u32,
        b: &ChildBox,
    ) -> (u32, [f32; W]) {
        let meta = &self.meta[g];
        let mut t = [0.0; W];
        if meta.uniform {
            let (h, e) = group_box::<S, W>(s, self.cols, meta, g, b);
            t.copy_from_slice(e.as_ref());
            return (h & bits, t);
        }
        let mut hits = 0;
        let mut m = bits;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            let (h, e) = slab1(&self.pre[g * W + l], self.cols[col::CULL_HI][g * W + l], b);
            hits |= (h as u32) << l;
            t[l] = e;
        }
        (hits, t)
    }

    /// Ray `i` found a closer hit: its culling bound in the lanes follows (when the packet has lanes).
    #[inline(always)]
    fn improved(&mut self, i: usize) {
        if self.lanes {
            self.cols[col::CULL_HI][i] = widen::<Conservative>(self.best[i].t, self.pre[i].slack);
        }
    }

    /// Ray `i` is occluded.
    #[inline(always)]
    fn close(&mut self, i: usize, prim: u32) {
        if !self.done.contains(i) {
            self.done.insert(i);
            self.best[i].prim = prim;
            self.open -= 1;
        }
    }

    /// The hybrid's fall-back: each ray of `e` continues alone from `e`'s child.
    #[inline(always)]
    fn singles<S: Simd, const ANY: bool, const COUNT: bool>(&mut self, s: S, e: &Entry, c: &mut TraversalCounters) {
        for i in e.mask.iter() {
            let pre = &self.pre[i];
            let r = OneRay::from_core(pre);
            if ANY {
                if occluded_from::<S, N, COUNT>(s, self.bvh, &r, e.r, self.single, c) {
                    self.close(i, 0);
                }
            } else {
                let before = self.best[i];
                // The culling bound of the best hit so far: what the lanes hold, computed (a packet that goes
                // ray by ray from the root has no lanes).
                let cull = if before.is_hit() { widen::<Conservative>(before.t, pre.slack) } else { pre.cull_hi };
                self.best[i] = closest_from::<S, N, COUNT>(s, self.bvh, &r, e.r, before, cull, self.single, c);
                if self.best[i] != before {
                    self.improved(i);
                }
            }
        }
    }

    /// A leaf: every group of the mask against its triangles, after a box test of the group against the leaf's
    /// box. Unlike the binary kernel's leaves (which test every ray from the first active one on), the box test
    /// runs for coherent packets too: it is one lane test per group against four to eight triangle tests, and it
    /// drops the rays that miss the leaf and those whose hits so far are nearer than the leaf (their culling
    /// bound has shrunk since the entry was stacked), which at 8x8 and 16x16 are most of a packet (measured:
    /// docs/kernels.md).
    #[inline(always)]
    fn leaf<S: Simd + Lanes<W>, const W: usize, const ANY: bool, const COUNT: bool>(
        &mut self,
        s: S,
        e: &Entry,
        c: &mut TraversalCounters,
    ) {
        let blocks = leaf_blocks(self.bvh, e.r);
        let count = e.r.count() as usize;
        let fa_group = e.fa as usize / W;
        let leaf_box = (e.parent != NO_PARENT).then(|| child_box(&self.bvh.nodes[e.parent as usize], e.slot as usize));
        for g in fa_group..self.meta.len() {
            let mut bits = e.mask.group(g, W);
            if ANY {
                bits &= !self.done.group(g, W);
            }
            if bits == 0 {
                continue;
            }
            if let Some(b) = leaf_box.as_ref() {
                if COUNT {
                    c.box_tests += u64::from(bits.count_ones());
                }
                bits &= self.test_group::<S, W>(s, g, bits, b).0;
                if bits == 0 {
                    continue;
                }
            }
            let base = g * W;
            let meta = self.meta[g];
            if meta.uniform {
                let rays = group_rays::<S, W>(s, self.cols, g, meta.k);
                for j in 0..count {
                    let b = &blocks[j / BLOCK];
                    if COUNT {
                        c.prim_tests += u64::from(bits.count_ones());
                    }
                    let (mut hit, t) = group_tri::<S, W>(s, &rays, self.pre, base, b, j % BLOCK, bits);
                    let t = t.as_ref();
                    let id = b.id[j % BLOCK];
                    if ANY {
                        bits &= !hit;
                    }
                    while hit != 0 {
                        let l = hit.trailing_zeros() as usize;
                        hit &= hit - 1;
                        let i = base + l;
                        if ANY {
                            self.close(i, id);
                        } else if better(t[l], id, self.best[i].t, self.best[i].prim) {
                            self.best[i] = Hit { t: t[l], prim: id };
                            self.improved(i);
                        }
                    }
                    if ANY && bits == 0 {
                        break;
                    }
                }
            } else {
                let mut m = bits;
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let i = base + l;
                    let tr = TriRay::new(&self.pre[i]);
                    if ANY {
                        if leaf_any::<S, COUNT>(s, blocks, count as u32, &tr, c) {
                            self.close(i, 0);
                        }
                    } else {
                        if COUNT {
                            c.prim_tests += count as u64;
                        }
                        if leaf_closest(s, blocks, count as u32, &tr, &mut self.best[i]) {
                            self.improved(i);
                        }
                    }
                }
            }
        }
    }
}

/// True when the directions of `rays` differ in sign on some axis (the sign bits, as [`RayCore::neg`] reads
/// them): the hybrid's coherence test, read from the rays' columns before any per-ray work (no early exit, so
/// it vectorises).
#[inline(always)]
fn mixed_signs(rays: &PacketRays) -> bool {
    let mixed = |c: &[f32]| {
        let (any, all) = c.iter().fold((0u32, u32::MAX), |(o, a), x| (o | x.to_bits(), a & x.to_bits()));
        (any ^ all) >> 31 != 0
    };
    mixed(rays.dx) | mixed(rays.dy) | mixed(rays.dz)
}

/// Fills `sc` with the per-ray data of `rays` (no hits yet), their lane columns in groups of `W` and each group's
/// uniformity, in one pass over the rays. Inlined into the `#[target_feature]` entry, so that `RayCore::new` and
/// the column stores compile for the ISA the kernel runs (as a plain function they were baseline SSE2 code).
#[inline(always)]
fn setup<const W: usize>(bvh: &Bvh8, rays: &PacketRays, sc: &mut PacketScratch) {
    let n = rays.len();
    assert!(n <= MAX_PACKET, "a packet holds at most MAX_PACKET rays");
    sc.pre.clear();
    sc.best.clear();
    sc.best.resize(n, Hit::NONE);
    let (ox, oy, oz) = (&rays.ox[..n], &rays.oy[..n], &rays.oz[..n]);
    let (dx, dy, dz) = (&rays.dx[..n], &rays.dy[..n], &rays.dz[..n]);
    let (tn, tf) = (&rays.tnear[..n], &rays.tfar[..n]);
    let cols = &mut *sc.cols;
    for i in 0..n {
        let r = Ray {
            origin: glam::Vec3::new(ox[i], oy[i], oz[i]),
            direction: glam::Vec3::new(dx[i], dy[i], dz[i]),
            tnear: tn[i],
            tfar: tf[i],
        };
        let p = RayCore::new::<Conservative>(&r, bvh.scale);
        for a in 0..3 {
            cols[col::ORG_NEAR + a][i] = p.org_near[a];
            cols[col::ORG_FAR + a][i] = p.org_far[a];
            cols[col::RCP + a][i] = p.rcp[a];
            cols[col::ORG_K + a][i] = p.org[p.k[a]];
            cols[col::SHEAR + a][i] = p.shear[a];
        }
        cols[col::CULL_LO][i] = p.cull_lo;
        cols[col::CULL_HI][i] = p.cull_hi;
        cols[col::TNEAR][i] = p.tnear;
        cols[col::TFAR][i] = p.tfar;
        sc.pre.push(p);
    }
    if n == 0 {
        return;
    }
    // The last group's lanes past the packet: copies of the first ray, so that the bounds read from whole groups
    // ([`lane_bounds`]) are the packet's own (the lane tests leave those lanes out by their masks).
    for c in cols.iter_mut() {
        let first = c[0];
        c[n..n.div_ceil(W) * W].fill(first);
    }
    sc.meta.clear();
    for g in sc.pre.chunks(W) {
        let f = &g[0];
        let uniform = g.iter().all(|p| p.neg == f.neg && p.k == f.k);
        let sign = |a: usize| f.neg[a] as usize;
        sc.meta.push(GroupMeta {
            uniform,
            near: std::array::from_fn(|a| a + 3 * sign(a)),
            far: std::array::from_fn(|a| a + 3 * (1 - sign(a))),
            k: f.k,
        });
    }
}

/// The packet's bounds for the interval-arithmetic test, read from its lane columns a group at a time (rays
/// whose directions share the signs `neg`); `None` when some origin or reciprocal direction is infinite or NaN or
/// some culling bound NaN, where the test would not be valid. The bounds are the packet's lowest and highest
/// values, as a pass over the rays finds them (only the sign of a zero bound can differ, and no comparison of
/// the test sees it), so the test culls the same boxes.
#[inline(always)]
fn lane_bounds<S: Lanes<W>, const W: usize>(s: S, cols: &Cols, n: usize, neg: [bool; 3]) -> Option<PacketBounds> {
    macro_rules! ld {
        ($c:expr, $g:expr) => {
            <S as Lanes<W>>::load(s, lanes_of::<W>(cols, $c, $g))
        };
    }
    macro_rules! ld3 {
        ($c:expr) => {
            [ld!($c, 0), ld!($c + 1, 0), ld!($c + 2, 0)]
        };
    }
    let inf = <S as Lanes<W>>::splat(s, f32::INFINITY);
    let (mut near_lo, mut far_lo, mut rcp_lo) = (ld3!(col::ORG_NEAR), ld3!(col::ORG_FAR), ld3!(col::RCP));
    let (mut near_hi, mut far_hi, mut rcp_hi) = (near_lo, far_lo, rcp_lo);
    let (mut lo, mut hi) = (ld!(col::CULL_LO, 0), ld!(col::CULL_HI, 0));
    let mut finite = lo.eq(lo) & hi.eq(hi);
    for g in 0..n.div_ceil(W) {
        for a in 0..3 {
            let (x, y, r) = (ld!(col::ORG_NEAR + a, g), ld!(col::ORG_FAR + a, g), ld!(col::RCP + a, g));
            finite = finite & x.abs().lt(inf) & y.abs().lt(inf) & r.abs().lt(inf);
            near_lo[a] = near_lo[a].min(x);
            near_hi[a] = near_hi[a].max(x);
            far_lo[a] = far_lo[a].min(y);
            far_hi[a] = far_hi[a].max(y);
            rcp_lo[a] = rcp_lo[a].min(r);
            rcp_hi[a] = rcp_hi[a].max(r);
        }
        let (l, h) = (ld!(col::CULL_LO, g), ld!(col::CULL_HI, g));
        finite = finite & l.eq(l) & h.eq(h);
        lo = lo.min(l);
        hi = hi.max(h);
    }
    if finite.bits() != (1u32 << W) - 1 {
        return None;
    }
    // Across the lanes (macros, not closures: see `group_box`).
    macro_rules! low {
        ($v:expr) => {
            $v.to_array().as_ref().iter().fold(f32::INFINITY, |m, &x| smin(x, m))
        };
    }
    macro_rules! high {
        ($v:expr) => {
            $v.to_array().as_ref().iter().fold(f32::NEG_INFINITY, |m, &x| smax(x, m))
        };
    }
    macro_rules! low3 {
        ($v:expr) => {
            [low!($v[0]), low!($v[1]), low!($v[2])]
        };
    }
    macro_rules! high3 {
        ($v:expr) => {
            [high!($v[0]), high!($v[1]), high!($v[2])]
        };
    }
    Some(PacketBounds {
        neg,
        near_lo: low3!(near_lo),
        near_hi: high3!(near_hi),
        far_lo: low3!(far_lo),
        far_hi: high3!(far_hi),
        rcp_lo: low3!(rcp_lo),
        rcp_hi: high3!(rcp_hi),
        lo: low!(lo),
        hi: high!(hi),
    })
}

/// A packet that goes ray by ray from the root: each ray exactly as the single-ray batch kernel takes it (its
/// per-ray values computed and used at once, nothing stored for lanes, no best hit carried in), into `sc.best`.
/// Measured (callgrind, conference diffuse rays, hybrid 8x8): built through `setup` (the stored `RayCore`s,
/// compiled apart without the SIMD path's features) and continued like a stacked entry of the packet walk, the
/// same walk cost 1,495 instructions per ray against the batch kernel's 1,294; this way 1,342
/// (docs/kernels.md, "The hybrid, session 7").
#[inline(always)]
fn single_from_root<S: Simd, const ANY: bool, const COUNT: bool>(
    s: S,
    bvh: &Bvh8,
    rays: &PacketRays,
    sc: &mut PacketScratch,
    c: &mut TraversalCounters,
) {
    let n = rays.len();
    assert!(n <= MAX_PACKET, "a packet holds at most MAX_PACKET rays");
    sc.best.clear();
    sc.best.resize(n, Hit::NONE);
    if bvh.blocks.is_empty() {
        return;
    }
    let (ox, oy, oz) = (&rays.ox[..n], &rays.oy[..n], &rays.oz[..n]);
    let (dx, dy, dz) = (&rays.dx[..n], &rays.dy[..n], &rays.dz[..n]);
    let (tn, tf) = (&rays.tnear[..n], &rays.tfar[..n]);
    let stack = &mut *sc.single;
    for (i, best) in sc.best.iter_mut().enumerate() {
        let ray = Ray {
            origin: glam::Vec3::new(ox[i], oy[i], oz[i]),
            direction: glam::Vec3::new(dx[i], dy[i], dz[i]),
            tnear: tn[i],
            tfar: tf[i],
        };
        let r = OneRay::from_core(&RayCore::new::<Conservative>(&ray, bvh.scale));
        if ANY {
            if occluded_from::<S, N, COUNT>(s, bvh, &r, ChildRef::node(0), stack, c) {
                // As the packet walk closes an occluded ray: a triangle index, not necessarily the nearest.
                best.prim = 0;
            }
        } else {
            *best = closest_from::<S, N, COUNT>(s, bvh, &r, ChildRef::node(0), Hit::NONE, r.cull_hi, stack, c);
        }
    }
}

/// One packet (at most [`MAX_PACKET`] rays) through the tree; the answers are left in `sc.best` (any hit: a
/// triangle index, not necessarily the nearest, for each occluded ray).
#[inline(always)]
fn trace_packet<S: Simd + Lanes<W>, const W: usize, const ANY: bool, const COUNT: bool>(
    s: S,
    bvh: &Bvh8,
    rays: &PacketRays,
    single_at: u32,
    sc: &mut PacketScratch,
    c: &mut TraversalCounters,
) {
    let n = rays.len();
    // The hybrid's coherence test: a packet whose directions differ in sign on some axis (where the interval
    // test cannot run) goes ray by ray from the root, as does one of at most `single_at` rays; neither needs lanes.
    let mixed = mixed_signs(rays);
    if single_at > 0 && (mixed || n as u32 <= single_at) {
        single_from_root::<S, ANY, COUNT>(s, bvh, rays, sc, c);
        return;
    }
    setup::<W>(bvh, rays, sc);
    if n == 0 || bvh.blocks.is_empty() {
        return;
    }
    let bounds = if mixed { None } else { lane_bounds::<S, W>(s, &sc.cols, n, sc.pre[0].neg) };
    // Non-finite bounds (NaN or infinite origins or directions) send the packet ray by ray too (from its stored
    // per-ray values: rare enough not to matter).
    let singly = single_at > 0 && bounds.is_none();
    let stack = &mut sc.stack;
    stack.clear();
    let root = Entry {
        r: ChildRef::node(0),
        mask: RayMask::first_n(n),
        fa: 0,
        t: f32::NEG_INFINITY,
        parent: NO_PARENT,
        slot: 0,
    };
    let mut walk = Walk {
        bvh,
        pre: &sc.pre,
        best: &mut sc.best,
        cols: &mut sc.cols,
        meta: &sc.meta,
        single: &mut sc.single,
        done: RayMask::default(),
        open: n,
        lanes: !singly,
    };
    if singly {
        walk.singles::<S, ANY, COUNT>(s, &root, c);
        return;
    }
    stack.push(root);
    while let Some(mut e) = stack.pop() {
        if ANY {
            e.mask = e.mask.without(&walk.done);
            match e.mask.first() {
                Some(fa) => e.fa = fa as u32,
                None => continue,
            }
        } else if e.t > walk.cols[col::CULL_HI][e.fa as usize] {
            // The first active ray has found a hit nearer than this box since it was stacked: look for a ray that
            // still needs the box.
            let mut rest = e.mask;
            rest.remove(e.fa as usize);
            let b = child_box(&bvh.nodes[e.parent as usize], e.slot as usize);
            match walk.search::<S, W, COUNT>(s, &rest, &b, c) {
                Some((mask, fa, t)) => (e.mask, e.fa, e.t) = (mask, fa as u32, t),
                None => continue,
            }
        }
        let active = e.mask.count();
        if active <= single_at {
            walk.singles::<S, ANY, COUNT>(s, &e, c);
        } else if e.r.is_leaf() {
            if e.r == ChildRef::EMPTY {
                continue;
            }
            if COUNT {
                c.packet_nodes += 1;
                c.active_lanes += u64::from(active);
            }
            walk.leaf::<S, W, ANY, COUNT>(s, &e, c);
        } else {
            let index = e.r.index();
            let node = &bvh.nodes[index as usize];
            if COUNT {
                c.packet_nodes += 1;
                c.active_lanes += u64::from(active);
            }
            let mut cand = [(0.0f32, e); N];
            let mut nc = 0;
            let child = |k: usize, mask: RayMask, fa: usize, t: f32| Entry {
                r: node.child[k],
                mask,
                fa: fa as u32,
                t,
                parent: index,
                slot: k as u32,
            };
            let nonempty = (0..N).fold(0u32, |m, k| m | ((node.child[k] != ChildRef::EMPTY) as u32) << k);
            if single_at > 0 {
                // The hybrid: every active ray against every child, so each child's mask holds exactly the rays
                // that hit it and its popcount is the occupancy the switch reads.
                let mut m = match bounds.as_ref() {
                    Some(b) => nonempty & !ia_culled::<S>(s, b, node),
                    None => nonempty,
                };
                while m != 0 {
                    let k = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if let Some((mask, f, t)) = walk.exact::<S, W, COUNT>(s, &e.mask, &child_box(node, k), c) {
                        cand[nc] = (t, child(k, mask, f, t));
                        nc += 1;
                    }
                }
            } else {
                let fa = e.fa as usize;
                let cull_fa = walk.cols[col::CULL_HI][fa];
                let p = &walk.pre[fa];
                let nr = node_ray::<S, N>(s, p.org_near, p.org_far, p.rcp, p.neg, p.cull_lo);
                if COUNT {
                    c.box_tests += node.children() as u64;
                }
                let (hit_fa, entry) = node_test::<S, N>(s, node, &nr, <S as Lanes<N>>::splat(s, cull_fa));
                let entry = entry.to_array();
                let mut rest = e.mask;
                rest.remove(fa);
                let mut others = if rest.is_empty() { 0 } else { nonempty & !hit_fa };
                if others != 0 {
                    if let Some(b) = bounds.as_ref() {
                        others &= !ia_culled::<S>(s, b, node);
                    }
                }
                let mut m = hit_fa;
                while m != 0 {
                    let k = m.trailing_zeros() as usize;
                    m &= m - 1;
                    cand[nc] = (entry[k], child(k, e.mask, fa, entry[k]));
                    nc += 1;
                }
                let mut m = others;
                while m != 0 {
                    let k = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if let Some((mask, f, t)) = walk.search::<S, W, COUNT>(s, &rest, &child_box(node, k), c) {
                        cand[nc] = (t, child(k, mask, f, t));
                        nc += 1;
                    }
                }
            }
            // Farthest first onto the stack, so the nearest is popped next (the lower slot among equals).
            let cand = &mut cand[..nc];
            cand.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.slot.cmp(&a.1.slot)));
            stack.extend(cand.iter().map(|&(_, e)| e));
        }
        if ANY && walk.open == 0 {
            break;
        }
    }
}

/// Packets of a batch, closest hits or occlusion, with one dispatch.
struct Packets<'a, 'r, const ANY: bool, const COUNT: bool> {
    bvh: &'a Bvh8,
    rays: PacketRays<'r>,
    size: usize,
    opts: PacketOptions,
    scratch: &'a mut PacketScratch,
    counters: &'a mut TraversalCounters,
    answer: &'a mut dyn FnMut(usize, &[Hit]),
}

impl<const ANY: bool, const COUNT: bool> Packets<'_, '_, ANY, COUNT> {
    #[inline(always)]
    fn go<S: Simd + Lanes<W>, const W: usize>(self, s: S) {
        let n = self.rays.len();
        let mut start = 0;
        while start < n {
            let end = (start + self.size).min(n);
            let sub = self.rays.range(start..end);
            trace_packet::<S, W, ANY, COUNT>(s, self.bvh, &sub, self.opts.single_at, self.scratch, self.counters);
            (self.answer)(start, &self.scratch.best);
            start = end;
        }
    }
}

impl<const ANY: bool, const COUNT: bool> Kernel for Packets<'_, '_, ANY, COUNT> {
    type Output = ();
    #[inline(always)]
    fn run<S: Simd>(self, s: S) {
        match self.opts.width {
            PacketWidth::Four => self.go::<S, 4>(s),
            PacketWidth::Eight => self.go::<S, 8>(s),
            PacketWidth::Sixteen => self.go::<S, 16>(s),
        }
    }
}

impl Bvh8 {
    /// Closest hits of `rays` traced in consecutive packets of `size` rays (clamped to `1..=`[`MAX_PACKET`]) by
    /// the SIMD packet kernel or the hybrid (`opts`), with one dispatch: ray `i`'s distance to `t[i]` (`+inf` on
    /// a miss), its triangle to `prim[i]` ([`Hit::MISS`]). Bit for bit [`Bvh8::intersect`]'s answers. Counts the
    /// work into `counters` when given.
    ///
    /// # Panics
    /// If `rays`, `t` and `prim` differ in length.
    #[allow(clippy::too_many_arguments)] // The rays, the answers, how to trace, and where: none implies another.
    pub fn intersect_packets(
        &self,
        rays: PacketRays,
        size: usize,
        t: &mut [f32],
        prim: &mut [u32],
        opts: PacketOptions,
        scratch: &mut PacketScratch,
        counters: Option<&mut TraversalCounters>,
    ) {
        assert!(t.len() == rays.len() && prim.len() == rays.len(), "one answer per ray");
        let mut answer = |start: usize, best: &[Hit]| {
            for (k, h) in best.iter().enumerate() {
                t[start + k] = h.t;
                prim[start + k] = h.prim;
            }
        };
        self.packets::<false>(rays, size, opts, scratch, counters, &mut answer);
    }

    /// Occlusion of `rays` in consecutive packets of `size` rays by the SIMD packet kernel or the hybrid:
    /// `occluded[i]` is true when anything lies on ray `i` within its interval, as [`Bvh8::occluded`] says.
    ///
    /// # Panics
    /// If `rays` and `occluded` differ in length.
    pub fn occluded_packets(
        &self,
        rays: PacketRays,
        size: usize,
        occluded: &mut [bool],
        opts: PacketOptions,
        scratch: &mut PacketScratch,
        counters: Option<&mut TraversalCounters>,
    ) {
        assert_eq!(occluded.len(), rays.len(), "one answer per ray");
        let mut answer = |start: usize, best: &[Hit]| {
            for (k, h) in best.iter().enumerate() {
                occluded[start + k] = h.prim != Hit::MISS;
            }
        };
        self.packets::<true>(rays, size, opts, scratch, counters, &mut answer);
    }

    fn packets<const ANY: bool>(
        &self,
        rays: PacketRays,
        size: usize,
        opts: PacketOptions,
        scratch: &mut PacketScratch,
        counters: Option<&mut TraversalCounters>,
        answer: &mut dyn FnMut(usize, &[Hit]),
    ) {
        let size = size.clamp(1, MAX_PACKET);
        match counters {
            Some(counters) => {
                self.arch.run(Packets::<ANY, true> { bvh: self, rays, size, opts, scratch, counters, answer })
            }
            None => {
                let counters = &mut TraversalCounters::default();
                self.arch.run(Packets::<ANY, false> { bvh: self, rays, size, opts, scratch, counters, answer })
            }
        }
    }
}
