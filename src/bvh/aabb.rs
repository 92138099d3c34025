//! Axis-aligned boxes for the build, and the robust slab test traversal runs on every node.

use super::node::Node;
use super::triangle::RayPre;
use glam::{Vec3, Vec3A};

/// A box during the build. Empty boxes have `min = +inf`, `max = -inf`, so growing them needs no special case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Aabb {
    pub(crate) min: Vec3,
    pub(crate) max: Vec3,
}

impl Aabb {
    pub(crate) const EMPTY: Aabb = Aabb { min: Vec3::INFINITY, max: Vec3::NEG_INFINITY };

    #[inline]
    pub(crate) fn of_triangle(t: &[Vec3; 3]) -> Aabb {
        Aabb { min: t[0].min(t[1]).min(t[2]), max: t[0].max(t[1]).max(t[2]) }
    }

    #[inline]
    pub(crate) fn union(self, o: Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }

    #[inline]
    pub(crate) fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Half the surface area, what the SAH compares; 0 for an empty box.
    #[inline]
    pub(crate) fn half_area(&self) -> f32 {
        let d = self.max - self.min;
        if d.x < 0.0 || d.y < 0.0 || d.z < 0.0 {
            return 0.0;
        }
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

/// `gamma(n) = n * eps / (1 - n * eps)` with `eps = 2^-24`, the bound on the relative error of `n` roundings
/// (pbrt's notation).
pub(crate) const fn gamma(n: f32) -> f32 {
    let eps = 1.0 / 16_777_216.0;
    n * eps / (1.0 - n * eps)
}

/// Ize, "Robust BVH Ray Traversal" (JCGT 2(2), 2013): the far distance of a slab is computed with at most three
/// roundings (subtraction, reciprocal, product), so enlarging it by `2 * gamma(3)` keeps every ray that truly
/// touches the box.
const EXIT_PAD: f32 = 1.0 + 2.0 * gamma(3.0);

/// A ray/box test as a type, so that each [`crate::bvh::BoxTest`] gets its own monomorphised traversal kernel:
/// the choice is made once per traversal call, never per box.
pub(crate) trait BoxRule {
    /// No widening at all: the textbook slab test.
    const PLAIN: bool;
    /// Factor on a slab's exit distance.
    const EXIT_PAD: f32;
}

/// [`crate::bvh::BoxTest::Conservative`].
pub(crate) struct Conservative;

impl BoxRule for Conservative {
    const PLAIN: bool = false;
    const EXIT_PAD: f32 = EXIT_PAD;
}

/// [`crate::bvh::BoxTest::Plain`].
pub(crate) struct Plain;

impl BoxRule for Plain {
    const PLAIN: bool = true;
    const EXIT_PAD: f32 = 1.0;
}

/// `max(acc, x)` that ignores a NaN `x`. Compiles to one `maxss`.
#[cfg(test)]
#[inline(always)]
fn max_ignoring_nan(acc: f32, x: f32) -> f32 {
    if x > acc {
        x
    } else {
        acc
    }
}

/// `min(acc, x)` that ignores a NaN `x`. Compiles to one `minss`.
#[cfg(test)]
#[inline(always)]
fn min_ignoring_nan(acc: f32, x: f32) -> f32 {
    if x < acc {
        x
    } else {
        acc
    }
}

/// The slab test of `ray` against `node`'s box over the ray's culling interval: whether it hits, and the entry
/// distance (used to order children and to cull stacked nodes once a closer hit is known). The box is seen
/// enlarged by the ray's spatial slack (the two slab origins of [`RayPre`]) and its exit distance padded by
/// `B::EXIT_PAD`.
///
/// The entry plane of each slab is chosen by the direction's sign bit, so a `-0.0` component (reciprocal `-inf`)
/// enters through `max` exactly like a small negative one. A zero component makes the slab's distances `±inf`
/// when the origin lies strictly inside or outside the slab, which is right: the ray is either always or never
/// between the planes. When the origin lies exactly on a plane (or, with the slack, when a
/// slab origin does) the product is `0 * inf = NaN`; the ray runs inside
/// the plane, so that slab constrains nothing, and NaN distances are skipped by the min/max accumulation rather
/// than allowed to poison it (a NaN compared with anything is false, which would cull or admit at random). A NaN
/// in the ray's own interval, on the other hand, makes the entry NaN and the box is missed: NaN rays hit nothing.
#[inline(always)]
pub(crate) fn slab<B: BoxRule>(r: &RayPre, n: &Node) -> (bool, f32) {
    let (min, max) = (Vec3A::from_array(n.min), Vec3A::from_array(n.max));
    let near = Vec3A::select(r.neg_v, max, min);
    let far = Vec3A::select(r.neg_v, min, max);
    // `max(x, lo)` and `min(x, inf)` per lane return the second operand for a NaN `x` (SSE `maxps`/`minps`; the
    // scalar fallback's `f32::max`/`min` ignore NaN too), which is exactly "this slab constrains nothing". A NaN
    // `lo` stays NaN and the box is missed.
    let tn = ((near - r.org_near_v) * r.rcp_v).max(Vec3A::splat(r.cull_lo));
    let tf = ((far - r.org_far_v) * r.rcp_v).min(Vec3A::splat(f32::INFINITY));
    let entry = tn.max_element();
    let exit = tf.min_element() * B::EXIT_PAD;
    (entry <= exit && entry <= r.cull_hi, entry)
}

/// The scalar slab test, lane for lane what [`slab`] computes: the reference its SIMD form is checked against.
#[cfg(test)]
fn slab_scalar<B: BoxRule>(r: &RayPre, n: &Node) -> (bool, f32) {
    let (nx, fx) = if r.neg[0] { (n.max[0], n.min[0]) } else { (n.min[0], n.max[0]) };
    let (ny, fy) = if r.neg[1] { (n.max[1], n.min[1]) } else { (n.min[1], n.max[1]) };
    let (nz, fz) = if r.neg[2] { (n.max[2], n.min[2]) } else { (n.min[2], n.max[2]) };
    let tnx = (nx - r.org_near[0]) * r.rcp[0];
    let tny = (ny - r.org_near[1]) * r.rcp[1];
    let tnz = (nz - r.org_near[2]) * r.rcp[2];
    let tfx = (fx - r.org_far[0]) * r.rcp[0];
    let tfy = (fy - r.org_far[1]) * r.rcp[1];
    let tfz = (fz - r.org_far[2]) * r.rcp[2];
    let entry = max_ignoring_nan(max_ignoring_nan(max_ignoring_nan(r.cull_lo, tnx), tny), tnz);
    let exit = min_ignoring_nan(min_ignoring_nan(min_ignoring_nan(f32::INFINITY, tfx), tfy), tfz) * B::EXIT_PAD;
    (entry <= exit && entry <= r.cull_hi, entry)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ray::Ray;

    #[test]
    fn simd_slab_matches_scalar() {
        let node = Node { min: [-1.0, 0.0, 2.0], max: [1.0, 0.5, 3.0], index: 0, meta: 4 };
        let vals = [-2.0f32, -1.0, -0.0, 0.0, 0.5, 1.0, 2.5, f32::NAN, f32::INFINITY];
        let mut n = 0;
        for &a in &vals {
            for &b in &vals {
                for &d in &[-1.0f32, -0.0, 0.0, 0.3, f32::NAN] {
                    let ray = Ray {
                        origin: Vec3::new(a, b, 0.0),
                        direction: Vec3::new(d, -d, 1.0),
                        tnear: 0.0,
                        tfar: if a > 2.0 { 1.0 } else { f32::INFINITY },
                    };
                    for scale in [0.0, 4.0] {
                        let r = RayPre::new::<Conservative>(&ray, scale);
                        let (h0, e0) = slab::<Conservative>(&r, &node);
                        let (h1, e1) = slab_scalar::<Conservative>(&r, &node);
                        assert_eq!(h0, h1, "{ray:?}");
                        assert!(!h0 || e0.to_bits() == e1.to_bits(), "{ray:?}: {e0} {e1}");
                        n += h0 as usize;
                        let r = RayPre::new::<Plain>(&ray, scale);
                        let (h0, e0) = slab::<Plain>(&r, &node);
                        let (h1, e1) = slab_scalar::<Plain>(&r, &node);
                        assert_eq!(h0, h1, "{ray:?}");
                        assert!(!h0 || e0.to_bits() == e1.to_bits(), "{ray:?}: {e0} {e1}");
                    }
                }
            }
        }
        assert!(n > 0);
    }
}
