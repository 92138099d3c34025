//! Moving triangles over an open shutter: the small BVH object motion blur traverses beside the static one.
//!
//! A moving triangle has its corners at `keys` instants spread evenly over the shutter `[open, close]` (two keys:
//! at open and at close; more keys cut the shutter into equal sub-intervals, *segments*). At a time `t` its corners
//! are interpolated linearly between the two keys around `t` ([`ShutterTimes::place`], [`lerp_corners`]): a pure
//! function of the triangle and `t`, which every kernel and the shading stage call alike.
//!
//! Each segment has its own BVH, built by the ordinary SAH builder over *time-swept boxes*: the union of a
//! triangle's boxes at the segment's two keys. For corners moving linearly, every interpolated triangle lies in that
//! box, so a ray at any time of the segment that hits the triangle enters every box on the way. The builder takes
//! triangles, so each swept box is handed to it as a stand-in triangle spanning the box (two opposite corners and
//! a third; [`proxy`]), whose bounds are the box itself; the leaves keep the stand-ins' ids, which index the moving
//! triangles here. The trees are always built at [`BuildQuality::Fast`]: spatial splits would clip a stand-in,
//! whose clipped box no longer bounds the moving triangle.
//!
//! A ray is answered one at a time ([`MotionBvh::closest`], [`MotionBvh::occluded`]): ordered depth-first traversal
//! of its segment's tree with the kernels' slab test and culling, and the scalar test ([`TriTest`]) on the triangle
//! at the ray's time. The closest-hit query starts from the static tree's answer and keeps the better of the two by
//! the kernels' total order (`t`, then the lower triangle index), so the merged answer is the brute-force answer
//! over every triangle at that time, whatever kernel answered the static part.
//!
//! Counting rules (the static kernels' single-ray rules): one box test for the segment root, two per interior node
//! visited (both children are tested), one triangle test per moving triangle tested.

use super::aabb::{slab, BoxRule};
use super::triangle::{better, Tri, TriTest};
use super::{BuildQuality, Bvh, TraversalCounters, MAX_DEPTH};
use crate::ray::{Hit, Ray};
use glam::Vec3;

/// The shutter and its keys: where a time falls among them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShutterTimes {
    /// Time the shutter opens (the first key).
    pub open: f32,
    /// Time it closes (the last key), after `open`.
    pub close: f32,
    /// Number of segments (keys minus one), at least 1.
    pub segments: u32,
}

impl ShutterTimes {
    /// The segment time `t` falls in and the parameter within it, in `[0, 1]`; times outside the shutter hold at
    /// its ends. At `t == open` the parameter is exactly 0 (the first key's corners, unrounded).
    #[inline]
    pub fn place(&self, t: f32) -> (usize, f32) {
        let x = (t - self.open) / (self.close - self.open) * self.segments as f32;
        // Before the opening, and NaN (a NaN time is placed at the opening).
        if x.is_nan() || x <= 0.0 {
            return (0, 0.0);
        }
        let last = self.segments - 1;
        let k = (x as u32).min(last);
        (k as usize, (x - k as f32).min(1.0))
    }

    /// The time of key `k` (`0..=segments`).
    pub fn key_time(&self, k: u32) -> f32 {
        if k == self.segments {
            self.close
        } else {
            self.open + (self.close - self.open) * (k as f32 / self.segments as f32)
        }
    }
}

/// `a` moved towards `b` by `s` in `[0, 1]`, exactly `a` at 0: the interpolation of every moving vertex.
#[inline]
pub fn lerp(a: Vec3, b: Vec3, s: f32) -> Vec3 {
    if s == 0.0 {
        a
    } else {
        a + (b - a) * s
    }
}

/// The corners of a triangle between keys `a` and `b` at parameter `s`.
#[inline]
pub fn lerp_corners(a: &[Vec3; 3], b: &[Vec3; 3], s: f32) -> [Vec3; 3] {
    [lerp(a[0], b[0], s), lerp(a[1], b[1], s), lerp(a[2], b[2], s)]
}

/// A stand-in triangle whose bounding box is exactly `[lo, hi]`: the two opposite corners and a third corner of
/// the box, chosen so that the three are not collinear when the box has extent on two axes. A box with extent on
/// one axis or none bounds a triangle that stays degenerate (zero area) over the whole segment, which no ray can
/// hit; the stand-in is then degenerate too and the builder leaves it out, as it leaves out degenerate triangles.
fn proxy(lo: Vec3, hi: Vec3) -> [Vec3; 3] {
    let candidates = [
        Vec3::new(hi.x, lo.y, lo.z),
        Vec3::new(lo.x, hi.y, lo.z),
        Vec3::new(lo.x, lo.y, hi.z),
        Vec3::new(lo.x, hi.y, hi.z),
        Vec3::new(hi.x, lo.y, hi.z),
        Vec3::new(hi.x, hi.y, lo.z),
    ];
    let third =
        candidates.into_iter().find(|&c| !super::is_degenerate(&[lo, hi, c])).unwrap_or(Vec3::new(hi.x, lo.y, lo.z));
    [lo, hi, third]
}

/// The moving triangles of a scene over one shutter, their keyed corners and a BVH per segment.
#[derive(Clone, Debug)]
pub struct MotionBvh {
    times: ShutterTimes,
    /// Per moving triangle, its index in the scene (what hits report), increasing.
    ids: Vec<u32>,
    /// Per key, per moving triangle: its corners.
    keys: Vec<Vec<[Vec3; 3]>>,
    /// Per segment: the tree over the swept boxes (its ids index `ids`).
    trees: Vec<Bvh>,
}

impl MotionBvh {
    /// The trees over triangles `ids` (scene indices, increasing) whose corners at key `k` are `keys[k][i]`, keys
    /// evenly spaced over `times` (`times.segments + 1` of them).
    ///
    /// # Panics
    /// If `keys` does not hold `times.segments + 1` lists of `ids.len()` triangles: the caller builds both.
    pub fn build(times: ShutterTimes, ids: Vec<u32>, keys: Vec<Vec<[Vec3; 3]>>) -> MotionBvh {
        assert!(times.segments >= 1 && keys.len() == times.segments as usize + 1);
        assert!(keys.iter().all(|k| k.len() == ids.len()));
        let trees = keys
            .windows(2)
            .map(|w| {
                let swept: Vec<[Vec3; 3]> = w[0]
                    .iter()
                    .zip(&w[1])
                    .map(|(a, b)| {
                        let lo = a[0].min(a[1]).min(a[2]).min(b[0]).min(b[1]).min(b[2]);
                        let hi = a[0].max(a[1]).max(a[2]).max(b[0]).max(b[1]).max(b[2]);
                        proxy(lo, hi)
                    })
                    .collect();
                Bvh::build_with(&swept, BuildQuality::Fast)
            })
            .collect();
        MotionBvh { times, ids, keys, trees }
    }

    /// The shutter and its keys.
    pub fn times(&self) -> ShutterTimes {
        self.times
    }

    /// Number of moving triangles.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when nothing moves.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The scene indices of the moving triangles, increasing.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The corners of moving triangle `i` (an index into [`MotionBvh::ids`]) at time `t`.
    #[inline]
    pub fn corners_at(&self, i: usize, t: f32) -> [Vec3; 3] {
        let (k, s) = self.times.place(t);
        lerp_corners(&self.keys[k][i], &self.keys[k + 1][i], s)
    }

    /// Nodes over all segment trees (for reports).
    pub fn nodes(&self) -> usize {
        self.trees.iter().map(|t| t.stats().nodes).sum()
    }

    /// `best` improved by the moving triangles `ray` hits at time `t`, by the kernels' total order; the work is
    /// added to `c` when `COUNT`.
    #[inline]
    pub(crate) fn closest<T: TriTest, B: BoxRule, const COUNT: bool>(
        &self,
        ray: &Ray,
        t: f32,
        best: Hit,
        c: &mut TraversalCounters,
    ) -> Hit {
        self.traverse::<T, B, COUNT, false>(ray, t, best, c)
    }

    /// True when a moving triangle lies on `ray` within its interval at time `t`.
    #[inline]
    pub(crate) fn occluded<T: TriTest, B: BoxRule, const COUNT: bool>(
        &self,
        ray: &Ray,
        t: f32,
        c: &mut TraversalCounters,
    ) -> bool {
        self.traverse::<T, B, COUNT, true>(ray, t, Hit::NONE, c).is_hit()
    }

    /// [`MotionBvh::closest`] with the default tests (watertight triangles, conservative boxes).
    pub fn intersect(&self, ray: &Ray, t: f32, best: Hit) -> Hit {
        use super::aabb::Conservative;
        use super::triangle::Watertight;
        self.closest::<Watertight, Conservative, false>(ray, t, best, &mut TraversalCounters::default())
    }

    /// Brute force over every moving triangle at time `t`, with the kernels' test and tie rule: the reference
    /// [`MotionBvh::intersect`] is tested against.
    pub fn brute_force(&self, ray: &Ray, t: f32, best: Hit) -> Hit {
        let mut best = best;
        for i in 0..self.ids.len() {
            let tri = self.corners_at(i, t);
            if super::is_degenerate(&tri) {
                continue;
            }
            if let Some(d) = super::intersect_triangle(ray, &tri, super::TriangleTest::Watertight) {
                if better(d, self.ids[i], best.t, best.prim) {
                    best = Hit { t: d, prim: self.ids[i] };
                }
            }
        }
        best
    }

    /// The single-ray kernel's walk (see [`super::single`]) over the segment tree of `t`, with the moving triangles
    /// interpolated at `t` in the leaves; with `ANY`, the first hit found.
    #[inline(always)]
    fn traverse<T: TriTest, B: BoxRule, const COUNT: bool, const ANY: bool>(
        &self,
        ray: &Ray,
        t: f32,
        mut best: Hit,
        c: &mut TraversalCounters,
    ) -> Hit {
        let (k, s) = self.times.place(t);
        let bvh = &self.trees[k];
        if bvh.is_empty() {
            return best;
        }
        let (a, b) = (&self.keys[k], &self.keys[k + 1]);
        let mut r = bvh.pre::<B>(ray);
        if !ANY && best.is_hit() {
            r.cull_hi = r.widen::<B>(best.t);
        }
        if COUNT {
            c.box_tests += 1;
        }
        if !slab::<B>(&r, bvh.node(0)).0 {
            return best;
        }
        let mut stack = [(0u32, 0.0f32); MAX_DEPTH + 2];
        let mut sp = 0;
        let mut cur = 0u32;
        loop {
            let n = bvh.node(cur);
            if n.is_leaf() {
                for local in bvh.leaf_triangles(n) {
                    let i = local as usize;
                    if COUNT {
                        c.prim_tests += 1;
                    }
                    let id = self.ids[i];
                    let tri = Tri::new(&lerp_corners(&a[i], &b[i], s), id);
                    if let Some(d) = T::intersect(&r, &tri) {
                        if ANY {
                            return Hit { t: d, prim: id };
                        }
                        if better(d, id, best.t, best.prim) {
                            best = Hit { t: d, prim: id };
                            r.cull_hi = r.widen::<B>(d);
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
            // Pop, culling nodes entered beyond the best hit so far (`<=` keeps ties, as the static kernels do).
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
}

/// Runs [`MotionBvh::closest`] or [`MotionBvh::occluded`] with the tests chosen at run time.
pub(crate) struct MotionQuery<'a> {
    /// The trees.
    pub(crate) bvh: &'a MotionBvh,
    /// The ray.
    pub(crate) ray: Ray,
    /// Its time.
    pub(crate) time: f32,
    /// The static answer so far (closest-hit queries).
    pub(crate) best: Hit,
    /// Occlusion rather than closest hit.
    pub(crate) any: bool,
}

impl super::Kernel for MotionQuery<'_> {
    type Out = Hit;
    fn run<T: TriTest, B: BoxRule, const COUNT: bool>(self, c: &mut TraversalCounters) -> Hit {
        if self.any {
            if self.bvh.occluded::<T, B, COUNT>(&self.ray, self.time, c) {
                Hit { t: 0.0, prim: 0 }
            } else {
                Hit::NONE
            }
        } else {
            self.bvh.closest::<T, B, COUNT>(&self.ray, self.time, self.best, c)
        }
    }
}

impl MotionBvh {
    /// `best` improved by the moving triangles `ray` hits at time `t`, with `tests`, counting into `counters`.
    pub fn closest_with(
        &self,
        ray: &Ray,
        t: f32,
        best: Hit,
        tests: super::IntersectionTests,
        counters: Option<&mut TraversalCounters>,
    ) -> Hit {
        super::dispatch(MotionQuery { bvh: self, ray: *ray, time: t, best, any: false }, tests, counters)
    }

    /// Whether a moving triangle occludes `ray` at time `t`, with `tests`, counting into `counters`.
    pub fn occluded_with(
        &self,
        ray: &Ray,
        t: f32,
        tests: super::IntersectionTests,
        counters: Option<&mut TraversalCounters>,
    ) -> bool {
        super::dispatch(MotionQuery { bvh: self, ray: *ray, time: t, best: Hit::NONE, any: true }, tests, counters)
            .is_hit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_place_keys_exactly_and_hold_outside() {
        let s = ShutterTimes { open: 2.0, close: 2.5, segments: 2 };
        assert_eq!(s.place(2.0), (0, 0.0));
        assert_eq!(s.place(1.0), (0, 0.0));
        assert_eq!(s.place(2.25), (1, 0.0));
        assert_eq!(s.place(2.5), (1, 1.0));
        assert_eq!(s.place(9.0), (1, 1.0));
        assert_eq!(s.place(f32::NAN), (0, 0.0));
        assert_eq!((s.key_time(0), s.key_time(1), s.key_time(2)), (2.0, 2.25, 2.5));
    }

    #[test]
    fn proxies_span_their_boxes() {
        for (lo, hi) in [
            (Vec3::ZERO, Vec3::ONE),
            (Vec3::new(0.0, 1.0, 0.0), Vec3::new(2.0, 1.0, 3.0)),
            (Vec3::new(-1.0, 0.0, 0.0), Vec3::new(-1.0, 4.0, 5.0)),
        ] {
            let p = proxy(lo, hi);
            assert!(!crate::bvh::is_degenerate(&p), "{lo} {hi}");
            assert_eq!((p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2])), (lo, hi));
        }
        assert!(crate::bvh::is_degenerate(&proxy(Vec3::ZERO, Vec3::X)));
    }

    /// A triangle sweeping across a ray: the ray at each time hits it exactly when the interpolated triangle is on
    /// it, and the tree answers as brute force does at every time.
    #[test]
    fn a_sweeping_triangle_is_hit_at_the_times_it_covers_the_ray() {
        let at = |x: f32| [Vec3::new(x, 0.0, 0.0), Vec3::new(x + 1.0, 0.0, 0.0), Vec3::new(x, 1.0, 0.0)];
        let times = ShutterTimes { open: 0.0, close: 1.0, segments: 1 };
        let m = MotionBvh::build(times, vec![7], vec![vec![at(-2.0)], vec![at(2.0)]]);
        let ray = Ray { origin: Vec3::new(0.25, 0.25, -1.0), direction: Vec3::Z, tnear: 0.0, tfar: f32::INFINITY };
        for k in 0..=64 {
            let t = k as f32 / 64.0;
            let x = -2.0 + 4.0 * t;
            let covers = (-0.5..=0.25).contains(&x);
            let hit = m.intersect(&ray, t, Hit::NONE);
            assert_eq!(hit, m.brute_force(&ray, t, Hit::NONE), "t = {t}");
            if (x - 0.25).abs() > 1e-3 && (x + 0.5).abs() > 1e-3 {
                assert_eq!(hit.is_hit(), covers, "t = {t}, x = {x}");
            }
        }
        // A static hit in front wins; one behind loses; a tie at equal t goes to the lower index.
        let t = 0.5;
        let front = Hit { t: 0.5, prim: 9 };
        assert_eq!(m.intersect(&ray, t, front), front);
        assert_eq!(m.intersect(&ray, t, Hit { t: 2.0, prim: 0 }), Hit { t: 1.0, prim: 7 });
        assert_eq!(m.intersect(&ray, t, Hit { t: 1.0, prim: 3 }), Hit { t: 1.0, prim: 3 });
    }
}
