//! Spatial splits (Stich, Friedrich & Dietrich, "Spatial Splits in Bounding Volume Hierarchies", HPG 2009), with
//! the limits of Embree's fast spatial SAH builder (`BVHNBuilderFastSpatialSAH`): 16 spatial bins per axis, at
//! most [`MAX_REPLICATION`] references per triangle, tried only where the children of the best object split
//! overlap by at least [`OVERLAP`] of the node's area, and taken only when their SAH is below [`ADVANTAGE`] times
//! the object split's.
//!
//! A spatial split cuts the node with an axis-aligned plane; a triangle crossing it is referenced on both sides,
//! each reference bounded by the part of the triangle on its side ([`clip`]).
//!
//! # Why hits stay exact
//!
//! A triangle's references together bound all of it, so the closest hit's point lies in the box of some leaf that
//! references the triangle, and the traversal finds it there like any other hit. [`clip`] rounds every box
//! outwards (a crossing point's off-axis coordinates are widened by more than their rounding error), so a clipped
//! box always contains the exact part of the triangle it stands for. The triangle test itself is unchanged: a
//! triangle met in two leaves gives the same `(t, id)` in both, which the tie rule makes harmless.
//!
//! # Budget
//!
//! The build reserves `MAX_REPLICATION * n` reference slots for `n` triangles up front; a subtree owns a range of
//! them, a spatial split is taken only if its extra references fit in the node's spare slots, and the spare slots
//! are shared between the children by their counts (as Embree shares its `ext_range`). So the bound holds by
//! construction, and the split decisions do not depend on the thread count.

use super::build::{Box3, Builder, Extent, PrimRef, Split, PARALLEL_REDUCE, REDUCE_CHUNK};
use glam::{BVec3A, Vec3A};
use rayon::prelude::*;

/// Most references per triangle, over the whole tree (Embree's `max_spatial_split_replications`).
pub(super) const MAX_REPLICATION: f32 = 1.2;
/// Spatial bins per axis.
const BINS: usize = 16;
/// Spatial splits are tried only when the best object split's children overlap by this share of the node's area
/// (Embree's `SPATIAL_ASPLIT_AREA_THRESHOLD`).
const OVERLAP: f32 = 0.1;
/// A spatial split is taken only when its SAH is below this factor times the object split's (Embree's
/// `SPATIAL_ASPLIT_SAH_THRESHOLD`): duplicated references cost memory and build time for a small gain.
const ADVANTAGE: f32 = 0.99;
/// Spatial splits are tried only when the overlap is at least this share of the root's area too (Embree's
/// `SPATIAL_ASPLIT_AREA_THRESHOLD`): deep in the tree a split could gain little, and binning would cost the most.
const MIN_ROOT_SHARE: f32 = 5e-6;
/// Every reference may be cut by at least this many spatial splits, plus more for large triangles, up to
/// [`MAX_SPLITS`] (Embree's per-primitive split counts, kept in the reference): a reference out of cuts is binned
/// and partitioned whole, by its centre, so a large triangle is not chopped again at every level below.
const MIN_SPLITS: u32 = 5;
const MAX_SPLITS: u32 = 31;
/// Extra cuts per reference for a triangle of average box area; proportionally more for larger ones.
const SPLITS_PER_AREA: f64 = 10.0;
/// Relative widening of a clipped point's off-axis coordinates: the point `v + (w - v) t` carries at most a few
/// roundings of the larger of the two corners' magnitudes; this is 16 ulps of it.
const CLIP_PAD: f32 = 1.0 / 1_048_576.0;

/// A chosen spatial split: references with `hi <= pos` on `axis` go left, those with `lo >= pos` right, and those
/// crossing the plane both ways, clipped.
#[derive(Clone, Copy, Debug)]
pub(super) struct SpatialSplit {
    pub(super) axis: usize,
    pub(super) pos: f32,
    /// SAH of the children (sum of half area times blocks), as [`Split::Object`]'s.
    pub(super) cost: f32,
    pub(super) left: usize,
    pub(super) right: usize,
}

/// The split planes of a node along one axis: `plane[k]` for `k = 1..BINS`, increasing (each is one monotone
/// expression of `k`), and the counting functions that place a box between them exactly.
struct Planes {
    plane: [f32; BINS + 1],
    min: f32,
    inv: f32,
}

impl Planes {
    fn new(min: f32, max: f32) -> Planes {
        let w = max - min;
        let mut plane = [min; BINS + 1];
        for (k, p) in plane.iter_mut().enumerate().skip(1) {
            *p = min + w * (k as f32 / BINS as f32);
        }
        plane[BINS] = max;
        Planes { plane, min, inv: BINS as f32 / w }
    }

    /// A first guess at the bin of `v`, then the exact count of planes `plane[1..BINS]` that `below(plane, v)`.
    #[inline]
    fn count(&self, v: f32, below: impl Fn(f32, f32) -> bool) -> usize {
        // Clamped as a float and truncated through `i32` (see `BinMap::of` in build.rs).
        let mut j = ((v - self.min) * self.inv).clamp(0.0, (BINS - 1) as f32) as i32 as usize;
        while j < BINS - 1 && below(self.plane[j + 1], v) {
            j += 1;
        }
        while j > 0 && !below(self.plane[j], v) {
            j -= 1;
        }
        j
    }

    /// The bins a reference with box `b` enters and exits along `axis`: it counts on the left of plane `k` iff
    /// `enter < k` and on the right iff `exit >= k`, exactly as [`partition`] sends it (`hi <= plane` left,
    /// `lo >= plane` right, both otherwise; a reference out of cuts, `whole`, by its centre).
    #[inline]
    fn span_of(&self, b: &Box3, axis: usize, whole: bool) -> (usize, usize) {
        let (lo, hi) = (b.lo[axis], b.hi[axis]);
        if lo == hi {
            let k = self.count(lo, |p, v| p < v);
            (k, k)
        } else if whole {
            // Strictly inside the box's extent, the centre is left of a plane iff the box is not wholly right
            // of it: one rule for every plane.
            let k = self.count(center(lo, hi), |p, v| p <= v);
            (k, k)
        } else {
            (self.count(lo, |p, v| p <= v), self.count(hi, |p, v| p < v))
        }
    }
}

/// The centre of `[lo, hi]` along an axis, as both the binning and the partition compute it.
#[inline]
fn center(lo: f32, hi: f32) -> f32 {
    0.5 * (lo + hi)
}

/// `v` with its `axis` coordinate replaced by `x`. A lane select, not a store into the vector's lane: a scalar
/// store followed by a vector load of the same corner cannot be forwarded and stalls the chopped binning's inner
/// loop (a third of its time on the conference room, measured with `perf annotate`).
#[inline(always)]
fn on_axis(axis: usize, x: f32, v: Vec3A) -> Vec3A {
    const LANES: [BVec3A; 3] =
        [BVec3A::new(true, false, false), BVec3A::new(false, true, false), BVec3A::new(false, false, true)];
    Vec3A::select(LANES[axis], Vec3A::splat(x), v)
}

/// A triangle's edges, `v[i]` to `v[i + 1]`, with what [`clip`] needs of each whatever the plane: set up once per
/// reference, since chopped binning clips one triangle at up to 15 planes per axis.
struct Edges {
    /// The corners.
    v: [Vec3A; 3],
    /// `v[i + 1] - v[i]`.
    d: [Vec3A; 3],
    /// The edge's box.
    seg: [Box3; 3],
    /// How far a computed crossing point may lie from the exact one, per axis (see [`CLIP_PAD`]).
    pad: [Vec3A; 3],
}

impl Edges {
    fn new(tri: &[glam::Vec3; 3]) -> Edges {
        let v = tri.map(Vec3A::from);
        let w = |i: usize| v[(i + 1) % 3];
        Edges {
            v,
            d: std::array::from_fn(|i| w(i) - v[i]),
            seg: std::array::from_fn(|i| Box3 { lo: v[i].min(w(i)), hi: v[i].max(w(i)) }),
            pad: std::array::from_fn(|i| v[i].abs().max(w(i).abs()) * CLIP_PAD),
        }
    }
}

/// The boxes of the parts of triangle `e` on either side of the plane `axis = pos` (`<=` and `>=`), within
/// `bounds`; either may be empty. Rounded outwards: each contains the exact part.
fn clip(e: &Edges, bounds: &Box3, axis: usize, pos: f32) -> (Box3, Box3) {
    let (mut l, mut r) = (Box3::EMPTY, Box3::EMPTY);
    for i in 0..3 {
        let v = e.v[i];
        let (a, b) = (v[axis], e.v[(i + 1) % 3][axis]);
        if a <= pos {
            l.grow(v);
        }
        if a >= pos {
            r.grow(v);
        }
        if (a < pos && b > pos) || (a > pos && b < pos) {
            let t = ((pos - a) / (b - a)).clamp(0.0, 1.0);
            let c = v + e.d[i] * t;
            // The exact crossing lies on the segment and within `pad` of `c`; on the split axis it is `pos`.
            let p = Box3 { lo: c - e.pad[i], hi: c + e.pad[i] }.intersect(e.seg[i]);
            let p = Box3 { lo: on_axis(axis, pos, p.lo), hi: on_axis(axis, pos, p.hi) };
            l = l.union(p);
            r = r.union(p);
        }
    }
    (l.intersect(*bounds), r.intersect(*bounds))
}

/// [`clip`] for a reference the plane crosses (`lo < pos < hi`): both parts, never empty. Where rounding or a
/// loose reference box leaves a clipped part empty, the reference's box cut by the plane stands for it (it still
/// contains the exact part, which is then tiny or empty).
fn split_ref(triangles: &[glam::Vec3; 3], r: &PrimRef, axis: usize, pos: f32) -> (PrimRef, PrimRef) {
    let b = r.bounds();
    let (mut l, mut rr) = clip(&Edges::new(triangles), &b, axis, pos);
    if l.is_empty() {
        l = Box3 { lo: b.lo, hi: on_axis(axis, pos, b.hi) };
    }
    if rr.is_empty() {
        rr = Box3 { lo: on_axis(axis, pos, b.lo), hi: b.hi };
    }
    let splits = r.splits() - 1;
    (PrimRef::new(l, r.id(), splits), PrimRef::new(rr, r.id(), splits))
}

/// Gives every reference its allowance of spatial cuts: [`MIN_SPLITS`] plus [`SPLITS_PER_AREA`] times its box's
/// area relative to the mean, at most [`MAX_SPLITS`]. The total area is summed over fixed chunks in a fixed order,
/// so the allowances do not depend on the thread count.
pub(super) fn set_split_budgets(refs: &mut [PrimRef]) {
    let area = |r: &PrimRef| r.bounds().half_area() as f64;
    let sums: Vec<f64> = refs.par_chunks(REDUCE_CHUNK).map(|c| c.iter().map(area).sum()).collect();
    let total: f64 = sums.iter().sum();
    if total.is_nan() || total <= 0.0 {
        return;
    }
    let per = SPLITS_PER_AREA * refs.len() as f64 / total;
    refs.par_iter_mut().for_each(|r| {
        let extra = (per * area(r)).ceil().clamp(1.0, (MAX_SPLITS - MIN_SPLITS + 1) as f64) as u32;
        *r = PrimRef::new(r.bounds(), r.id(), MIN_SPLITS - 1 + extra);
    });
}

#[derive(Clone, Copy)]
struct Bin {
    bounds: Box3,
    enter: u32,
    exit: u32,
}

type Bins = [[Bin; BINS]; 3];

const EMPTY_BINS: Bins = [[Bin { bounds: Box3::EMPTY, enter: 0, exit: 0 }; BINS]; 3];

fn merge(mut a: Box<Bins>, b: Box<Bins>) -> Box<Bins> {
    for (aa, ba) in a.iter_mut().zip(b.iter()) {
        for (x, y) in aa.iter_mut().zip(ba.iter()) {
            x.bounds = x.bounds.union(y.bounds);
            x.enter += y.enter;
            x.exit += y.exit;
        }
    }
    a
}

/// Chopped binning: each reference is clipped into every bin it spans.
fn bins(b: &Builder, refs: &[PrimRef], planes: &[Option<Planes>; 3]) -> Box<Bins> {
    let fill = |refs: &[PrimRef]| {
        let mut bins = Box::new(EMPTY_BINS);
        for r in refs {
            let bounds = r.bounds();
            let whole = r.splits() <= 1;
            // Loaded once for the three axes, and only for a reference some plane crosses.
            let mut edges: Option<Edges> = None;
            for (axis, p) in planes.iter().enumerate() {
                let Some(p) = p else { continue };
                let (enter, exit) = p.span_of(&bounds, axis, whole);
                let bins = &mut bins[axis];
                bins[enter].enter += 1;
                bins[exit].exit += 1;
                if enter == exit {
                    bins[enter].bounds = bins[enter].bounds.union(bounds);
                    continue;
                }
                let edges = edges.get_or_insert_with(|| Edges::new(&b.triangles[r.id() as usize]));
                let mut rest = bounds;
                for (j, bin) in bins.iter_mut().enumerate().take(exit).skip(enter) {
                    let (piece, right) = clip(edges, &rest, axis, p.plane[j + 1]);
                    if !piece.is_empty() {
                        bin.bounds = bin.bounds.union(piece);
                    }
                    rest = right;
                }
                if !rest.is_empty() {
                    bins[exit].bounds = bins[exit].bounds.union(rest);
                }
            }
        }
        bins
    };
    if refs.len() >= PARALLEL_REDUCE {
        refs.par_chunks(REDUCE_CHUNK).map(fill).reduce(|| Box::new(EMPTY_BINS), merge)
    } else {
        fill(refs)
    }
}

/// False when no node inside a box of half area `area` can take a spatial split: the overlap that makes one
/// worth trying is smaller than the box, and must be at least [`MIN_ROOT_SHARE`] of the root's half area
/// `root_area`. Such a subtree is given no spare reference slots.
pub(super) fn may_split(area: f32, root_area: f32) -> bool {
    area >= MIN_ROOT_SHARE * root_area
}

/// The best spatial split of `refs` if it should replace `object` (the best object split): the node has spare
/// reference slots, `object`'s children overlap enough, and the spatial split is cheaper by [`ADVANTAGE`] with
/// its extra references fitting in `spare`.
pub(super) fn try_split(
    b: &Builder,
    refs: &[PrimRef],
    spare: usize,
    ext: &Extent,
    object: Option<&Split>,
    root_area: f32,
) -> Option<SpatialSplit> {
    let Some(Split::Object { cost: object_cost, left, right, .. }) = object else { return None };
    let overlap = left.intersect(*right).half_area();
    if spare == 0 || overlap < OVERLAP * ext.bounds.half_area() || overlap < MIN_ROOT_SHARE * root_area {
        return None;
    }
    let g = ext.bounds;
    let planes: [Option<Planes>; 3] =
        std::array::from_fn(|a| (g.hi[a] > g.lo[a]).then(|| Planes::new(g.lo[a], g.hi[a])));
    let bins = bins(b, refs, &planes);
    let mut best: Option<SpatialSplit> = None;
    for (axis, bins) in bins.iter().enumerate() {
        let Some(p) = &planes[axis] else { continue };
        let mut right_box = [Box3::EMPTY; BINS];
        let mut right_count = [0usize; BINS];
        let (mut acc, mut cnt) = (Box3::EMPTY, 0);
        for k in (1..BINS).rev() {
            acc = acc.union(bins[k].bounds);
            cnt += bins[k].exit as usize;
            right_box[k] = acc;
            right_count[k] = cnt;
        }
        let (mut acc, mut cnt) = (Box3::EMPTY, 0);
        for k in 1..BINS {
            acc = acc.union(bins[k - 1].bounds);
            cnt += bins[k - 1].enter as usize;
            let rc = right_count[k];
            if cnt == 0 || rc == 0 || cnt + rc - refs.len() > spare {
                continue;
            }
            let cost = acc.half_area() * b.config.blocks(cnt) + right_box[k].half_area() * b.config.blocks(rc);
            if best.is_none_or(|s| cost < s.cost) {
                best = Some(SpatialSplit { axis, pos: p.plane[k], cost, left: cnt, right: rc });
            }
        }
    }
    best.filter(|s| s.cost < ADVANTAGE * object_cost)
}

/// Applies `s` to the first `n` of `refs` (whose length is the subtree's capacity): the left side ends up in
/// `refs[..left]`, the right in `refs[left..left + right]`. Returns `(left, right)`.
pub(super) fn partition(b: &Builder, refs: &mut [PrimRef], n: usize, s: &SpatialSplit) -> (usize, usize) {
    let (axis, pos) = (s.axis, s.pos);
    let mut right = Vec::with_capacity(s.right);
    let mut w = 0;
    for i in 0..n {
        let r = refs[i];
        let (lo, hi) = (r.lo()[axis], r.hi()[axis]);
        // The same rules as `Planes::span_of`, which counted the sides.
        let (left, right_side) = if lo == hi {
            (hi <= pos, hi > pos)
        } else if r.splits() <= 1 {
            let c = center(lo, hi);
            (c < pos, c >= pos)
        } else {
            (lo < pos, hi > pos)
        };
        match (left, right_side) {
            (true, false) => {
                refs[w] = r;
                w += 1;
            }
            (false, _) => right.push(r),
            (true, true) => {
                let (pl, pr) = split_ref(&b.triangles[r.id() as usize], &r, axis, pos);
                refs[w] = pl;
                w += 1;
                right.push(pr);
            }
        }
    }
    debug_assert_eq!((w, right.len()), (s.left, s.right), "the partition sends references where the bins counted them");
    refs[w..w + right.len()].copy_from_slice(&right);
    (w, right.len())
}
