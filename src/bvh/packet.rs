//! Packet kernels after Wald, Boulos & Shirley, "Ray tracing deformable scenes using dynamic bounding volume
//! hierarchies" (TOG 26(1), 2007).
//!
//! A packet walks the tree as one. At each node it looks for its *first active ray*, the first ray (from the one
//! the parent passed down) whose box test succeeds:
//!
//! 1. *first-hit test*: if the current first active ray hits the box, descend at once;
//! 2. *interval-arithmetic test*: otherwise, if every ray's direction has the same sign per axis, bound the whole
//!    packet's entry and exit distances with intervals over its origins and reciprocal directions, and cull the
//!    node if even those bounds miss;
//! 3. otherwise test the following rays one by one; the first that hits becomes the new first active ray, and the
//!    node is culled if none does.
//!
//! Rays before the first active one are known to miss the node and so its whole subtree; the stack carries the
//! index with each node. Leaves test every ray from the first active one on. Children are visited in the order the
//! first active ray's direction sign on the split axis gives.
//!
//! Per-ray data live in fixed arrays on the stack; there is one monomorphisation per capacity (16, 64, 256) so a
//! small packet does not pay for setting up 256 lanes.

use super::aabb::{slab, BoxRule};
use super::node::Node;
use super::triangle::{better, Lanes4, RayPre, TriTest};
use super::{Bvh, TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, PacketRays, MAX_PACKET};

/// Relative padding of the interval-arithmetic bounds, far above the few roundings they carry, so the test never
/// culls a node some ray's own slab test would keep.
pub(in crate::bvh) const IA_PAD: f32 = 1.0 / 1_048_576.0;

/// Bounds of a packet for the interval-arithmetic test: per axis the origins (as the slab test sees them) and
/// reciprocal directions, plus the widest culling interval.
pub(in crate::bvh) struct PacketBounds {
    pub(in crate::bvh) neg: [bool; 3],
    pub(in crate::bvh) near_lo: [f32; 3],
    pub(in crate::bvh) near_hi: [f32; 3],
    pub(in crate::bvh) far_lo: [f32; 3],
    pub(in crate::bvh) far_hi: [f32; 3],
    pub(in crate::bvh) rcp_lo: [f32; 3],
    pub(in crate::bvh) rcp_hi: [f32; 3],
    pub(in crate::bvh) lo: f32,
    pub(in crate::bvh) hi: f32,
}

impl PacketBounds {
    /// The packet's bounds, or `None` when the test would not be valid: directions of mixed sign on some axis
    /// (the reciprocal interval would contain infinity), or any infinite or NaN value.
    pub(in crate::bvh) fn new(pre: &[RayPre]) -> Option<PacketBounds> {
        let first = pre.first()?;
        let mut b = PacketBounds {
            neg: first.neg,
            near_lo: first.org_near,
            near_hi: first.org_near,
            far_lo: first.org_far,
            far_hi: first.org_far,
            rcp_lo: first.rcp,
            rcp_hi: first.rcp,
            lo: first.cull_lo,
            hi: first.cull_hi,
        };
        let mut finite = true;
        for r in pre {
            for a in 0..3 {
                if r.neg[a] != b.neg[a] {
                    return None;
                }
                finite &= r.rcp[a].is_finite() && r.org_near[a].is_finite() && r.org_far[a].is_finite();
                b.near_lo[a] = b.near_lo[a].min(r.org_near[a]);
                b.near_hi[a] = b.near_hi[a].max(r.org_near[a]);
                b.far_lo[a] = b.far_lo[a].min(r.org_far[a]);
                b.far_hi[a] = b.far_hi[a].max(r.org_far[a]);
                b.rcp_lo[a] = b.rcp_lo[a].min(r.rcp[a]);
                b.rcp_hi[a] = b.rcp_hi[a].max(r.rcp[a]);
            }
            finite &= !r.cull_lo.is_nan() && !r.cull_hi.is_nan();
            b.lo = b.lo.min(r.cull_lo);
            b.hi = b.hi.max(r.cull_hi);
        }
        finite.then_some(b)
    }

    /// True when no ray of the packet can hit `n`'s box: the lower bound of every ray's entry exceeds the upper
    /// bound of every ray's exit.
    #[inline]
    fn misses(&self, n: &Node) -> bool {
        let mut entry = self.lo;
        let mut exit = self.hi;
        for a in 0..3 {
            let (near, far) = if self.neg[a] { (n.max[a], n.min[a]) } else { (n.min[a], n.max[a]) };
            let (rl, rh) = (self.rcp_lo[a], self.rcp_hi[a]);
            // Interval products: the extremes of x * r over x in [x0, x1], r in [rl, rh] are at the corners.
            let (x0, x1) = (near - self.near_hi[a], near - self.near_lo[a]);
            entry = entry.max((x0 * rl).min(x0 * rh).min(x1 * rl).min(x1 * rh));
            let (y0, y1) = (far - self.far_hi[a], far - self.far_lo[a]);
            exit = exit.min((y0 * rl).max(y0 * rh).max(y1 * rl).max(y1 * rh));
        }
        entry - entry.abs() * IA_PAD > exit + exit.abs() * IA_PAD
    }
}

/// Node stack entries: node index and the first active ray.
type Stack = [(u32, u32); MAX_DEPTH + 2];

/// Finds the first active ray for node `n` from `fa` on (the three tests of the module docs), skipping rays
/// `skip` says are finished.
#[inline(always)]
fn first_active<B: BoxRule, const COUNT: bool>(
    pre: &[RayPre],
    fa: usize,
    n: &Node,
    bounds: Option<&PacketBounds>,
    skip: impl Fn(usize) -> bool,
    c: &mut TraversalCounters,
) -> Option<usize> {
    if COUNT {
        c.box_tests += 1;
    }
    if slab::<B>(&pre[fa], n).0 {
        return Some(fa);
    }
    if let Some(b) = bounds {
        if b.misses(n) {
            return None;
        }
    }
    for (i, r) in pre.iter().enumerate().skip(fa + 1) {
        if skip(i) {
            continue;
        }
        if COUNT {
            c.box_tests += 1;
        }
        if slab::<B>(r, n).0 {
            return Some(i);
        }
    }
    None
}

/// True when any of `rays` hits `n`'s box.
#[inline(always)]
fn any_hits<B: BoxRule, const COUNT: bool>(rays: &[RayPre], n: &Node, c: &mut TraversalCounters) -> bool {
    for r in rays {
        if COUNT {
            c.box_tests += 1;
        }
        if slab::<B>(r, n).0 {
            return true;
        }
    }
    false
}

/// Closest hits of `rays` into `t` and `prim`, in packets of at most [`MAX_PACKET`].
pub(crate) fn closest<T: TriTest, B: BoxRule, const COUNT: bool>(
    bvh: &Bvh,
    rays: PacketRays,
    t: &mut [f32],
    prim: &mut [u32],
    c: &mut TraversalCounters,
) {
    check_lengths(&rays, &[t.len(), prim.len()]);
    in_packets::<T, B, COUNT, false>(bvh, rays, c, |range, best_t, best_p| {
        t[range.clone()].copy_from_slice(best_t);
        prim[range].copy_from_slice(best_p);
    });
}

/// Occlusion of `rays` into `occluded`, in packets of at most [`MAX_PACKET`].
pub(crate) fn occluded<T: TriTest, B: BoxRule, const COUNT: bool>(
    bvh: &Bvh,
    rays: PacketRays,
    occluded: &mut [bool],
    c: &mut TraversalCounters,
) {
    check_lengths(&rays, &[occluded.len()]);
    in_packets::<T, B, COUNT, true>(bvh, rays, c, |range, _, best_p| {
        for (o, &p) in occluded[range].iter_mut().zip(best_p) {
            *o = p != Hit::MISS;
        }
    });
}

/// Traces `rays` in consecutive packets of at most [`MAX_PACKET`], each with the kernel monomorphised for the
/// smallest capacity (16, 64, 256) that holds it, and hands each packet's answers to `answers` with the packet's
/// range.
#[inline(always)]
fn in_packets<T: TriTest, B: BoxRule, const COUNT: bool, const ANY: bool>(
    bvh: &Bvh,
    rays: PacketRays,
    c: &mut TraversalCounters,
    mut answers: impl FnMut(std::ops::Range<usize>, &[f32], &[u32]),
) {
    let n = rays.len();
    let mut start = 0;
    while start < n {
        let end = (start + MAX_PACKET).min(n);
        let sub = rays.range(start..end);
        let out = |t: &[f32], p: &[u32]| answers(start..end, t, p);
        match end - start {
            1..=16 => packet::<T, B, COUNT, ANY, 16, 4>(bvh, sub, c, out),
            17..=64 => packet::<T, B, COUNT, ANY, 64, 16>(bvh, sub, c, out),
            _ => packet::<T, B, COUNT, ANY, MAX_PACKET, { MAX_PACKET / 4 }>(bvh, sub, c, out),
        }
        start = end;
    }
}

/// One packet of up to `CAP` rays (`GROUPS = CAP / 4` lanes of four): closest hits, or with `ANY` any hit per ray
/// (a ray is finished at its first hit, the packet when every ray is). Calls `answers` once with every ray's
/// distance and triangle ([`Hit::MISS`] on a miss).
fn packet<T: TriTest, B: BoxRule, const COUNT: bool, const ANY: bool, const CAP: usize, const GROUPS: usize>(
    bvh: &Bvh,
    rays: PacketRays,
    c: &mut TraversalCounters,
    answers: impl FnOnce(&[f32], &[u32]),
) {
    let n = rays.len().min(CAP);
    let mut best_t = [f32::INFINITY; CAP];
    let mut best_p = [Hit::MISS; CAP];
    if !bvh.tris.is_empty() {
        let mut pre = [RayPre::UNUSED; CAP];
        for (i, p) in pre.iter_mut().enumerate().take(n) {
            *p = bvh.pre::<B>(&rays.ray(i));
        }
        let pre = &mut pre[..n];
        let bounds = PacketBounds::new(pre);
        // An incoherent packet (directions of mixed signs) has many rays past the first active one that miss a
        // leaf; a box test per group of four then saves the group's triangle tests. A coherent packet's groups
        // nearly all hit, so there the box test would be pure cost.
        let cull_groups = bounds.is_none();
        let mut lanes = [Lanes4::UNUSED; GROUPS];
        for (l, rays) in lanes.iter_mut().zip(pre.chunks(4)) {
            *l = Lanes4::new(rays);
        }
        // Any-hit: a ray with a hit is finished, and is skipped from then on.
        let mut remaining = n;
        let mut stack: Stack = [(0, 0); MAX_DEPTH + 2];
        let mut sp = 1;
        'traverse: while sp > 0 {
            sp -= 1;
            let (node, fa) = stack[sp];
            let fa = if ANY {
                // Finished rays are skipped before the first-hit test.
                let Some(fa) = (fa as usize..n).find(|&i| !finished::<ANY>(&best_p, i)) else {
                    continue;
                };
                fa
            } else {
                fa as usize
            };
            let nd = bvh.node(node);
            if COUNT {
                c.packet_nodes += 1;
                c.active_lanes += (fa..n).filter(|&i| !finished::<ANY>(&best_p, i)).count() as u64;
            }
            let skip = |i| finished::<ANY>(&best_p, i);
            let Some(fa) = first_active::<B, COUNT>(pre, fa, nd, bounds.as_ref(), skip, c) else {
                continue;
            };
            if nd.is_leaf() {
                let first = nd.index as usize;
                let leaf = bvh.tris.get(first..first + nd.count() as usize).unwrap_or(&[]);
                // Four rays per triangle test, from the group holding the first active ray (the rays before it in
                // that group are tested too: a needless test cannot change an answer, a missed one could).
                for (g, lanes) in lanes.iter().enumerate().take(n.div_ceil(4)).skip(fa / 4) {
                    let (s, e) = (4 * g, (4 * g + 4).min(n));
                    // The lanes whose answers are still open: the group's rays, less those finished (any-hit).
                    let mut open = (s..e).filter(|&i| !finished::<ANY>(&best_p, i)).fold(0u32, |m, i| m | 1 << (i - s));
                    if open == 0 || (cull_groups && g != fa / 4 && !any_hits::<B, COUNT>(&pre[s..e], nd, c)) {
                        continue;
                    }
                    for tri in leaf {
                        if COUNT {
                            c.prim_tests += u64::from(open.count_ones());
                        }
                        let (hit, t) = T::intersect4(lanes, &pre[s..e], tri);
                        let mut hit = hit & open;
                        if ANY {
                            open &= !hit;
                            remaining -= hit.count_ones() as usize;
                        }
                        while hit != 0 {
                            let l = hit.trailing_zeros() as usize;
                            hit &= hit - 1;
                            let i = s + l;
                            if ANY || better(t[l], tri.id, best_t[i], best_p[i]) {
                                best_t[i] = t[l];
                                best_p[i] = tri.id;
                                if !ANY {
                                    pre[i].cull_hi = pre[i].widen::<B>(t[l]);
                                }
                            }
                        }
                        if ANY {
                            if remaining == 0 {
                                break 'traverse;
                            }
                            if open == 0 {
                                break;
                            }
                        }
                    }
                }
            } else {
                let first_child = nd.index;
                let (near, far) = if pre[fa].neg[nd.axis()] {
                    (first_child + 1, first_child)
                } else {
                    (first_child, first_child + 1)
                };
                stack[sp] = (far, fa as u32);
                stack[sp + 1] = (near, fa as u32);
                sp += 2;
            }
        }
    }
    answers(&best_t[..n], &best_p[..n]);
}

/// With `ANY`, ray `i` is finished once it has a hit; closest-hit rays are never finished early.
#[inline(always)]
fn finished<const ANY: bool>(best_p: &[u32], i: usize) -> bool {
    ANY && best_p[i] != Hit::MISS
}

/// The packet's contract: every slice has one length.
fn check_lengths(rays: &PacketRays, outputs: &[usize]) {
    let n = rays.len();
    let ins = [rays.oy.len(), rays.oz.len(), rays.dx.len(), rays.dy.len(), rays.dz.len(), rays.tnear.len()];
    assert!(
        ins.iter().chain(std::iter::once(&rays.tfar.len())).chain(outputs).all(|&l| l == n),
        "packet slices differ in length"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::aabb::Conservative;
    use crate::ray::Ray;
    use glam::Vec3;

    /// The interval-arithmetic test is conservative: whenever it culls a node, every ray of the packet misses the
    /// node by its own slab test. Checked on random coherent packets (shared direction signs, as the test
    /// requires), including grazing ones whose rays touch a box face, at several scales.
    #[test]
    fn interval_test_never_culls_a_box_a_ray_hits() {
        let mut seed = 0x9e3779b97f4a7c15u64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut culled, mut checked) = (0, 0);
        for case in 0..20000 {
            let scale = [1e-4f32, 1.0, 1e6][case % 3];
            let lo = Vec3::new(rnd(), rnd(), rnd()) * scale;
            let hi = lo + Vec3::new(rnd(), rnd(), rnd()) * scale;
            let node = Node { min: lo.to_array(), max: hi.to_array(), index: 0, meta: 0 };
            let signs = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).signum();
            let base = Vec3::new(rnd(), rnd(), rnd()) * 3.0 * scale - Vec3::splat(scale);
            let spread = [1e-6f32, 1e-3, 0.1][(case / 3) % 3];
            let pre: Vec<RayPre> = (0..16)
                .map(|_| {
                    let dir = (Vec3::new(rnd(), rnd(), rnd()) + 0.01) * signs;
                    let origin = base + Vec3::new(rnd(), rnd(), rnd()) * spread * scale;
                    let ray = Ray { origin, direction: dir, tnear: 0.0, tfar: f32::INFINITY };
                    RayPre::new::<Conservative>(&ray, 2.0 * scale)
                })
                .collect();
            let Some(bounds) = PacketBounds::new(&pre) else { continue };
            checked += 1;
            if bounds.misses(&node) {
                culled += 1;
                for r in &pre {
                    assert!(!slab::<Conservative>(r, &node).0, "interval test culled a box ray {r:?} hits ({node:?})");
                }
            }
        }
        assert!(culled > 100 && checked > 1000, "culled {culled} of {checked}");
    }
}
