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

use super::TriBlock;
use crate::bvh::triangle::{error_bounds_lanes, refine_t_from, within_corners, RayCore, RayPre, TriTest, Watertight};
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
        (self.0, k)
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
        if k < 4 {
            (self.0, k)
        } else {
            (self.1, k - 4)
        }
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

/// The lanes the ray hits (bit `k` for lane `k`) among the lanes `valid` and, for those lanes, the hit distances:
/// exactly what the scalar watertight test answers for each lane's triangle. Padding lanes (copies of a block's
/// last triangle) are left out of `valid`: their answer is known, and the cheap part of the test costs the same
/// with or without them, but a hit in them would pay the refinement twice.
#[inline(always)]
pub(super) fn watertight<S: Simd, L: TriLanes<S>>(s: S, l: &L, r: &TriRay, valid: u32) -> (u32, <L::V as F32s>::Array) {
    let (kx, ky, kz) = (r.kx, r.ky, r.kz);
    let sp = |x: f32| L::splat(s, x);
    let (okx, oky, okz) = (sp(r.okx), sp(r.oky), sp(r.okz));
    let (sx, sy, sz) = (sp(r.sx), sp(r.sy), sp(r.sz));
    let ak = l.load(s, 0, kz) - okz;
    let bk = l.load(s, 1, kz) - okz;
    let ck = l.load(s, 2, kz) - okz;
    let ax = (l.load(s, 0, kx) - okx) - sx * ak;
    let ay = (l.load(s, 0, ky) - oky) - sy * ak;
    let bx = (l.load(s, 1, kx) - okx) - sx * bk;
    let by = (l.load(s, 1, ky) - oky) - sy * bk;
    let cx = (l.load(s, 2, kx) - okx) - sx * ck;
    let cy = (l.load(s, 2, ky) - oky) - sy * ck;
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let zero = sp(0.0);
    let redo = (u.eq(zero) | v.eq(zero) | w.eq(zero)).bits();
    // Mixed signs reject, exactly as in the scalar test (a NaN edge function is neither negative nor positive:
    // NaN lanes are not rejected here, as there).
    let neg = u.lt(zero) | v.lt(zero) | w.lt(zero);
    let pos = u.gt(zero) | v.gt(zero) | w.gt(zero);
    let det = u + v + w;
    let (az, bz, cz) = (sz * ak, sz * bk, sz * ck);
    let t_scaled = u * az + v * bz + w * cz;
    let ts = t_scaled.flip_sign(det);
    let adet = det.abs();
    let outside = ts.lt(sp(r.tnear) * adet) | ts.gt(sp(r.tfar) * adet);
    let cand = det.ne(zero).and_not(neg & pos).and_not(outside);
    let redo = redo & valid;
    let mut mask = valid & cand.bits() & !redo;
    if mask == 0 && redo == 0 {
        return (0, zero.to_array());
    }
    let t = t_scaled / det + zero;
    // Lanes accepted only because the whole triangle lies in front of the origin (not by the bound on `t`), and
    // the corners' distances along the ray those lanes check their refined distance against.
    let mut front_only = 0;
    let (mut z, mut dz) = ([zero.to_array(); 3], zero.to_array());
    if mask != 0 {
        // `t_error_bound` and `z_error_bound` of the scalar test, operation for operation.
        let (bound, dzv) = error_bounds_lanes([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], adet);
        let by_bound = t.gt(bound).bits();
        let in_front = (az.gt(dzv) & bz.gt(dzv) & cz.gt(dzv)).bits();
        mask &= by_bound | in_front;
        front_only = mask & !by_bound;
        if front_only != 0 {
            z = [az.to_array(), bz.to_array(), cz.to_array()];
            dz = dzv.to_array();
        }
    }
    let mut t = t.to_array();
    let tv: &mut [f32] = t.as_mut();
    let mut m = mask;
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        let (b, j) = l.block(k);
        let refined = refine_t_from(&r.org, &r.dir, &b.tri(j), tv[k]);
        let tk = if front_only & (1 << k) == 0 {
            refined
        } else {
            within_corners(refined, tv[k], [z[0].as_ref()[k], z[1].as_ref()[k], z[2].as_ref()[k]], dz.as_ref()[k])
        };
        if tk >= r.tnear && tk <= r.tfar {
            tv[k] = tk;
        } else {
            mask &= !(1 << k);
        }
    }
    let mut m = redo;
    let pre = if redo != 0 {
        Some(RayPre::for_triangles(r.org, r.dir, [kx, ky, kz], [r.sx, r.sy, r.sz], r.tnear, r.tfar))
    } else {
        None
    };
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        let (b, j) = l.block(k);
        if let Some(tk) = pre.as_ref().and_then(|p| Watertight::intersect(p, &b.tri(j))) {
            tv[k] = tk;
            mask |= 1 << k;
        }
    }
    (mask, t)
}
