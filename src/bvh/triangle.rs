//! Ray/triangle tests and the per-ray data they (and the slab test) precompute.
//!
//! Every kernel (single ray, packet, brute force in the tests) calls the same pure function of the ray's
//! precomputed data and one triangle, so a given (ray, triangle) pair gives the same answer bit for bit whichever
//! kernel asks. The only traversal state a test sees is nothing at all: candidates are accepted against the ray's
//! own fixed `[tnear, tfar]`, and the closest one is then chosen by [`better`], a total order.

use super::aabb::{gamma, BoxRule};
use crate::ray::Ray;
use crate::simd::F32s;
use glam::{BVec3A, BVec4A, Vec3A, Vec4};

/// A triangle as the BVH stores it, in leaf order, with its index in the caller's triangle list.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Tri {
    /// Corners.
    pub(crate) v: [[f32; 3]; 3],
    /// Index in the caller's list: what hits report.
    pub(crate) id: u32,
}

impl Tri {
    #[inline(always)]
    pub(crate) fn new(t: &[glam::Vec3; 3], id: u32) -> Tri {
        Tri { v: [t[0].to_array(), t[1].to_array(), t[2].to_array()], id }
    }
}

/// Relative widening of the culling interval (see [`RayPre::new`]): 16 ulps of the distance, four times the few
/// roundings a slab entry and a hit distance carry. (It was 256 ulps; at 5,000 units that kept every box within
/// 0.08 units behind a hit, the whole depth of a small object.)
const CULL_REL: f32 = 1.0 / 1_048_576.0;
/// Spatial widening of boxes and of the culling interval, as a fraction of the larger magnitude the triangle
/// test's ray-space coordinates are rounded at (see [`RayPre::new`]): 64 ulps, at least three times the test's
/// worst-case error (about 10 ulps of the sum of the two magnitudes).
const SLACK_REL: f32 = 1.0 / 262144.0;

/// Per-ray data precomputed once per traversal: the scalar values of [`RayCore`] (reciprocal direction and slab
/// origins for the box test, the watertight test's axis permutation and shear, the culling interval) and the SIMD
/// copies the binary kernels' slab test reads. It dereferences to its core, so every kernel reads a scalar field
/// by the same name whichever of the two it holds.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayPre {
    /// The scalar values, one computation for every kernel.
    pub(crate) core: RayCore,
    /// The slab test's data as SIMD vectors: `neg` as a lane mask, `rcp`, `org_near` and `org_far`.
    pub(crate) neg_v: BVec3A,
    pub(crate) rcp_v: Vec3A,
    pub(crate) org_near_v: Vec3A,
    pub(crate) org_far_v: Vec3A,
}

impl std::ops::Deref for RayPre {
    type Target = RayCore;
    #[inline(always)]
    fn deref(&self) -> &RayCore {
        &self.core
    }
}

impl std::ops::DerefMut for RayPre {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut RayCore {
        &mut self.core
    }
}

/// The scalar per-ray values, computed once per ray ([`RayCore::new`]) for every kernel: [`RayPre`] adds the SIMD
/// copies the binary kernels' slab test reads, and the wide kernels take what their tests read straight from here.
/// One computation for all, so every kernel sees the same bits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayCore {
    pub(crate) org: [f32; 3],
    pub(crate) dir: [f32; 3],
    /// `1 / dir`, `±inf` for a `±0.0` component (the sign of the zero picks the sign of the infinity).
    pub(crate) rcp: [f32; 3],
    /// Origins the slab test measures entry and exit planes from: the origin moved by the spatial slack so that
    /// every box is seen enlarged by it (see [`RayPre::new`]).
    pub(crate) org_near: [f32; 3],
    pub(crate) org_far: [f32; 3],
    /// Per axis: the direction's sign bit is set, so the ray enters a slab through its `max` plane.
    pub(crate) neg: [bool; 3],
    /// The ray's interval: what triangle hits are accepted against. Fixed for the whole traversal.
    pub(crate) tnear: f32,
    pub(crate) tfar: f32,
    /// Lower end of the interval boxes are tested against: `tnear` widened.
    pub(crate) cull_lo: f32,
    /// Upper end of the interval boxes are tested against: the current best `t` (or `tfar`) widened.
    pub(crate) cull_hi: f32,
    /// Absolute widening in `t` units.
    pub(crate) slack: f32,
    /// Watertight test: `kx`, `ky`, `kz`, the axis of the largest `|dir|` component last and the two others
    /// before it, swapped when `dir[kz] < 0` so the winding is preserved.
    pub(crate) k: [usize; 3],
    /// Watertight test: the shear `sx`, `sy`, `sz` taking the direction to `(0, 0, 1)`.
    pub(crate) shear: [f32; 3],
}

impl RayCore {
    /// The values of [`RayPre::new`] (whose docs say why the widening).
    #[inline(always)]
    pub(crate) fn new<B: BoxRule>(ray: &Ray, scale: f32) -> RayCore {
        let org = ray.origin.to_array();
        let dir = ray.direction.to_array();
        let rcp = [1.0 / dir[0], 1.0 / dir[1], 1.0 / dir[2]];
        let neg = [dir[0].is_sign_negative(), dir[1].is_sign_negative(), dir[2].is_sign_negative()];
        let ad = [dir[0].abs(), dir[1].abs(), dir[2].abs()];
        // A NaN component never wins a comparison, so kz is always in range whatever the direction holds.
        let kz = if ad[0] >= ad[1] && ad[0] >= ad[2] {
            0
        } else if ad[1] >= ad[2] {
            1
        } else {
            2
        };
        let mut kx = if kz == 2 { 0 } else { kz + 1 };
        let mut ky = if kx == 2 { 0 } else { kx + 1 };
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let sz = 1.0 / dir[kz];
        let (sx, sy) = (dir[kx] * sz, dir[ky] * sz);
        let across = scale + org[kx].abs().max(org[ky].abs());
        let along = (scale + org[kz].abs()) * sx.abs().max(sy.abs());
        // A plain comparison (one `maxss`); a NaN origin makes the slack NaN either way, and NaN rays hit nothing.
        let larger = if across > along { across } else { along };
        let spatial = if B::PLAIN { 0.0 } else { larger * SLACK_REL };
        let cull_rel = if B::PLAIN { 0.0 } else { CULL_REL };
        let slack = spatial * sz.abs();
        // Entering a slab through a plane moved outward by `spatial` is measuring from an origin moved inward.
        let shift = |a: usize| if neg[a] { -spatial } else { spatial };
        let org_near = [org[0] + shift(0), org[1] + shift(1), org[2] + shift(2)];
        let org_far = [org[0] - shift(0), org[1] - shift(1), org[2] - shift(2)];
        RayCore {
            org,
            dir,
            rcp,
            org_near,
            org_far,
            neg,
            tnear: ray.tnear,
            tfar: ray.tfar,
            cull_lo: ray.tnear - ray.tnear.abs() * cull_rel - slack,
            cull_hi: widen::<B>(ray.tfar, slack),
            slack,
            k: [kx, ky, kz],
            shear: [sx, sy, sz],
        }
    }
}

/// The culling bound for a best distance `t` under box tests `B`, for a ray of culling slack `slack`.
#[inline(always)]
pub(crate) fn widen<B: BoxRule>(t: f32, slack: f32) -> f32 {
    // Plain box tests take `t` as it is (their slack is 0; `inf * 0` would be NaN).
    if B::PLAIN {
        t + slack
    } else {
        t + t.abs() * CULL_REL + slack
    }
}

impl RayPre {
    /// Placeholder for unused packet lanes.
    pub(crate) const UNUSED: RayPre = RayPre {
        core: RayCore {
            org: [0.0; 3],
            dir: [0.0; 3],
            rcp: [0.0; 3],
            org_near: [0.0; 3],
            org_far: [0.0; 3],
            neg: [false; 3],
            tnear: 0.0,
            tfar: 0.0,
            cull_lo: 0.0,
            cull_hi: 0.0,
            slack: 0.0,
            k: [0, 1, 2],
            shear: [0.0; 3],
        },
        neg_v: BVec3A::FALSE,
        rcp_v: Vec3A::ZERO,
        org_near_v: Vec3A::ZERO,
        org_far_v: Vec3A::ZERO,
    };

    /// Precomputes `ray` for a BVH whose coordinates are at most `scale` in magnitude, for box tests `B`
    /// ([`super::aabb::Plain`] drops every widening below: no spatial slack, no culling slack).
    ///
    /// Why the widening: the triangle test accepts a hit when the ray passes inside the triangle *as rounded*,
    /// i.e. within a few ulps of `D` of the true triangle, and its `t` is off by as much divided by `|dir[kz]|`. A
    /// slab test, however conservative, decides on the true ray. So a ray grazing a box face, or hitting a triangle
    /// on the face at a near-tie, could have its box culled in one traversal order and kept in another, and the
    /// kernels would disagree with each other and with brute force. Seeing every box enlarged by `SLACK_REL * D`
    /// and the interval `[tnear, best]` widened by the matching `t` slack (plus a relative bit for the slab test's
    /// own rounding) makes culling conservative with respect to the rounded triangle test. It costs nothing per
    /// box: the enlargement is folded into the two slab origins.
    ///
    /// `D` is the larger of the magnitudes the ray-space coordinates `x = (v - o)[kx] - sx (v - o)[kz]` (and `y`)
    /// are rounded at: `scale + max(|o[kx]|, |o[ky]|)` for the first term, `max(|sx|, |sy|) (scale + |o[kz]|)` for
    /// the sheared one. Along an axis the shear is zero and a telephoto camera's is tiny, so a camera far from a
    /// small object does not see every box swollen by ULPs of its own distance (the sheared term is what grows
    /// with it). `D` never exceeds `scale + max |o|`, what the slack was sized by before.
    #[inline(always)]
    pub(crate) fn new<B: BoxRule>(ray: &Ray, scale: f32) -> RayPre {
        let c = RayCore::new::<B>(ray, scale);
        RayPre {
            neg_v: BVec3A::new(c.neg[0], c.neg[1], c.neg[2]),
            rcp_v: Vec3A::from_array(c.rcp),
            org_near_v: Vec3A::from_array(c.org_near),
            org_far_v: Vec3A::from_array(c.org_far),
            core: c,
        }
    }

    /// What the triangle tests read of a ray ([`Watertight::intersect`] reads nothing else): the rest is
    /// [`RayPre::UNUSED`]'s. For kernels that keep their own per-ray data and need the scalar test rarely.
    #[inline(always)]
    pub(crate) fn for_triangles(
        org: [f32; 3],
        dir: [f32; 3],
        k: [usize; 3],
        shear: [f32; 3],
        tnear: f32,
        tfar: f32,
    ) -> RayPre {
        let core = RayCore { org, dir, tnear, tfar, k, shear, ..RayPre::UNUSED.core };
        RayPre { core, ..RayPre::UNUSED }
    }

    /// The culling bound for a best distance `t` under box tests `B`: boxes entered later than this cannot hold a
    /// better hit.
    #[inline(always)]
    pub(crate) fn widen<B: BoxRule>(&self, t: f32) -> f32 {
        widen::<B>(t, self.slack)
    }
}

/// Four consecutive rays of a packet in SIMD lanes, for testing one triangle against all four at once. Lanes past
/// the end of the packet repeat its last ray and are masked out by the caller.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Lanes4 {
    /// Origin components in the rays' watertight axis order (x -> kx, y -> ky, z -> kz).
    okx: Vec4,
    oky: Vec4,
    okz: Vec4,
    sx: Vec4,
    sy: Vec4,
    sz: Vec4,
    tnear: Vec4,
    tfar: Vec4,
    kx: usize,
    ky: usize,
    kz: usize,
    /// All four rays share one axis permutation, so the SIMD form applies; otherwise each lane runs alone.
    uniform: bool,
}

impl Lanes4 {
    pub(crate) const UNUSED: Lanes4 = Lanes4 {
        okx: Vec4::ZERO,
        oky: Vec4::ZERO,
        okz: Vec4::ZERO,
        sx: Vec4::ZERO,
        sy: Vec4::ZERO,
        sz: Vec4::ZERO,
        tnear: Vec4::ZERO,
        tfar: Vec4::ZERO,
        kx: 0,
        ky: 1,
        kz: 2,
        uniform: false,
    };

    /// The lanes of `rays` (1 to 4 rays).
    pub(crate) fn new(rays: &[RayPre]) -> Lanes4 {
        let Some(last) = rays.last() else {
            return Lanes4::UNUSED;
        };
        let r = |i: usize| rays.get(i).unwrap_or(last);
        let [kx, ky, kz] = r(0).k;
        let rows = [0, 1, 2, 3].map(|i| {
            let p = r(i);
            let [sx, sy, sz] = p.shear;
            [p.org[kx], p.org[ky], p.org[kz], sx, sy, sz, p.tnear, p.tfar]
        });
        let f = |k: usize| Vec4::new(rows[0][k], rows[1][k], rows[2][k], rows[3][k]);
        Lanes4 {
            okx: f(0),
            oky: f(1),
            okz: f(2),
            sx: f(3),
            sy: f(4),
            sz: f(5),
            tnear: f(6),
            tfar: f(7),
            kx,
            ky,
            kz,
            uniform: (0..4).all(|i| r(i).k == [kx, ky, kz]),
        }
    }
}

/// A ray/triangle test: a pure function of the precomputed ray and the triangle, so every kernel agrees.
pub(crate) trait TriTest {
    /// The hit distance, if the ray hits the triangle within its fixed `[tnear, tfar]`. Never `-0.0`.
    fn intersect(ray: &RayPre, tri: &Tri) -> Option<f32>;

    /// [`TriTest::intersect`] for the four rays `rays` (whose lanes are `lanes`): a bit mask of the lanes that
    /// hit and their distances. Must give, lane for lane, exactly the scalar answer.
    #[inline(always)]
    fn intersect4(_lanes: &Lanes4, rays: &[RayPre], tri: &Tri) -> (u32, [f32; 4]) {
        Self::intersect4_scalar(rays, tri)
    }

    /// Four lanes, one scalar test each.
    #[inline(always)]
    fn intersect4_scalar(rays: &[RayPre], tri: &Tri) -> (u32, [f32; 4]) {
        let mut mask = 0;
        let mut t = [0.0; 4];
        for (i, r) in rays.iter().enumerate().take(4) {
            if let Some(ti) = Self::intersect(r, tri) {
                mask |= 1 << i;
                t[i] = ti;
            }
        }
        (mask, t)
    }
}

/// True when candidate `(t, prim)` beats the current best `(best_t, best_prim)`: the tie rule every kernel uses.
#[inline(always)]
pub(crate) fn better(t: f32, prim: u32, best_t: f32, best_prim: u32) -> bool {
    t < best_t || (t == best_t && prim < best_prim)
}

/// Woop, Benthin & Wald, "Watertight Ray/Triangle Intersection" (JCGT 2(1), 2013).
pub(crate) struct Watertight;

impl TriTest for Watertight {
    #[inline(always)]
    fn intersect4(lanes: &Lanes4, rays: &[RayPre], tri: &Tri) -> (u32, [f32; 4]) {
        Watertight::lanes(lanes, rays, tri)
    }

    #[inline(always)]
    fn intersect(r: &RayPre, tri: &Tri) -> Option<f32> {
        let [kx, ky, kz] = r.k;
        let [sx, sy, sz] = r.shear;
        let o = r.org;
        let a = [tri.v[0][0] - o[0], tri.v[0][1] - o[1], tri.v[0][2] - o[2]];
        let b = [tri.v[1][0] - o[0], tri.v[1][1] - o[1], tri.v[1][2] - o[2]];
        let c = [tri.v[2][0] - o[0], tri.v[2][1] - o[1], tri.v[2][2] - o[2]];
        // Shear and scale into ray space, where the ray is the +z axis from the origin.
        let ax = a[kx] - sx * a[kz];
        let ay = a[ky] - sy * a[kz];
        let bx = b[kx] - sx * b[kz];
        let by = b[ky] - sy * b[kz];
        let cx = c[kx] - sx * c[kz];
        let cy = c[ky] - sy * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // An edge function of exactly zero may be a rounding artefact on an edge shared by two triangles; the
        // double-precision products of these floats are exact, so the sign decided there is the true one and
        // neither neighbour lets the ray through the crack.
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        // Both windings are hits; only mixed signs mean the ray passes outside. A NaN passes this check but then
        // fails the final interval test, so NaN rays never hit.
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let az = sz * a[kz];
        let bz = sz * b[kz];
        let cz = sz * c[kz];
        let t_scaled = u * az + v * bz + w * cz;
        // Compare the scaled distance against the scaled interval before paying for the division; the sign of det
        // is folded in so one comparison pair serves both windings.
        let sign = det.to_bits() & 0x8000_0000;
        let ts = f32::from_bits(t_scaled.to_bits() ^ sign);
        let adet = det.abs();
        if ts < r.tnear * adet || ts > r.tfar * adet {
            return None;
        }
        // Adding +0.0 turns a -0.0 into +0.0, so equal distances are equal bits.
        let t = t_scaled / det + 0.0;
        let max_x = ax.abs().max(bx.abs()).max(cx.abs());
        let max_y = ay.abs().max(by.abs()).max(cy.abs());
        let max_z = az.abs().max(bz.abs()).max(cz.abs());
        let max_e = u.abs().max(v.abs()).max(w.abs());
        // Exactly the four-lane version's `t > bound || in_front`, which is false when a side is NaN.
        let bound = t_error_bound(max_x, max_y, max_z, max_e, det);
        let t = if t > bound {
            refine_t(r, tri, t)
        } else {
            let dz = z_error_bound(max_z);
            if !(az > dz && bz > dz && cz > dz) {
                return None;
            }
            within_corners(refine_t(r, tri, t), t, [az, bz, cz], dz)
        };
        if t >= r.tnear && t <= r.tfar {
            Some(t)
        } else {
            None
        }
    }
}

/// A conservative bound on the rounding error of the watertight test's `t`, after pbrt-v4's triangle test
/// (Pharr, Jakob & Humphreys, *Physically Based Rendering*, 4th ed., section 6.8.7), from the largest magnitudes
/// of the ray-space corners and of the edge functions.
///
/// A hit whose `t` is not above the bound may really lie behind the origin. Secondary rays start a few ULPs off
/// the surface they leave, and on a large triangle `T / det` has an absolute error far bigger than that offset, so
/// without this rejection the ray can hit its own triangle (shadow acne on the conference room's floor).
///
/// The bound grows with the corners' distance along the ray (`max_z`) times their *relative* error across it,
/// which is about `gamma(5) * max_z / triangle size`: it exceeds `t` itself once a triangle is some 10^5 times
/// smaller than its distance (a unit triangle 10^6 away, a 0.01 one 10^4 away). It is therefore not the only way
/// in: see [`z_error_bound`].
#[inline(always)]
fn t_error_bound(max_x: f32, max_y: f32, max_z: f32, max_e: f32, det: f32) -> f32 {
    let delta_z = gamma(3.0) * max_z;
    let delta_x = gamma(5.0) * (max_x + max_z);
    let delta_y = gamma(5.0) * (max_y + max_z);
    let delta_e = 2.0 * (gamma(2.0) * max_x * max_y + delta_y * max_x + delta_x * max_y);
    3.0 * (gamma(3.0) * max_e * max_z + delta_e * max_z + delta_z * max_e) / det.abs()
}

/// Bound on the rounding error of a ray-space corner distance `z = sz * (v[kz] - o[kz])` (three roundings), for
/// corners whose largest such magnitude is `max_z`.
///
/// When every corner lies further along the ray than this (`z > bound` for all three), the whole triangle is in
/// front of the origin, so a hit on it cannot lie behind: the hit is accepted whatever [`t_error_bound`] says.
/// That is what lets a small, distant triangle be hit. Its `t` is sound too: for an accepted hit the edge
/// functions share one sign, so `T / det` is a weighted mean of the three corner distances, accurate to a few
/// ULPs of `max_z` however inaccurate the weights are. A triangle the origin's plane cuts (the one a secondary ray
/// leaves, above all) still needs `t > t_error_bound`.
#[inline(always)]
fn z_error_bound(max_z: f32) -> f32 {
    gamma(3.0) * max_z
}

/// [`t_error_bound`] and [`z_error_bound`] on SIMD lanes (one triangle and ray per lane), operation for operation,
/// so each lane has the scalar bounds' bits: from the ray-space corners `x`, `y`, `z` (corners `a`, `b`, `c` of
/// each coordinate), the edge functions `e` and `|det|`, the bound on `t` and the bound on the corner distances.
/// The wide kernels' single-ray and packet triangle tests both call it.
#[inline(always)]
pub(crate) fn error_bounds_lanes<V: F32s>(x: [V; 3], y: [V; 3], z: [V; 3], e: [V; 3], adet: V) -> (V, V) {
    // A macro, not a closure: lane code stays free of closures (simd module docs).
    macro_rules! largest {
        ($v:expr) => {
            $v[0].abs().max($v[1].abs()).max($v[2].abs())
        };
    }
    let (max_x, max_y, max_z, max_e) = (largest!(x), largest!(y), largest!(z), largest!(e));
    macro_rules! sp {
        ($x:expr) => {
            adet.splat_like($x)
        };
    }
    let delta_z = sp!(gamma(3.0)) * max_z;
    let delta_x = sp!(gamma(5.0)) * (max_x + max_z);
    let delta_y = sp!(gamma(5.0)) * (max_y + max_z);
    let delta_e = sp!(2.0) * (sp!(gamma(2.0)) * max_x * max_y + delta_y * max_x + delta_x * max_y);
    let bound = sp!(3.0) * (sp!(gamma(3.0)) * max_e * max_z + delta_e * max_z + delta_z * max_e) / adet;
    (bound, sp!(gamma(3.0)) * max_z)
}

/// The hit distance recomputed in double precision as the ray's distance to the triangle's plane, for a ray the
/// watertight test has already found inside the triangle; `t` (the single-precision answer) if the plane is
/// parallel to the ray in double precision too.
///
/// `T / det` in single precision loses digits on large triangles seen at grazing angles (relative errors near 1e-4
/// on the conference room's 2.6 m floor); this runs only for accepted candidates, so it costs little, and every
/// kernel calls it on the same inputs, so answers stay identical across kernels.
///
#[inline(always)]
pub(crate) fn refine_t(r: &RayPre, tri: &Tri, t: f32) -> f32 {
    refine_t_from(&r.org, &r.dir, tri, t)
}

/// [`refine_t`] for the ray from `org` along `dir`.
#[inline(always)]
pub(crate) fn refine_t_from(org: &[f32; 3], dir: &[f32; 3], tri: &Tri, t: f32) -> f32 {
    let v = |k: usize| tri.v[k].map(f64::from);
    let (a, b, c) = (v(0), v(1), v(2));
    let (o, d) = (org.map(f64::from), dir.map(f64::from));
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    let denom = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
    if denom == 0.0 {
        return t;
    }
    let num = (a[0] - o[0]) * n[0] + (a[1] - o[1]) * n[1] + (a[2] - o[2]) * n[2];
    // Adding +0.0 turns a -0.0 into +0.0, so equal distances are equal bits.
    (num / denom) as f32 + 0.0
}

/// For a hit accepted only because the triangle lies wholly in front of the origin ([`z_error_bound`]): the
/// refined distance `refined` if it lies within the corners' distances along the ray, `z`, widened by their error
/// `dz`, else the single-precision `t`. Such a hit has passed no bound on its edge functions' error, and a ray
/// accepted by a rounding decision although it passes just outside an edge, nearly parallel to the plane, meets
/// the plane far from the triangle; there `t`, a weighted mean of the corners' distances, is the better answer.
#[inline(always)]
pub(crate) fn within_corners(refined: f32, t: f32, z: [f32; 3], dz: f32) -> f32 {
    let (lo, hi) = (z[0].min(z[1]).min(z[2]) - dz, z[0].max(z[1]).max(z[2]) + dz);
    if refined >= lo && refined <= hi {
        refined
    } else {
        t
    }
}

/// [`t_error_bound`] on four lanes, operation for operation, so each lane gives the scalar bound's bits.
#[inline(always)]
fn t_error_bound4(max_x: Vec4, max_y: Vec4, max_z: Vec4, max_e: Vec4, det: Vec4) -> Vec4 {
    let g = |n: f32| Vec4::splat(gamma(n));
    let delta_z = g(3.0) * max_z;
    let delta_x = g(5.0) * (max_x + max_z);
    let delta_y = g(5.0) * (max_y + max_z);
    let delta_e = Vec4::splat(2.0) * (g(2.0) * max_x * max_y + delta_y * max_x + delta_x * max_y);
    Vec4::splat(3.0) * (g(3.0) * max_e * max_z + delta_e * max_z + delta_z * max_e) / det.abs()
}

impl Watertight {
    /// The watertight test on four lanes: the scalar operations in the same order (no fused multiply-add), so
    /// every lane's answer is bit for bit the scalar one. Lanes that need the double-precision fallback, and groups
    /// whose rays permute the axes differently, run the scalar test.
    #[inline(always)]
    fn lanes(l: &Lanes4, rays: &[RayPre], tri: &Tri) -> (u32, [f32; 4]) {
        if !l.uniform {
            return <Watertight as TriTest>::intersect4_scalar(rays, tri);
        }
        let (kx, ky, kz) = (l.kx, l.ky, l.kz);
        let v = &tri.v;
        let sp = Vec4::splat;
        let (ak, bk, ck) = (sp(v[0][kz]) - l.okz, sp(v[1][kz]) - l.okz, sp(v[2][kz]) - l.okz);
        let ax = (sp(v[0][kx]) - l.okx) - l.sx * ak;
        let ay = (sp(v[0][ky]) - l.oky) - l.sy * ak;
        let bx = (sp(v[1][kx]) - l.okx) - l.sx * bk;
        let by = (sp(v[1][ky]) - l.oky) - l.sy * bk;
        let cx = (sp(v[2][kx]) - l.okx) - l.sx * ck;
        let cy = (sp(v[2][ky]) - l.oky) - l.sy * ck;
        let u = cx * by - cy * bx;
        let vv = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let zero = Vec4::ZERO;
        let redo = (u.cmpeq(zero) | vv.cmpeq(zero) | w.cmpeq(zero)).bitmask();
        let neg = u.cmplt(zero) | vv.cmplt(zero) | w.cmplt(zero);
        let pos = u.cmpgt(zero) | vv.cmpgt(zero) | w.cmpgt(zero);
        let det = u + vv + w;
        let t_scaled = u * (l.sz * ak) + vv * (l.sz * bk) + w * (l.sz * ck);
        // Multiplying by +-1 is exact: the scalar test's sign-bit flip, lane by lane.
        let ts = t_scaled * Vec4::ONE.copysign(det);
        let adet = det.abs();
        let t = t_scaled / det + zero;
        let max_x = ax.abs().max(bx.abs()).max(cx.abs());
        let max_y = ay.abs().max(by.abs()).max(cy.abs());
        let (az, bz, cz) = (l.sz * ak, l.sz * bk, l.sz * ck);
        let max_z = az.abs().max(bz.abs()).max(cz.abs());
        let max_e = u.abs().max(vv.abs()).max(w.abs());
        let bound = t_error_bound4(max_x, max_y, max_z, max_e, det);
        let dz = Vec4::splat(gamma(3.0)) * max_z;
        let in_front = az.cmpgt(dz) & bz.cmpgt(dz) & cz.cmpgt(dz);
        let by_bound = t.cmpgt(bound);
        let accept: BVec4A = !(neg & pos)
            & (by_bound | in_front)
            & det.cmpne(zero)
            & !(ts.cmplt(l.tnear * adet) | ts.cmpgt(l.tfar * adet));
        let mut mask = accept.bitmask() & !redo;
        let front_only = mask & !by_bound.bitmask();
        let mut t = t.to_array();
        for (i, r) in rays.iter().enumerate().take(4) {
            if mask & (1 << i) != 0 {
                let refined = refine_t(r, tri, t[i]);
                t[i] = if front_only & (1 << i) == 0 {
                    refined
                } else {
                    let z = [az, bz, cz].map(|v| v.to_array()[i]);
                    within_corners(refined, t[i], z, dz.to_array()[i])
                };
                if !(t[i] >= r.tnear && t[i] <= r.tfar) {
                    mask &= !(1 << i);
                }
            }
        }
        if redo != 0 {
            for (i, r) in rays.iter().enumerate().take(4) {
                if redo & (1 << i) != 0 {
                    if let Some(ti) = <Watertight as TriTest>::intersect(r, tri) {
                        mask |= 1 << i;
                        t[i] = ti;
                    }
                }
            }
        }
        (mask, t)
    }
}

/// Möller & Trumbore, "Fast, Minimum Storage Ray/Triangle Intersection" (JGT 1997). Not watertight: rays through
/// shared edges can slip between neighbours. Kept as the classic baseline to compare cost and accuracy against.
pub(crate) struct MollerTrumbore;

#[inline(always)]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl TriTest for MollerTrumbore {
    #[inline(always)]
    fn intersect(r: &RayPre, tri: &Tri) -> Option<f32> {
        let e1 = sub(tri.v[1], tri.v[0]);
        let e2 = sub(tri.v[2], tri.v[0]);
        let p = cross(r.dir, e2);
        let det = dot(e1, p);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        let s = sub(r.org, tri.v[0]);
        let u = dot(s, p) * inv;
        // Written as negated acceptance so a NaN rejects.
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = cross(s, e1);
        let v = dot(r.dir, q) * inv;
        if !(v >= 0.0 && u + v <= 1.0) {
            return None;
        }
        let t = dot(e2, q) * inv + 0.0;
        if t >= r.tnear && t <= r.tfar {
            Some(t)
        } else {
            None
        }
    }
}
