//! Refitting a built tree to moved vertices, and the update that chooses between refit and rebuild.
//!
//! A refit keeps the topology (which triangles sit in which leaf, which nodes are siblings) and recomputes, bottom
//! up, every box from the triangles' new corners; it rewrites the triangles the leaves store (and the wide tree's
//! blocks) and the coordinate scale the culling slack is sized by ([`RayPre::new`](super::triangle::RayPre::new)).
//! It is linear in the tree's size and makes no decision, so it is several times cheaper than a build; but the
//! topology was chosen for the old positions, and as the geometry moves the boxes grow and overlap, and tracing
//! slows down. [`Bvh::update`] measures that through the SAH cost and rebuilds past a threshold (docs/refit.md).
//!
//! # Why hits stay exact
//!
//! Every box is recomputed as the union of the boxes of the triangles below it, as the build computes it (the same
//! single-precision `min`/`max`, which are exact), so every box contains its triangles and the conservative
//! traversal finds every hit brute force finds. Refitting an undeformed tree gives the built tree back, box for
//! box and bit for bit (tested), except for a tree with spatial splits (below).
//!
//! - **Spatial splits** ([`BuildQuality::High`]): a leaf of such a tree may hold a box around only part of a
//!   triangle, clipped at a split plane. After a deformation the clip says nothing about where that part went, so a
//!   refit bounds every reference by its whole triangle. That is conservative (the triangle test never looks at the
//!   box), but it gives back the overlap the splits removed, so a refit high-quality tree costs more than its build
//!   from the first frame on; the update's SAH ratio sees it like any other loss of quality.
//! - **Triangles that become degenerate** (zero area or a non-finite corner, [`is_degenerate`]) stay in their leaf
//!   but are stored with NaN corners, which every triangle test rejects (a NaN corner makes `t` NaN), and add
//!   nothing to any box: brute force skips them, and so does every kernel.
//! - **Triangles degenerate at the build** are not in the tree at all. When one becomes valid, no leaf holds it,
//!   so [`Bvh::refit`] refuses ([`RefitError::Revived`]) and [`Bvh::update`] rebuilds.

use super::build::{Box3, COST_TRAVERSAL};
use super::triangle::Tri;
use super::{is_degenerate, BuildQuality, Bvh};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Why [`Bvh::refit`] could not refit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RefitError {
    /// The triangle list's length differs from the build's: a refit keeps the triangles, only their corners move.
    #[error("{found} triangles given to refit a BVH built over {expected}")]
    TriangleCount {
        /// Triangles the tree was built over.
        expected: usize,
        /// Triangles given.
        found: usize,
    },
    /// A triangle the build left out as degenerate is valid now, and no leaf holds it: the tree must be rebuilt.
    #[error("triangle {triangle} was degenerate when the BVH was built and is not any more: it needs a rebuild")]
    Revived {
        /// The first such triangle.
        triangle: u32,
    },
}

impl From<RefitError> for crate::Error {
    fn from(e: RefitError) -> Self {
        crate::Error::Setting(e.to_string())
    }
}

/// What a refit made.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefitStats {
    /// SAH cost of the refit tree, leaves counted per triangle ([`BuildStats::sah_cost`](super::BuildStats)).
    pub sah_cost: f32,
    /// SAH cost of the refit tree, leaves counted per block of four ([`BuildStats::sah_block_cost`](super::BuildStats)).
    pub sah_block_cost: f32,
    /// Triangles in the tree that are degenerate now, and so stored as never hit.
    pub dormant: usize,
    /// Wall-clock time of the refit (of the wide tree too, when it had been collapsed).
    pub time: Duration,
}

impl RefitStats {
    /// The SAH cost in the leaf units `quality` builds for: per triangle for [`BuildQuality::Fast`], per block of
    /// four for the others.
    pub fn sah_for(&self, quality: BuildQuality) -> f32 {
        sah_for(quality, self.sah_cost, self.sah_block_cost)
    }
}

/// `per_triangle` or `per_block`, whichever `quality`'s SAH minimises.
fn sah_for(quality: BuildQuality, per_triangle: f32, per_block: f32) -> f32 {
    match quality {
        BuildQuality::Fast => per_triangle,
        BuildQuality::Medium | BuildQuality::High => per_block,
    }
}

/// When [`Bvh::update`] rebuilds instead of refitting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdatePolicy {
    /// Rebuild when the refit tree's SAH cost exceeds this many times the cost of the tree at its last build (in
    /// the leaf units of its quality, [`RefitStats::sah_for`]). `f32::INFINITY` always refits (unless a triangle
    /// revives); `0.0` always rebuilds.
    pub max_sah_ratio: f32,
}

impl UpdatePolicy {
    /// The default threshold: the break-even measured in docs/refit.md (a deforming bunny and a cloth sweeping
    /// through the conference room).
    pub const DEFAULT_MAX_SAH_RATIO: f32 = 1.25;

    /// Always refit (rebuild only when a triangle revives).
    pub const REFIT: UpdatePolicy = UpdatePolicy { max_sah_ratio: f32::INFINITY };

    /// Always rebuild.
    pub const REBUILD: UpdatePolicy = UpdatePolicy { max_sah_ratio: 0.0 };
}

impl Default for UpdatePolicy {
    fn default() -> Self {
        UpdatePolicy { max_sah_ratio: Self::DEFAULT_MAX_SAH_RATIO }
    }
}

/// What [`Bvh::update`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateAction {
    /// Refit: same topology, new boxes.
    Refit,
    /// Rebuilt from scratch, for the reason given.
    Rebuild(RebuildReason),
}

/// Why [`Bvh::update`] rebuilt.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RebuildReason {
    /// The refit tree's SAH ratio passed [`UpdatePolicy::max_sah_ratio`].
    Degraded,
    /// A triangle degenerate at the last build is valid now ([`RefitError::Revived`]).
    Revived {
        /// The first such triangle.
        triangle: u32,
    },
}

/// What [`Bvh::update`] did and what it cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateReport {
    /// Refit or rebuild, and why.
    pub action: UpdateAction,
    /// Time spent refitting (also when the refit was then thrown away for a rebuild; zero when a triangle revived).
    pub refit_time: Duration,
    /// Time spent rebuilding (binary build, and the wide collapse when the wide tree was in use); zero for a refit.
    pub rebuild_time: Duration,
    /// SAH cost of the refit tree over the cost at the last build, in the quality's leaf units (also when it was
    /// then rebuilt; `NaN` when a triangle revived and no refit was possible).
    pub sah_ratio: f32,
    /// SAH cost of the tree the update leaves, in the quality's leaf units.
    pub sah_cost: f32,
}

impl UpdateReport {
    /// True when the update rebuilt the tree.
    pub fn rebuilt(&self) -> bool {
        matches!(self.action, UpdateAction::Rebuild(_))
    }
}

/// A triangle as a refit tree stores it: its corners, or NaN corners (never hit, in no box) while degenerate.
#[inline]
pub(super) fn stored(t: &[Vec3; 3], id: u32) -> Tri {
    if is_degenerate(t) {
        Tri { v: [[f32::NAN; 3]; 3], id }
    } else {
        Tri::new(t, id)
    }
}

/// The box of the stored triangles `tris`, in order, as the build computes a leaf's (dormant ones skipped).
#[inline]
pub(super) fn box_of(tris: impl Iterator<Item = Tri>) -> Box3 {
    let mut b = Box3::EMPTY;
    for t in tris {
        if t.v[0][0].is_nan() {
            continue;
        }
        let (a, c, d) = (Vec3A::from_array(t.v[0]), Vec3A::from_array(t.v[1]), Vec3A::from_array(t.v[2]));
        b.lo = b.lo.min(a.min(c).min(d));
        b.hi = b.hi.max(a.max(c).max(d));
    }
    b
}

/// The culling slack's coordinate scale of a tree whose root box is `root`: its largest coordinate magnitude, as
/// the build computes it (0 for an empty box).
pub(super) fn scale_of(root: &Box3) -> f32 {
    if root.is_empty() {
        0.0
    } else {
        root.lo.abs().max(root.hi.abs()).max_element()
    }
}

impl Bvh {
    /// Moves the tree's triangles to `triangles` (the same list, in the same order, as given to the build, with new
    /// corners) and recomputes every box bottom up, the coordinate scale of the culling slack, and the wide tree if
    /// it has been collapsed ([`Bvh::wide`]). The topology stays; so does [`Bvh::stats`], which describes the
    /// build. Every kernel then returns brute force's answer on the new triangles, bit for bit. See the module docs
    /// of `bvh::refit` for spatial splits and degenerate triangles.
    ///
    /// # Errors
    /// [`RefitError::TriangleCount`] if `triangles` has another length than the build's list;
    /// [`RefitError::Revived`] if a triangle left out of the tree as degenerate is valid now (rebuild instead,
    /// or call [`Bvh::update`], which does). The tree is unchanged on error.
    ///
    /// # Example
    /// ```
    /// use glam::Vec3;
    /// use raystream::bvh::Bvh;
    /// use raystream::ray::Ray;
    ///
    /// let mut tris = vec![[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]];
    /// let mut bvh = Bvh::build(&tris);
    /// let ray = Ray { origin: Vec3::new(0.0, 0.0, 5.0), direction: -Vec3::Z, tnear: 0.0, tfar: f32::INFINITY };
    /// assert_eq!(bvh.intersect(&ray).t, 5.0);
    /// for v in &mut tris[0] {
    ///     v.z -= 2.0; // the triangle moves away from the camera
    /// }
    /// bvh.refit(&tris)?;
    /// assert_eq!(bvh.intersect(&ray).t, 7.0);
    /// # Ok::<(), raystream::bvh::RefitError>(())
    /// ```
    pub fn refit(&mut self, triangles: &[[Vec3; 3]]) -> Result<RefitStats, RefitError> {
        let start = Instant::now();
        if triangles.len() != self.stats.triangles {
            return Err(RefitError::TriangleCount { expected: self.stats.triangles, found: triangles.len() });
        }
        if let Some(&triangle) = self.dropped.iter().find(|&&i| !is_degenerate(&triangles[i as usize])) {
            return Err(RefitError::Revived { triangle });
        }
        self.tris.par_iter_mut().for_each(|t| *t = stored(&triangles[t.id as usize], t.id));
        let dormant = self.tris.par_iter().filter(|t| t.v[0][0].is_nan()).count();
        let mut sums = SahSums::default();
        if !self.tris.is_empty() {
            let tris = &self.tris;
            // Leaves first, in parallel: each reads only its own triangles.
            self.pairs.par_iter_mut().for_each(|pair| {
                for n in pair.0.iter_mut().filter(|n| n.is_leaf()) {
                    let first = n.index as usize;
                    let b = box_of(tris[first..first + n.count() as usize].iter().copied());
                    (n.min, n.max) = (b.lo.to_array(), b.hi.to_array());
                }
            });
            // Then interior nodes, children before parents: a node's children sit in a later pair than it does
            // (the build emits pairs depth first), so a backward sweep over the pairs meets them first.
            for p in (0..self.pairs.len()).rev() {
                // Pair 0 holds the root and the unused slot beside it.
                let slots = if p == 0 { 1 } else { 2 };
                for s in 0..slots {
                    let n = self.pairs[p].0[s];
                    let b = Box3 { lo: Vec3A::from_array(n.min), hi: Vec3A::from_array(n.max) };
                    if n.is_leaf() {
                        sums.leaf(b.half_area() as f64, n.count() as usize);
                        continue;
                    }
                    let [l, r] = self.pairs[n.index as usize >> 1].0;
                    let lo = Vec3A::from_array(l.min).min(Vec3A::from_array(r.min));
                    let hi = Vec3A::from_array(l.max).max(Vec3A::from_array(r.max));
                    let node = &mut self.pairs[p].0[s];
                    (node.min, node.max) = (lo.to_array(), hi.to_array());
                    sums.interior(Box3 { lo, hi }.half_area() as f64);
                }
            }
        }
        let root = self.node(0);
        let root = Box3 { lo: Vec3A::from_array(root.min), hi: Vec3A::from_array(root.max) };
        self.scale = if self.tris.is_empty() { 0.0 } else { scale_of(&root) };
        if let Some(w) = self.wide.get_mut() {
            w.refit_stored(triangles);
        }
        let (sah_cost, sah_block_cost) =
            if self.tris.is_empty() { (0.0, 0.0) } else { sums.costs(root.half_area() as f64) };
        Ok(RefitStats { sah_cost, sah_block_cost, dormant, time: start.elapsed() })
    }

    /// Moves the tree to `triangles` (as [`Bvh::refit`]) and then keeps the refit, or rebuilds at the tree's
    /// quality when `policy` says the refit tree has lost too much (its SAH cost over the cost at the last build,
    /// [`UpdatePolicy::max_sah_ratio`]) or when a triangle degenerate at the last build is valid now. The SIMD path
    /// stays; the wide tree is refit or collapsed again when it was in use. Either way every kernel then returns
    /// brute force's answer on `triangles`.
    ///
    /// # Errors
    /// [`RefitError::TriangleCount`] if `triangles` has another length than the build's list (the tree is then
    /// unchanged).
    ///
    /// # Example
    /// ```
    /// use glam::Vec3;
    /// use raystream::bvh::{Bvh, UpdatePolicy};
    ///
    /// // A strip of triangles that folds up frame by frame.
    /// let strip = |fold: f32| -> Vec<[Vec3; 3]> {
    ///     (0..64)
    ///         .map(|i| {
    ///             let x = i as f32 * 0.1;
    ///             let z = (x * fold).sin();
    ///             [Vec3::new(x, 0.0, z), Vec3::new(x + 0.1, 0.0, z), Vec3::new(x, 1.0, z)]
    ///         })
    ///         .collect()
    /// };
    /// let mut bvh = Bvh::build(&strip(0.0));
    /// for frame in 1..10 {
    ///     let report = bvh.update(&strip(frame as f32 * 0.5), UpdatePolicy::default())?;
    ///     println!("frame {frame}: {:?}, SAH ratio {:.2}", report.action, report.sah_ratio);
    /// }
    /// # Ok::<(), raystream::bvh::RefitError>(())
    /// ```
    pub fn update(&mut self, triangles: &[[Vec3; 3]], policy: UpdatePolicy) -> Result<UpdateReport, RefitError> {
        let quality = self.stats.quality;
        let built = sah_for(quality, self.stats.sah_cost, self.stats.sah_block_cost);
        let (reason, refit_time, sah_ratio) = match self.refit(triangles) {
            Ok(r) => {
                let now = r.sah_for(quality);
                let ratio = if built > 0.0 {
                    now / built
                } else if now > 0.0 {
                    f32::INFINITY
                } else {
                    1.0
                };
                // `!(ratio <= max)` so a NaN cost rebuilds.
                if ratio <= policy.max_sah_ratio {
                    let report = UpdateReport {
                        action: UpdateAction::Refit,
                        refit_time: r.time,
                        rebuild_time: Duration::ZERO,
                        sah_ratio: ratio,
                        sah_cost: now,
                    };
                    return Ok(report);
                }
                (RebuildReason::Degraded, r.time, ratio)
            }
            Err(RefitError::Revived { triangle }) => (RebuildReason::Revived { triangle }, Duration::ZERO, f32::NAN),
            Err(e) => return Err(e),
        };
        let start = Instant::now();
        self.rebuild(triangles);
        let report = UpdateReport {
            action: UpdateAction::Rebuild(reason),
            refit_time,
            rebuild_time: start.elapsed(),
            sah_ratio,
            sah_cost: sah_for(quality, self.stats.sah_cost, self.stats.sah_block_cost),
        };
        Ok(report)
    }

    /// Rebuilds over `triangles` at this tree's quality, keeping its SIMD path, and collapses the wide tree again
    /// when it was in use.
    pub fn rebuild(&mut self, triangles: &[[Vec3; 3]]) {
        let had_wide = self.wide.get().is_some();
        let (arch, quality) = (self.arch, self.stats.quality);
        *self = Bvh::build_with(triangles, quality);
        self.arch = arch;
        if had_wide {
            self.wide();
        }
    }

    /// The SAH cost of the tree as it is now (after refits too): per triangle and per block of four, as
    /// [`BuildStats::sah_cost`](super::BuildStats) and [`BuildStats::sah_block_cost`](super::BuildStats) define them.
    pub fn sah_costs(&self) -> (f32, f32) {
        if self.tris.is_empty() {
            return (0.0, 0.0);
        }
        let mut sums = SahSums::default();
        let area = |n: &super::Node| Box3 { lo: Vec3A::from_array(n.min), hi: Vec3A::from_array(n.max) }.half_area();
        for (p, pair) in self.pairs.iter().enumerate() {
            for n in pair.0.iter().take(if p == 0 { 1 } else { 2 }) {
                if n.is_leaf() {
                    sums.leaf(area(n) as f64, n.count() as usize);
                } else {
                    sums.interior(area(n) as f64);
                }
            }
        }
        sums.costs(area(self.node(0)) as f64)
    }
}

/// The sums of half areas the SAH cost is made of (see [`BuildStats`](super::BuildStats)).
#[derive(Default)]
struct SahSums {
    interior: f64,
    leaf_tris: f64,
    leaf_blocks: f64,
}

impl SahSums {
    fn interior(&mut self, area: f64) {
        self.interior += area;
    }

    fn leaf(&mut self, area: f64, count: usize) {
        self.leaf_tris += area * count as f64;
        self.leaf_blocks += area * count.div_ceil(4) as f64;
    }

    /// Per triangle and per block, normalised by the root's half area (0 for a root without area).
    fn costs(&self, root_area: f64) -> (f32, f32) {
        let norm = if root_area > 0.0 { 1.0 / root_area } else { 0.0 };
        let t = COST_TRAVERSAL as f64 * self.interior;
        (((t + self.leaf_tris) * norm) as f32, ((t + self.leaf_blocks) * norm) as f32)
    }
}
