//! The watertight ray/triangle test on 4 or 8 triangles at once (one ray, one triangle per lane).
//!
//! Each lane runs [`Watertight::intersect`](crate::bvh::triangle::Watertight)'s single-precision operations in the
//! same order, so each lane's answer has the scalar test's bits:
//!
//! - corners relative to the origin, sheared into ray space, the three edge functions, `det`, the scaled distance;
//! - lanes with an edge function of exactly zero take the scalar test, whose double-precision fallback decides them;
//! - the cheap rejections (mixed edge signs, `det == 0`, the scaled distance outside the ray's interval) are
//!   computed for all lanes first; only if some lane survives does the test pay for the division and the error
//!   bound (the conjunction of the scalar test's conditions does not depend on their order);
//! - lanes pass the same two ways as in the scalar test: `t` above the pbrt-style error bound, or every corner
//!   in front of the origin by more than its own error (then the refined distance is checked against the
//!   corners' distances, as `within_corners` does);
//! - accepted lanes get the same double-precision refinement, then the same final interval test.
//!
//! `min`/`max` here are the SSE form (`a > b ? a : b`), as in the binary kernels' 4-lane test; they differ from
//! `f32::max` only when an operand is NaN, and whenever `t` is finite (the only case in which the bound decides)
//! every operand is finite: a NaN corner or edge function makes `det` or the scaled distance, and so `t`, NaN.

use super::{TriBlock, BLOCK};
use crate::bvh::triangle::{
    error_bounds_lanes, refine_t_from, within_corners, RayCore, RayPre, Tri, TriTest, Watertight,
};
use crate::simd::{F32s, Mask, Simd};

/// The triangles one test covers: one block (4 lanes) or two (8 lanes).
pub(super) trait TriLanes<S: Simd> {
    /// The lane vector.
    type V: F32s;
    /// Corner `corner`'s coordinate `axis` over the lanes.
    fn load(&self, s: S, corner: usize, axis: usize) -> Self::V;
    /// A scalar in every lane.
    fn splat(s: S, x: f32) -> Self::V;
    /// The block of lane `k` and the lane within it.
    fn block(&self, k: usize) -> (&TriBlock, usize);
}

/// One block: four lanes.
pub(super) struct One<'a>(pub(super) &'a TriBlock);

/// Two blocks: eight lanes, the first block in lanes 0..4.
pub(super) struct Two<'a>(pub(super) &'a TriBlock, pub(super) &'a TriBlock);

impl<S: Simd> TriLanes<S> for One<'_> {
    type V = S::F4;
    #[inline(always)]
    fn load(&self, s: S, corner: usize, axis: usize) -> S::F4 {
        s.load4(&self.0.v[corner][axis])
    }
    #[inline(always)]
    fn splat(s: S, x: f32) -> S::F4 {
        s.splat4(x)
    }
    #[inline(always)]
    fn block(&self, k: usize) -> (&TriBlock, usize) {
        // `k < 4`; the modulo shows the compiler the block's bound, so the lane is read unchecked.
        (self.0, k % BLOCK)
    }
}

impl<S: Simd> TriLanes<S> for Two<'_> {
    type V = S::F8;
    #[inline(always)]
    fn load(&self, s: S, corner: usize, axis: usize) -> S::F8 {
        s.load4x2(&self.0.v[corner][axis], &self.1.v[corner][axis])
    }
    #[inline(always)]
    fn splat(s: S, x: f32) -> S::F8 {
        s.splat8(x)
    }
    #[inline(always)]
    fn block(&self, k: usize) -> (&TriBlock, usize) {
        // `k < 8`; lane `k` is lane `k % 4` of the first or the second block (the modulo, as for one block, spares
        // the bounds check).
        (if k < BLOCK { self.0 } else { self.1 }, k % BLOCK)
    }
}

/// What the triangle test reads of a ray, as plain values (no `RayPre` with its SIMD copies is built, and the
/// compiler keeps these in registers or spills them once per ray). The lanes that need the scalar test (rare) make
/// a `RayPre` of them ([`RayPre::for_triangles`]), which gives that test the same values.
#[derive(Clone, Copy)]
pub(super) struct TriRay {
    kx: usize,
    ky: usize,
    kz: usize,
    okx: f32,
    oky: f32,
    okz: f32,
    sx: f32,
    sy: f32,
    sz: f32,
    tnear: f32,
    tfar: f32,
    org: [f32; 3],
    dir: [f32; 3],
}

impl TriRay {
    /// The triangle data of the ray whose per-ray values are `c`.
    #[inline(always)]
    pub(super) fn new(c: &RayCore) -> TriRay {
        let [kx, ky, kz] = c.k;
        let [sx, sy, sz] = c.shear;
        let o = c.org;
        TriRay {
            kx,
            ky,
            kz,
            okx: o[kx],
            oky: o[ky],
            okz: o[kz],
            sx,
            sy,
            sz,
            tnear: c.tnear,
            tfar: c.tfar,
            org: o,
            dir: c.dir,
        }
    }
}

/// The ray side of a lane test, in lanes: the watertight axis permutation (kx, ky, kz) all lanes share, the
/// origin in that order, the shear and the interval. One ray splatted (the single-ray kernels) or one ray per lane
/// (the packet kernels' groups).
pub(super) struct LaneRays<V> {
    pub(super) k: [usize; 3],
    pub(super) ok: [V; 3],
    pub(super) sh: [V; 3],
    pub(super) tnear: V,
    pub(super) tfar: V,
}

/// The (ray, triangle) pair of each lane of a lane test, for what [`watertight_lanes`] does lane by lane: the
/// corners in lanes, and each lane's ray and triangle for the refinement and the scalar fallback.
pub(super) trait LanePairs {
    /// The lane vector.
    type V: F32s;
    /// Corner `corner`'s coordinate `axis` over the lanes.
    fn corner(&self, corner: usize, axis: usize) -> Self::V;
    /// Lane `k`'s ray: origin, direction, `tnear`, `tfar`.
    fn ray(&self, k: usize) -> (&[f32; 3], &[f32; 3], f32, f32);
    /// Lane `k`'s triangle.
    fn tri(&self, k: usize) -> Tri;
    /// The scalar watertight test of lane `k`'s pair (the double-precision fallback on a zero edge function).
    fn scalar(&self, k: usize) -> Option<f32>;
}

/// The lanes that hit (bit `k` for lane `k`) among the lanes `valid` and, for those lanes, the hit distances:
/// exactly what the scalar watertight test answers for each lane's (ray, triangle) pair. The one lane test of the
/// wide kernels: one ray against four or eight triangles ([`watertight`]) and one triangle against a group of
/// rays (the packet kernels).
#[inline(always)]
pub(super) fn watertight_lanes<P: LanePairs>(p: &P, r: &LaneRays<P::V>, valid: u32) -> (u32, <P::V as F32s>::Array) {
    let [kx, ky, kz] = r.k;
    let [okx, oky, okz] = r.ok;
    let [sx, sy, sz] = r.sh;
    let ak = p.corner(0, kz) - okz;
    let bk = p.corner(1, kz) - okz;
    let ck = p.corner(2, kz) - okz;
    let ax = (p.corner(0, kx) - okx) - sx * ak;
    let ay = (p.corner(0, ky) - oky) - sy * ak;
    let bx = (p.corner(1, kx) - okx) - sx * bk;
    let by = (p.corner(1, ky) - oky) - sy * bk;
    let cx = (p.corner(2, kx) - okx) - sx * ck;
    let cy = (p.corner(2, ky) - oky) - sy * ck;
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let zero = ak.splat_like(0.0);
    let redo = (u.eq(zero) | v.eq(zero) | w.eq(zero)).bits() & valid;
    // Mixed signs reject, exactly as in the scalar test (a NaN edge function is neither negative nor positive:
    // NaN lanes are not rejected here, as there).
    let neg = u.lt(zero) | v.lt(zero) | w.lt(zero);
    let pos = u.gt(zero) | v.gt(zero) | w.gt(zero);
    let det = u + v + w;
    let (az, bz, cz) = (sz * ak, sz * bk, sz * ck);
    let t_scaled = u * az + v * bz + w * cz;
    let ts = t_scaled.flip_sign(det);
    let adet = det.abs();
    let outside = ts.lt(r.tnear * adet) | ts.gt(r.tfar * adet);
    let cand = det.ne(zero).and_not(neg & pos).and_not(outside);
    let mut mask = valid & cand.bits() & !redo;
    if mask == 0 && redo == 0 {
        return (0, zero.to_array());
    }
    let t = t_scaled / det + zero;
    // Lanes accepted only because the whole triangle lies in front of the origin (not by the bound on `t`), and
    // the corners' distances along the ray those lanes check their refined distance against.
    let mut front_only = 0;
    let mut dzv = zero;
    if mask != 0 {
        // `t_error_bound` and `z_error_bound` of the scalar test, operation for operation.
        let bound;
        (bound, dzv) = error_bounds_lanes([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], adet);
        let by_bound = t.gt(bound).bits();
        let in_front = (az.gt(dzv) & bz.gt(dzv) & cz.gt(dzv)).bits();
        mask &= by_bound | in_front;
        front_only = mask & !by_bound;
    }
    let mut t = t.to_array();
    let tv: &mut [f32] = t.as_mut();
    let mut m = mask;
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        let (org, dir, tnear, tfar) = p.ray(k);
        let refined = refine_t_from(org, dir, &p.tri(k), tv[k]);
        let tk = if front_only & (1 << k) == 0 {
            refined
        } else {
            // Rare (a hit accepted by the corners alone): the corners' distances are stored only here.
            let (z, dz) = ([az.to_array(), bz.to_array(), cz.to_array()], dzv.to_array());
            within_corners(refined, tv[k], [z[0].as_ref()[k], z[1].as_ref()[k], z[2].as_ref()[k]], dz.as_ref()[k])
        };
        if tk >= tnear && tk <= tfar {
            tv[k] = tk;
        } else {
            mask &= !(1 << k);
        }
    }
    let mut m = redo;
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        if let Some(tk) = p.scalar(k) {
            tv[k] = tk;
            mask |= 1 << k;
        }
    }
    (mask, t)
}

/// One ray against the triangles of `l`: the pairs of [`watertight`].
struct OneRayPairs<'a, S, L> {
    s: S,
    l: &'a L,
    r: &'a TriRay,
}

impl<S: Simd, L: TriLanes<S>> LanePairs for OneRayPairs<'_, S, L> {
    type V = L::V;
    #[inline(always)]
    fn corner(&self, corner: usize, axis: usize) -> L::V {
        self.l.load(self.s, corner, axis)
    }
    #[inline(always)]
    fn ray(&self, _k: usize) -> (&[f32; 3], &[f32; 3], f32, f32) {
        (&self.r.org, &self.r.dir, self.r.tnear, self.r.tfar)
    }
    #[inline(always)]
    fn tri(&self, k: usize) -> Tri {
        let (b, j) = self.l.block(k);
        b.tri(j)
    }
    #[inline(always)]
    fn scalar(&self, k: usize) -> Option<f32> {
        let r = self.r;
        let pre = RayPre::for_triangles(r.org, r.dir, [r.kx, r.ky, r.kz], [r.sx, r.sy, r.sz], r.tnear, r.tfar);
        Watertight::intersect(&pre, &self.tri(k))
    }
}

/// The lanes the ray hits (bit `k` for lane `k`) among the lanes `valid` and, for those lanes, the hit distances:
/// exactly what the scalar watertight test answers for each lane's triangle. Padding lanes (copies of a block's
/// last triangle) are left out of `valid`: their answer is known, and the cheap part of the test costs the same
/// with or without them, but a hit in them would pay the refinement twice.
#[inline(always)]
pub(super) fn watertight<S: Simd, L: TriLanes<S>>(s: S, l: &L, r: &TriRay, valid: u32) -> (u32, <L::V as F32s>::Array) {
    macro_rules! sp {
        ($x:expr) => {
            L::splat(s, $x)
        };
    }
    let rays = LaneRays {
        k: [r.kx, r.ky, r.kz],
        ok: [sp!(r.okx), sp!(r.oky), sp!(r.okz)],
        sh: [sp!(r.sx), sp!(r.sy), sp!(r.sz)],
        tnear: sp!(r.tnear),
        tfar: sp!(r.tfar),
    };
    watertight_lanes(&OneRayPairs { s, l, r }, &rays, valid)
}
