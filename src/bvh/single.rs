//! Single-ray kernels: ordered depth-first traversal with a fixed stack, no allocation.

use super::aabb::{slab, BoxRule};
use super::triangle::{better, RayPre, Tri, TriTest};
use super::{is_degenerate, Bvh, TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, Ray};
use glam::Vec3;

/// Stack entries: a node still to visit and the distance at which the ray enters its box.
type Stack = [(u32, f32); MAX_DEPTH + 2];

/// The closest hit of `ray`, or with `ANY` the first hit found (any-hit: the traversal stops there).
///
/// Both children's boxes are tested at once and the nearer is visited first; the farther waits on the stack
/// with its entry distance and is culled on pop if a closer hit is known by then. With `ANY` no hit is ever
/// "closer", so nothing is culled that way, but the nearer child is still the likelier to hold a hit.
#[inline(always)]
pub(crate) fn traverse<T: TriTest, B: BoxRule, const COUNT: bool, const ANY: bool>(
    bvh: &Bvh,
    ray: &Ray,
    c: &mut TraversalCounters,
) -> Hit {
    let mut best = Hit::NONE;
    if bvh.tris.is_empty() {
        return best;
    }
    let mut r = bvh.pre::<B>(ray);
    if COUNT {
        c.box_tests += 1;
    }
    if !slab::<B>(&r, bvh.node(0)).0 {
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
            for tri in leaf {
                if COUNT {
                    c.prim_tests += 1;
                }
                if let Some(t) = T::intersect(&r, tri) {
                    if ANY {
                        return Hit { t, prim: tri.id };
                    }
                    if better(t, tri.id, best.t, best.prim) {
                        best = Hit { t, prim: tri.id };
                        r.cull_hi = r.widen::<B>(t);
                    }
                }
            }
        } else {
            let [c0, c1] = bvh.children(n.index);
            if COUNT {
                c.box_tests += 2;
            }
            let (h0, e0) = slab::<B>(&r, c0);
            let (h1, e1) = slab::<B>(&r, c1);
            match (h0, h1) {
                (true, true) => {
                    let (near, far, e_far) =
                        if e0 <= e1 { (n.index, n.index + 1, e1) } else { (n.index + 1, n.index, e0) };
                    // Any-hit never reads the entry back.
                    stack[sp] = (far, if ANY { 0.0 } else { e_far });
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
        // near-ties), so the winner of the tie rule is never culled. (With `ANY` the bound never moves, and every
        // stacked entry passed it when pushed: there is nothing to cull.)
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (node, entry) = stack[sp];
            if ANY || entry <= r.cull_hi {
                cur = node;
                break;
            }
        }
    }
}

/// Brute force over every non-degenerate triangle, with the kernels' test and tie rule: the closest hit, or with
/// `ANY` the first hit in list order.
pub(crate) fn brute_force<T: TriTest, const ANY: bool>(triangles: &[[Vec3; 3]], ray: &Ray) -> Hit {
    // The culling data are unused: there are no boxes.
    let r = RayPre::new::<super::aabb::Conservative>(ray, 0.0);
    let mut best = Hit::NONE;
    for (i, tri) in triangles.iter().enumerate() {
        if is_degenerate(tri) {
            continue;
        }
        if let Some(t) = T::intersect(&r, &Tri::new(tri, i as u32)) {
            if ANY {
                return Hit { t, prim: i as u32 };
            }
            if better(t, i as u32, best.t, best.prim) {
                best = Hit { t, prim: i as u32 };
            }
        }
    }
    best
}
