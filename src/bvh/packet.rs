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

use super::aabb::slab;
use super::node::Node;
use super::triangle::{better, Lanes4, RayPre, TriTest};
use super::{Bvh, TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, PacketRays, MAX_PACKET};

/// Relative padding of the interval-arithmetic bounds, far above the few roundings they carry, so the test never
/// culls a node some ray's own slab test would keep.
const IA_PAD: f32 = 1.0 / 1_048_576.0;

/// Bounds of a packet for the interval-arithmetic test: per axis the origins (as the slab test sees them) and
/// reciprocal directions, plus the widest culling interval.
struct PacketBounds {
    neg: [bool; 3],
    near_lo: [f32; 3],
    near_hi: [f32; 3],
    far_lo: [f32; 3],
    far_hi: [f32; 3],
    rcp_lo: [f32; 3],
    rcp_hi: [f32; 3],
    lo: f32,
    hi: f32,
}

impl PacketBounds {
    /// The packet's bounds, or `None` when the test would not be valid: directions of mixed sign on some axis
    /// (the reciprocal interval would contain infinity), or any infinite or NaN value.
    fn new(pre: &[RayPre]) -> Option<PacketBounds> {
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
fn first_active<const COUNT: bool>(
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
    if slab(&pre[fa], n).0 {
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
        if slab(r, n).0 {
            return Some(i);
        }
    }
    None
}

/// True when any of `rays` hits `n`'s box.
#[inline(always)]
fn any_hits<const COUNT: bool>(rays: &[RayPre], n: &Node, c: &mut TraversalCounters) -> bool {
    for r in rays {
        if COUNT {
            c.box_tests += 1;
        }
        if slab(r, n).0 {
            return true;
        }
    }
    false
}

pub(crate) fn intersect<T: TriTest, const COUNT: bool>(
    bvh: &Bvh,
    rays: PacketRays,
    t: &mut [f32],
    prim: &mut [u32],
    c: &mut TraversalCounters,
) {
    let n = rays.len();
    check_lengths(&rays, &[t.len(), prim.len()]);
    let mut start = 0;
    while start < n {
        let end = (start + MAX_PACKET).min(n);
        let sub = slice(&rays, start, end);
        let (ts, ps) = (&mut t[start..end], &mut prim[start..end]);
        match end - start {
            1..=16 => intersect_packet::<T, COUNT, 16, 4>(bvh, sub, ts, ps, c),
            17..=64 => intersect_packet::<T, COUNT, 64, 16>(bvh, sub, ts, ps, c),
            _ => intersect_packet::<T, COUNT, MAX_PACKET, { MAX_PACKET / 4 }>(bvh, sub, ts, ps, c),
        }
        start = end;
    }
}

/// One packet of up to `CAP` rays; `GROUPS = CAP / 4` lanes of four.
fn intersect_packet<T: TriTest, const COUNT: bool, const CAP: usize, const GROUPS: usize>(
    bvh: &Bvh,
    rays: PacketRays,
    t_out: &mut [f32],
    prim_out: &mut [u32],
    c: &mut TraversalCounters,
) {
    let n = rays.len().min(CAP);
    let mut best_t = [f32::INFINITY; CAP];
    let mut best_p = [Hit::MISS; CAP];
    if !bvh.tris.is_empty() {
        let mut pre = [RayPre::UNUSED; CAP];
        for (i, p) in pre.iter_mut().enumerate().take(n) {
            *p = bvh.pre(&rays.ray(i));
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
        let mut stack: Stack = [(0, 0); MAX_DEPTH + 2];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let (node, fa) = stack[sp];
            let nd = bvh.node(node);
            if COUNT {
                c.packet_nodes += 1;
                c.active_lanes += (n - fa as usize) as u64;
            }
            let Some(fa) = first_active::<COUNT>(pre, fa as usize, nd, bounds.as_ref(), |_| false, c) else {
                continue;
            };
            if nd.is_leaf() {
                let first = nd.index as usize;
                let leaf = bvh.tris.get(first..first + nd.count() as usize).unwrap_or(&[]);
                if COUNT {
                    c.prim_tests += (leaf.len() * (n - fa / 4 * 4)) as u64;
                }
                // Four rays per triangle test, from the group holding the first active ray (the rays before it in
                // that group are tested too: a needless test cannot change an answer, a missed one could).
                for (g, lanes) in lanes.iter().enumerate().take(n.div_ceil(4)).skip(fa / 4) {
                    let (s, e) = (4 * g, (4 * g + 4).min(n));
                    if cull_groups && g != fa / 4 && !any_hits::<COUNT>(&pre[s..e], nd, c) {
                        continue;
                    }
                    for tri in leaf {
                        let (mut mask, t) = T::intersect4(lanes, &pre[s..e], tri);
                        mask &= (1 << (e - s)) - 1;
                        while mask != 0 {
                            let l = mask.trailing_zeros() as usize;
                            mask &= mask - 1;
                            let i = s + l;
                            if better(t[l], tri.id, best_t[i], best_p[i]) {
                                best_t[i] = t[l];
                                best_p[i] = tri.id;
                                pre[i].cull_hi = pre[i].widen(t[l]);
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
    t_out.copy_from_slice(&best_t[..n]);
    prim_out.copy_from_slice(&best_p[..n]);
}

pub(crate) fn occluded<T: TriTest, const COUNT: bool>(
    bvh: &Bvh,
    rays: PacketRays,
    occluded: &mut [bool],
    c: &mut TraversalCounters,
) {
    let n = rays.len();
    check_lengths(&rays, &[occluded.len()]);
    let mut start = 0;
    while start < n {
        let end = (start + MAX_PACKET).min(n);
        let sub = slice(&rays, start, end);
        let out = &mut occluded[start..end];
        match end - start {
            1..=16 => occluded_packet::<T, COUNT, 16, 4>(bvh, sub, out, c),
            17..=64 => occluded_packet::<T, COUNT, 64, 16>(bvh, sub, out, c),
            _ => occluded_packet::<T, COUNT, MAX_PACKET, { MAX_PACKET / 4 }>(bvh, sub, out, c),
        }
        start = end;
    }
}

/// One packet of up to `CAP` rays; `GROUPS = CAP / 4` lanes of four.
fn occluded_packet<T: TriTest, const COUNT: bool, const CAP: usize, const GROUPS: usize>(
    bvh: &Bvh,
    rays: PacketRays,
    out: &mut [bool],
    c: &mut TraversalCounters,
) {
    let n = rays.len().min(CAP);
    let mut done = [false; CAP];
    if !bvh.tris.is_empty() {
        let mut pre = [RayPre::UNUSED; CAP];
        for (i, p) in pre.iter_mut().enumerate().take(n) {
            *p = bvh.pre(&rays.ray(i));
        }
        let pre = &pre[..n];
        let bounds = PacketBounds::new(pre);
        // An incoherent packet (directions of mixed signs) has many rays past the first active one that miss a
        // leaf; a box test per group of four then saves the group's triangle tests. A coherent packet's groups
        // nearly all hit, so there the box test would be pure cost.
        let cull_groups = bounds.is_none();
        let mut lanes = [Lanes4::UNUSED; GROUPS];
        for (l, rays) in lanes.iter_mut().zip(pre.chunks(4)) {
            *l = Lanes4::new(rays);
        }
        let mut remaining = n;
        let mut stack: Stack = [(0, 0); MAX_DEPTH + 2];
        let mut sp = 1;
        'traverse: while sp > 0 {
            sp -= 1;
            let (node, fa) = stack[sp];
            // Occluded rays are finished: skip them before the first-hit test.
            let Some(fa) = (fa as usize..n).find(|&i| !done[i]) else {
                continue;
            };
            let nd = bvh.node(node);
            if COUNT {
                c.packet_nodes += 1;
                c.active_lanes += (fa..n).filter(|&i| !done[i]).count() as u64;
            }
            let Some(fa) = first_active::<COUNT>(pre, fa, nd, bounds.as_ref(), |i| done[i], c) else {
                continue;
            };
            if nd.is_leaf() {
                let first = nd.index as usize;
                let leaf = bvh.tris.get(first..first + nd.count() as usize).unwrap_or(&[]);
                for (g, lanes) in lanes.iter().enumerate().take(n.div_ceil(4)).skip(fa / 4) {
                    let (s, e) = (4 * g, (4 * g + 4).min(n));
                    let mut open = (s..e).filter(|&i| !done[i]).fold(0u32, |m, i| m | 1 << (i - s));
                    if cull_groups && g != fa / 4 && open != 0 && !any_hits::<COUNT>(&pre[s..e], nd, c) {
                        continue;
                    }
                    for tri in leaf {
                        if open == 0 {
                            break;
                        }
                        if COUNT {
                            c.prim_tests += open.count_ones() as u64;
                        }
                        let (hit, _) = T::intersect4(lanes, &pre[s..e], tri);
                        let mut newly = hit & open;
                        open &= !newly;
                        while newly != 0 {
                            let l = newly.trailing_zeros() as usize;
                            newly &= newly - 1;
                            done[s + l] = true;
                            remaining -= 1;
                        }
                        if remaining == 0 {
                            break 'traverse;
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
    out.copy_from_slice(&done[..n]);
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

fn slice<'a>(r: &PacketRays<'a>, s: usize, e: usize) -> PacketRays<'a> {
    PacketRays {
        ox: &r.ox[s..e],
        oy: &r.oy[s..e],
        oz: &r.oz[s..e],
        dx: &r.dx[s..e],
        dy: &r.dy[s..e],
        dz: &r.dz[s..e],
        tnear: &r.tnear[s..e],
        tfar: &r.tfar[s..e],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
                    RayPre::new(&ray, 2.0 * scale)
                })
                .collect();
            let Some(bounds) = PacketBounds::new(&pre) else { continue };
            checked += 1;
            if bounds.misses(&node) {
                culled += 1;
                for r in &pre {
                    assert!(!slab(r, &node).0, "interval test culled a box ray {r:?} hits ({node:?})");
                }
            }
        }
        assert!(culled > 100 && checked > 1000, "culled {culled} of {checked}");
    }
}
