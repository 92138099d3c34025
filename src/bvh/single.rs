//! Single-ray kernels: ordered depth-first traversal with a fixed stack, no allocation.

use super::aabb::slab;
use super::triangle::{better, RayPre, Tri, TriTest};
use super::{is_degenerate, Bvh, TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, Ray};
use glam::Vec3;

/// Stack entries: a node still to visit and the distance at which the ray enters its box.
type Stack = [(u32, f32); MAX_DEPTH + 2];

pub(crate) fn intersect<T: TriTest, const COUNT: bool>(bvh: &Bvh, ray: &Ray, c: &mut TraversalCounters) -> Hit {
    let mut best = Hit::NONE;
    if bvh.tris.is_empty() {
        return best;
    }
    let mut r = bvh.pre(ray);
    if COUNT {
        c.box_tests += 1;
    }
    if !slab(&r, bvh.node(0)).0 {
        return best;
    }
    let mut stack: Stack = [(0, 0.0); MAX_DEPTH + 2];
    let mut sp = 0;
    let mut cur = 0u32;
    loop {
        let n = bvh.node(cur);
        if n.is_leaf() {
            let first = n.index as usize;
            let leaf = bvh.tris.get(first..first + n.count() as usize).unwrap_or(&[]);
            if COUNT {
                c.prim_tests += leaf.len() as u64;
            }
            for tri in leaf {
                if let Some(t) = T::intersect(&r, tri) {
                    if better(t, tri.id, best.t, best.prim) {
                        best = Hit { t, prim: tri.id };
                        r.cull_hi = r.widen(t);
                    }
                }
            }
        } else {
            let [c0, c1] = bvh.children(n.index);
            if COUNT {
                c.box_tests += 2;
            }
            let (h0, e0) = slab(&r, c0);
            let (h1, e1) = slab(&r, c1);
            match (h0, h1) {
                (true, true) => {
                    // Nearer child first; the farther waits with its entry distance so it can be culled on pop.
                    let (near, far, e_far) =
                        if e0 <= e1 { (n.index, n.index + 1, e1) } else { (n.index + 1, n.index, e0) };
                    stack[sp] = (far, e_far);
                    sp += 1;
                    cur = near;
                    continue;
                }
                (true, false) => {
                    cur = n.index;
                    continue;
                }
                (false, true) => {
                    cur = n.index + 1;
                    continue;
                }
                (false, false) => {}
            }
        }
        // Pop, culling nodes entered beyond the best hit so far. `<=` keeps ties (and the widening keeps
        // near-ties), so the winner of the tie rule is never culled.
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (node, entry) = stack[sp];
            if entry <= r.cull_hi {
                cur = node;
                break;
            }
        }
    }
}

pub(crate) fn occluded<T: TriTest, const COUNT: bool>(bvh: &Bvh, ray: &Ray, c: &mut TraversalCounters) -> bool {
    if bvh.tris.is_empty() {
        return false;
    }
    let r = bvh.pre(ray);
    if COUNT {
        c.box_tests += 1;
    }
    if !slab(&r, bvh.node(0)).0 {
        return false;
    }
    let mut stack = [0u32; MAX_DEPTH + 2];
    let mut sp = 0;
    let mut cur = 0u32;
    loop {
        let n = bvh.node(cur);
        if n.is_leaf() {
            let first = n.index as usize;
            let leaf = bvh.tris.get(first..first + n.count() as usize).unwrap_or(&[]);
            for tri in leaf {
                if COUNT {
                    c.prim_tests += 1;
                }
                if T::intersect(&r, tri).is_some() {
                    return true;
                }
            }
        } else {
            let [c0, c1] = bvh.children(n.index);
            if COUNT {
                c.box_tests += 2;
            }
            let (h0, e0) = slab(&r, c0);
            let (h1, e1) = slab(&r, c1);
            match (h0, h1) {
                (true, true) => {
                    // Any hit will do, but the nearer child is still the likelier to hold one.
                    let (near, far) = if e0 <= e1 { (n.index, n.index + 1) } else { (n.index + 1, n.index) };
                    stack[sp] = far;
                    sp += 1;
                    cur = near;
                    continue;
                }
                (true, false) => {
                    cur = n.index;
                    continue;
                }
                (false, true) => {
                    cur = n.index + 1;
                    continue;
                }
                (false, false) => {}
            }
        }
        if sp == 0 {
            return false;
        }
        sp -= 1;
        cur = stack[sp];
    }
}

pub(crate) fn brute_force<T: TriTest>(triangles: &[[Vec3; 3]], ray: &Ray) -> Hit {
    let r = RayPre::new(ray, 0.0);
    let mut best = Hit::NONE;
    for (i, tri) in triangles.iter().enumerate() {
        if is_degenerate(tri) {
            continue;
        }
        if let Some(t) = T::intersect(&r, &Tri::new(tri, i as u32)) {
            if better(t, i as u32, best.t, best.prim) {
                best = Hit { t, prim: i as u32 };
            }
        }
    }
    best
}

pub(crate) fn brute_force_occluded<T: TriTest>(triangles: &[[Vec3; 3]], ray: &Ray) -> bool {
    let r = RayPre::new(ray, 0.0);
    triangles.iter().any(|tri| !is_degenerate(tri) && T::intersect(&r, &Tri::new(tri, 0)).is_some())
}
