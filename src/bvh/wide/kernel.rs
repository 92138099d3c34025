//! Single-ray traversal of a wide tree: every child box of a node in one SIMD step, hit children ordered by entry
//! distance, stacked entries culled on pop once a closer hit is known.
//!
//! Ordering is "branchy" (tinybvh): one hit child is taken at once, two are ordered by one comparison (the far one
//! pushed), three or more are insertion-sorted onto the stack, nearest on top, and the top is popped at once.

use super::lanes::{watertight, One, TriLanes, TriRay, Two};
use super::{ChildRef, TriBlock, WideBvh, WideNode, BLOCK};
use crate::bvh::aabb::{BoxRule, Conservative};
use crate::bvh::triangle::{better, widen, RayCore};
use crate::bvh::{TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, PacketRays, Ray};
use crate::simd::{F32s, Kernel, Lanes, Mask, Simd};

/// Stack capacity, a power of two so that indices masked with `STACK - 1` need no bounds check. The stack holds at
/// most the not yet visited siblings of the nodes on the current path: at most 7 per level, and the tree is at
/// most `MAX_DEPTH` levels deep (each wide level spans at least one binary level).
const STACK: usize = 512;
const _: () = assert!(STACK.is_power_of_two() && STACK > 7 * MAX_DEPTH + 1);

/// A stacked child and the distance at which the ray enters its box.
#[derive(Clone, Copy)]
struct Entry {
    r: ChildRef,
    t: f32,
}

/// The traversal stack, reused across the rays of a batch.
pub(super) struct Stack([Entry; STACK]);

impl Stack {
    pub(super) fn new() -> Stack {
        Stack([Entry { r: ChildRef::EMPTY, t: 0.0 }; STACK])
    }

    #[inline(always)]
    fn push(&mut self, e: Entry, sp: &mut usize) {
        self.0[*sp & (STACK - 1)] = e;
        *sp += 1;
    }

    /// The entry below `sp`, which must be at least 1.
    #[inline(always)]
    fn pop(&self, sp: &mut usize) -> Entry {
        *sp -= 1;
        self.0[*sp & (STACK - 1)]
    }
}

/// One ray as the single-ray walk reads it: the node test's data, the culling slack and the triangle test's data,
/// taken from [`RayCore`] (no `RayPre`, whose SIMD copies only the binary kernels read, is built).
#[derive(Clone, Copy)]
pub(super) struct OneRay {
    org_near: [f32; 3],
    org_far: [f32; 3],
    rcp: [f32; 3],
    neg: [bool; 3],
    cull_lo: f32,
    /// The culling bound with no hit yet.
    pub(super) cull_hi: f32,
    slack: f32,
    pub(super) tri: TriRay,
}

impl OneRay {
    #[inline(always)]
    fn new(ray: &Ray, scale: f32) -> OneRay {
        OneRay::from_core(&RayCore::new::<Conservative>(ray, scale))
    }

    /// The ray whose per-ray values are `c` (a packet ray's are its `RayPre`'s core).
    #[inline(always)]
    pub(super) fn from_core(c: &RayCore) -> OneRay {
        OneRay {
            org_near: c.org_near,
            org_far: c.org_far,
            rcp: c.rcp,
            neg: c.neg,
            cull_lo: c.cull_lo,
            cull_hi: c.cull_hi,
            slack: c.slack,
            tri: TriRay::new(c),
        }
    }

    /// The culling bound of a best hit at `t`.
    #[inline(always)]
    pub(super) fn widen(&self, t: f32) -> f32 {
        widen::<Conservative>(t, self.slack)
    }
}

/// The per-ray data of the node test, in lanes: the binary kernels' slab-test data splatted, and the plane indices
/// of the entry and exit planes per axis.
pub(super) struct NodeRay<V> {
    org_near: [V; 3],
    org_far: [V; 3],
    rcp: [V; 3],
    cull_lo: V,
    inf: V,
    exit_pad: V,
    near: [usize; 3],
    far: [usize; 3],
}

/// The node test's data of a ray with these slab origins, reciprocal direction, direction signs and lower culling
/// bound (the fields of [`RayCore`] of those names).
#[inline(always)]
pub(super) fn node_ray<S: Lanes<N>, const N: usize>(
    s: S,
    org_near: [f32; 3],
    org_far: [f32; 3],
    rcp: [f32; 3],
    neg: [bool; 3],
    cull_lo: f32,
) -> NodeRay<<S as Lanes<N>>::V> {
    macro_rules! sp {
        ($x:expr) => {
            <S as Lanes<N>>::splat(s, $x)
        };
    }
    let octant = neg[0] as usize | (neg[1] as usize) << 1 | (neg[2] as usize) << 2;
    let (near, far) = PLANES[octant];
    NodeRay {
        org_near: [sp!(org_near[0]), sp!(org_near[1]), sp!(org_near[2])],
        org_far: [sp!(org_far[0]), sp!(org_far[1]), sp!(org_far[2])],
        rcp: [sp!(rcp[0]), sp!(rcp[1]), sp!(rcp[2])],
        cull_lo: sp!(cull_lo),
        inf: sp!(f32::INFINITY),
        exit_pad: sp!(Conservative::EXIT_PAD),
        near,
        far,
    }
}

/// Per ray octant (bit `a` set when the direction's component `a` has its sign bit set): the planes a ray enters
/// and leaves each slab through, as indices into [`WideNode::planes`] (the upper bound is entered first along a
/// negative direction).
const PLANES: [([usize; 3], [usize; 3]); 8] = {
    let mut t = [([0; 3], [0; 3]); 8];
    let mut o = 0;
    while o < 8 {
        let mut a = 0;
        while a < 3 {
            let neg = o >> a & 1;
            t[o].0[a] = a + 3 * neg;
            t[o].1[a] = a + 3 * (1 - neg);
            a += 1;
        }
        o += 1;
    }
    t
};

/// The slab test of every child box of `node` at once: the mask of the children hit and the entry distances.
///
/// Lane for lane this decides exactly as the binary kernels' `slab` on the same box: the same products
/// `(plane - origin) * rcp`, NaN slabs ignored (a NaN is the first operand of `max`/`min`, which then return the
/// accumulator), a NaN `cull_lo` or `cull_hi` making the box a miss, and `entry <= min(exit, cull_hi)`, which is
/// `entry <= exit && entry <= cull_hi` for non-NaN operands.
#[inline(always)]
pub(super) fn node_test<S: Lanes<N>, const N: usize>(
    s: S,
    node: &WideNode<N>,
    nr: &NodeRay<<S as Lanes<N>>::V>,
    cull_hi: <S as Lanes<N>>::V,
) -> (u32, <S as Lanes<N>>::V) {
    // Macros, not closures, here and in the other lane code: a closure is compiled without the SIMD path's target
    // features unless it is inlined (so far it always was; a macro does not depend on that).
    macro_rules! ld {
        ($k:expr) => {
            <S as Lanes<N>>::load(s, &node.planes[$k])
        };
    }
    let tnx = (ld!(nr.near[0]) - nr.org_near[0]) * nr.rcp[0];
    let tny = (ld!(nr.near[1]) - nr.org_near[1]) * nr.rcp[1];
    let tnz = (ld!(nr.near[2]) - nr.org_near[2]) * nr.rcp[2];
    let tfx = (ld!(nr.far[0]) - nr.org_far[0]) * nr.rcp[0];
    let tfy = (ld!(nr.far[1]) - nr.org_far[1]) * nr.rcp[1];
    let tfz = (ld!(nr.far[2]) - nr.org_far[2]) * nr.rcp[2];
    let entry = tnz.max(tny.max(tnx.max(nr.cull_lo)));
    let exit = tfz.min(tfy.min(tfx.min(nr.inf))) * nr.exit_pad;
    (entry.le(exit.min(cull_hi)).bits(), entry)
}

/// Folds the accepted lanes `mask` (distances `t`) of a leaf test into `best` by the tie rule; true if it improved.
#[inline(always)]
fn take<S: Simd, L: TriLanes<S>>(l: &L, mask: u32, t: &[f32], best: &mut Hit) -> bool {
    let mut improved = false;
    let mut m = mask;
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        let (b, j) = l.block(k);
        if better(t[k], b.id[j], best.t, best.prim) {
            *best = Hit { t: t[k], prim: b.id[j] };
            improved = true;
        }
    }
    improved
}

/// The lane mask of the first `min(left, width)` lanes: the real triangles of a test of `width` lanes when `left`
/// triangles of the leaf remain.
#[inline(always)]
fn lanes(left: u32, width: usize) -> u32 {
    (1u32 << left.min(width as u32)) - 1
}

/// Closest hit among a leaf's `count` triangles, two blocks at a time, then one.
#[inline(always)]
pub(super) fn leaf_closest<S: Simd>(s: S, blocks: &[TriBlock], count: u32, r: &TriRay, best: &mut Hit) -> bool {
    let mut improved = false;
    let mut left = count;
    let mut pairs = blocks.chunks_exact(2);
    for pair in &mut pairs {
        let l = Two(&pair[0], &pair[1]);
        let (m, t) = watertight(s, &l, r, lanes(left, 2 * BLOCK));
        left = left.saturating_sub(2 * BLOCK as u32);
        improved |= take::<S, _>(&l, m, t.as_ref(), best);
    }
    if let [b] = pairs.remainder() {
        let l = One(b);
        let (m, t) = watertight(s, &l, r, lanes(left, BLOCK));
        improved |= take::<S, _>(&l, m, t.as_ref(), best);
    }
    improved
}

/// Any hit among a leaf's `count` triangles, two blocks at a time, then one; counts the triangles of each group
/// tested.
#[inline(always)]
pub(super) fn leaf_any<S: Simd, const COUNT: bool>(
    s: S,
    blocks: &[TriBlock],
    count: u32,
    r: &TriRay,
    c: &mut TraversalCounters,
) -> bool {
    let mut left = count;
    let mut pairs = blocks.chunks_exact(2);
    for pair in &mut pairs {
        let valid = lanes(left, 2 * BLOCK);
        if COUNT {
            c.prim_tests += valid.count_ones() as u64;
        }
        left = left.saturating_sub(2 * BLOCK as u32);
        if watertight(s, &Two(&pair[0], &pair[1]), r, valid).0 != 0 {
            return true;
        }
    }
    if let [b] = pairs.remainder() {
        let valid = lanes(left, BLOCK);
        if COUNT {
            c.prim_tests += valid.count_ones() as u64;
        }
        if watertight(s, &One(b), r, valid).0 != 0 {
            return true;
        }
    }
    false
}

/// A leaf's blocks, or none for [`ChildRef::EMPTY`].
#[inline(always)]
pub(super) fn leaf_blocks<const N: usize>(bvh: &WideBvh<N>, leaf: ChildRef) -> &[TriBlock] {
    let first = leaf.index() as usize;
    let n = (leaf.count() as usize).div_ceil(BLOCK);
    bvh.blocks.get(first..first.saturating_add(n)).unwrap_or(&[])
}

/// Pushes the children of `mask` (at least two) and returns the one to visit next: the nearest by entry distance
/// `d` (the lowest lane among equals); of two, the other is pushed; of more, one pass over the hit lanes in lane
/// order keeps the nearest so far and pushes the farther of it and each next lane (so the others are pushed, each
/// once). (A full sort of three or more costs more instructions than it saves on this collapse's trees; measured.)
///
/// Lane indices are taken modulo `N` (they are below `N`: `mask` has only the node's lanes), which the compiler
/// sees, so `d` and `node.child` are indexed without a bounds check.
#[inline(always)]
fn order<const N: usize>(node: &WideNode<N>, mask: u32, d: &[f32], stack: &mut Stack, sp: &mut usize) -> ChildRef {
    let d = &d[..N];
    let first = lane::<N>(mask);
    let rest = mask & (mask - 1);
    let second = lane::<N>(rest);
    if rest & (rest - 1) == 0 {
        let (near, far) = if d[first] <= d[second] { (first, second) } else { (second, first) };
        stack.push(Entry { r: node.child[far], t: d[far] }, sp);
        return node.child[near];
    }
    // Three or more: the nearest so far against each next lane; the farther is pushed. `<` keeps the lower lane
    // among equals, as nearest-first in lane order did.
    let mut near = first;
    let mut m = rest;
    while m != 0 {
        let k = lane::<N>(m);
        m &= m - 1;
        let (keep, push) = if d[k] < d[near] { (k, near) } else { (near, k) };
        stack.push(Entry { r: node.child[push], t: d[push] }, sp);
        near = keep;
    }
    node.child[near]
}

/// The lowest lane of the non-empty lane mask `m` of an `N`-wide node, taken modulo `N` (it is below `N`), so that
/// the compiler sees the bound and indexes `N`-arrays with it unchecked.
#[inline(always)]
fn lane<const N: usize>(m: u32) -> usize {
    m.trailing_zeros() as usize % N
}

/// The closest hit of `ray` from the root.
#[inline(always)]
fn closest<S: Lanes<N>, const N: usize, const COUNT: bool>(
    s: S,
    bvh: &WideBvh<N>,
    ray: &Ray,
    stack: &mut Stack,
    c: &mut TraversalCounters,
) -> Hit {
    if bvh.blocks.is_empty() {
        return Hit::NONE;
    }
    let r = OneRay::new(ray, bvh.scale);
    walk::<S, N, false, COUNT>(s, bvh, &r, ChildRef::node(0), Hit::NONE, r.cull_hi, stack, c)
}

/// True when anything lies on `ray` within its interval, from the root.
#[inline(always)]
fn occluded<S: Lanes<N>, const N: usize, const COUNT: bool>(
    s: S,
    bvh: &WideBvh<N>,
    ray: &Ray,
    stack: &mut Stack,
    c: &mut TraversalCounters,
) -> bool {
    if bvh.blocks.is_empty() {
        return false;
    }
    let r = OneRay::new(ray, bvh.scale);
    walk::<S, N, true, COUNT>(s, bvh, &r, ChildRef::node(0), Hit::NONE, r.cull_hi, stack, c).is_hit()
}

/// The closest hit of the ray `r` in the subtree `start`, given the best hit `best` found so far and its culling
/// bound `cull_hi` (`r.cull_hi` when there is none): the single-ray walk, also what a hybrid packet continues with
/// once few of its rays remain.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // One ray's whole state; a struct for it would be built and torn down per call.
pub(super) fn closest_from<S: Lanes<N>, const N: usize, const COUNT: bool>(
    s: S,
    bvh: &WideBvh<N>,
    r: &OneRay,
    start: ChildRef,
    best: Hit,
    cull_hi: f32,
    stack: &mut Stack,
    c: &mut TraversalCounters,
) -> Hit {
    walk::<S, N, false, COUNT>(s, bvh, r, start, best, cull_hi, stack, c)
}

/// True when the ray `r` hits anything in the subtree `start`: the single-ray any-hit walk.
#[inline(always)]
pub(super) fn occluded_from<S: Lanes<N>, const N: usize, const COUNT: bool>(
    s: S,
    bvh: &WideBvh<N>,
    r: &OneRay,
    start: ChildRef,
    stack: &mut Stack,
    c: &mut TraversalCounters,
) -> bool {
    walk::<S, N, true, COUNT>(s, bvh, r, start, Hit::NONE, r.cull_hi, stack, c).is_hit()
}

/// The single-ray walk of the ray `r` in the subtree `start`, closest hit (`ANY = false`: the best of `best` and every hit
/// found, culling with `cull_hi`, the bound of `best`) or any hit (`ANY = true`: a hit, not necessarily the
/// nearest, as soon as one is found; [`Hit::NONE`] if none). One walk for both, monomorphised per `ANY`: they
/// differ only at a leaf (the any-hit leaf stops at its first hitting group of blocks) and in the culling bound,
/// which only a closest-hit walk tightens.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // One ray's whole state; a struct for it would be built and torn down per call.
fn walk<S: Lanes<N>, const N: usize, const ANY: bool, const COUNT: bool>(
    s: S,
    bvh: &WideBvh<N>,
    r: &OneRay,
    start: ChildRef,
    mut best: Hit,
    cull_hi: f32,
    stack: &mut Stack,
    c: &mut TraversalCounters,
) -> Hit {
    let nr = node_ray::<S, N>(s, r.org_near, r.org_far, r.rcp, r.neg, r.cull_lo);
    // The any-hit leaf reads this copy through an opaque reference (below); a copy, so that only the triangle
    // data, not the whole `OneRay`, has to live in memory.
    let tri = r.tri;
    let mut cull_hi_s = cull_hi;
    let mut cull_hi = <S as Lanes<N>>::splat(s, cull_hi_s);
    let mut sp = 0;
    let mut cur = start;
    'walk: loop {
        if !cur.is_leaf() {
            let node = &bvh.nodes[cur.index() as usize];
            if COUNT {
                c.box_tests += node.children() as u64;
            }
            let (mask, entry) = node_test::<S, N>(s, node, &nr, cull_hi);
            if mask != 0 {
                if mask & (mask - 1) == 0 {
                    cur = node.child[lane::<N>(mask)];
                } else {
                    cur = order(node, mask, entry.to_array().as_ref(), stack, &mut sp);
                }
                continue 'walk;
            }
        } else if ANY {
            let blocks = leaf_blocks(bvh, cur);
            // The triangle test's ray data is read through an opaque reference, so that the compiler keeps its
            // splats and double-precision copies in the leaf instead of hoisting them into the per-ray setup:
            // most shadow rays reach no leaf (about 1,300 leaf tests for 40,000 conference shadow rays), and
            // paid them for nothing. Only where the values are loaded changes, not what they are.
            if leaf_any::<S, COUNT>(s, blocks, cur.count(), std::hint::black_box(&tri), c) {
                // Which triangle occludes is not the any-hit answer; a hit is.
                return Hit { t: 0.0, prim: 0 };
            }
        } else {
            let blocks = leaf_blocks(bvh, cur);
            if COUNT && !blocks.is_empty() {
                c.prim_tests += cur.count() as u64;
            }
            if leaf_closest(s, blocks, cur.count(), &r.tri, &mut best) {
                cull_hi_s = r.widen(best.t);
                cull_hi = <S as Lanes<N>>::splat(s, cull_hi_s);
            }
        }
        // Pop, culling entries entered beyond the best hit: `<=` keeps ties, and the widening keeps near-ties.
        // (An any-hit walk never tightens its bound, and every stacked entry passed it when pushed.)
        loop {
            if sp == 0 {
                return best;
            }
            let e = stack.pop(&mut sp);
            if ANY || e.t <= cull_hi_s {
                cur = e.r;
                continue 'walk;
            }
        }
    }
}

/// Rays a batch kernel reads, by index: a slice of [`Ray`]s or a structure-of-arrays stream.
pub(crate) trait RaySource {
    /// How many rays.
    fn len(&self) -> usize;
    /// Ray `i`, `i < len()`.
    fn ray(&self, i: usize) -> Ray;
}

impl RaySource for &[Ray] {
    #[inline(always)]
    fn len(&self) -> usize {
        <[Ray]>::len(self)
    }
    #[inline(always)]
    fn ray(&self, i: usize) -> Ray {
        self[i]
    }
}

impl RaySource for PacketRays<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        PacketRays::len(self)
    }
    #[inline(always)]
    fn ray(&self, i: usize) -> Ray {
        PacketRays::ray(self, i)
    }
}

/// Where a closest-hit batch kernel writes ray `i`'s hit: a slice of [`Hit`]s or distance and triangle columns.
pub(crate) trait HitSink {
    /// Stores ray `i`'s hit.
    fn set(&mut self, i: usize, hit: Hit);
}

impl HitSink for &mut [Hit] {
    #[inline(always)]
    fn set(&mut self, i: usize, hit: Hit) {
        self[i] = hit;
    }
}

impl HitSink for (&mut [f32], &mut [u32]) {
    #[inline(always)]
    fn set(&mut self, i: usize, hit: Hit) {
        self.0[i] = hit.t;
        self.1[i] = hit.prim;
    }
}

/// Closest hits of a batch.
pub(super) struct Closest<'a, R, H, const N: usize, const COUNT: bool> {
    pub(super) bvh: &'a WideBvh<N>,
    pub(super) rays: R,
    pub(super) hits: H,
    pub(super) counters: &'a mut TraversalCounters,
}

/// Occlusion of a batch.
pub(super) struct Occluded<'a, R, const N: usize, const COUNT: bool> {
    pub(super) bvh: &'a WideBvh<N>,
    pub(super) rays: R,
    pub(super) occluded: &'a mut [bool],
    pub(super) counters: &'a mut TraversalCounters,
}

/// The batch kernels of one width (the lane type of the node test depends on it).
macro_rules! batch_kernels {
    ($n:literal) => {
        impl<R: RaySource, H: HitSink, const COUNT: bool> Kernel for Closest<'_, R, H, $n, COUNT> {
            type Output = ();
            #[inline(always)]
            fn run<S: Simd>(mut self, s: S) {
                let mut stack = Stack::new();
                for i in 0..self.rays.len() {
                    let hit = closest::<S, $n, COUNT>(s, self.bvh, &self.rays.ray(i), &mut stack, self.counters);
                    self.hits.set(i, hit);
                }
            }
        }

        impl<R: RaySource, const COUNT: bool> Kernel for Occluded<'_, R, $n, COUNT> {
            type Output = ();
            #[inline(always)]
            fn run<S: Simd>(self, s: S) {
                let mut stack = Stack::new();
                for (i, o) in self.occluded.iter_mut().enumerate().take(self.rays.len()) {
                    *o = occluded::<S, $n, COUNT>(s, self.bvh, &self.rays.ray(i), &mut stack, self.counters);
                }
            }
        }
    };
}

batch_kernels!(4);
batch_kernels!(8);
