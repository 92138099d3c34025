//! Binned SAH build, parallel over subtrees, deterministic whatever the thread count.
//!
//! Determinism: every decision is a function of the primitives a subtree holds, and the parallel reductions
//! (bounds, bin counts) are exact (float min/max and integer sums do not depend on the order of evaluation), so
//! the tree is the same on 1 or 64 threads. The partition is sequential within a node.

use super::aabb::Aabb;
use super::node::{Node, NodePair};
use super::triangle::Tri;
use super::{is_degenerate, BuildStats, MAX_DEPTH};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

/// Most SAH bins per axis (large nodes); small nodes use fewer, see [`bin_count`].
const BINS: usize = 32;
/// Largest leaf; larger sets are always split.
const MAX_LEAF: usize = 8;
/// SAH cost of a traversal step (testing the two children's boxes), relative to one triangle test.
const COST_TRAVERSAL: f32 = 1.0;
/// Subtrees smaller than this are built on the current thread.
const PARALLEL_SUBTREE: usize = 4096;
/// Nodes with more primitives than this bin and bound in parallel.
const PARALLEL_REDUCE: usize = 1 << 16;
/// Chunk of primitives one task bins during a parallel reduction.
const REDUCE_CHUNK: usize = 1 << 14;

/// What the build produces, before `Bvh` wraps it.
pub(crate) struct Built {
    pub(crate) pairs: Vec<NodePair>,
    pub(crate) tris: Vec<Tri>,
    pub(crate) scale: f32,
    pub(crate) stats: BuildStats,
}

/// Per-primitive data the build works on.
struct Prims {
    bounds: Vec<Aabb>,
    centroids: Vec<Vec3>,
}

enum BuildNode {
    Leaf { bounds: Aabb, start: u32, count: u32 },
    Interior { bounds: Aabb, axis: u32, children: Box<[BuildNode; 2]> },
}

impl BuildNode {
    fn bounds(&self) -> Aabb {
        match self {
            BuildNode::Leaf { bounds, .. } | BuildNode::Interior { bounds, .. } => *bounds,
        }
    }
}

/// Bounds of the primitives and of their centroids.
#[derive(Clone, Copy)]
struct Extent {
    bounds: Aabb,
    centroids: Aabb,
}

impl Extent {
    const EMPTY: Extent = Extent { bounds: Aabb::EMPTY, centroids: Aabb::EMPTY };

    fn merge(self, o: Extent) -> Extent {
        Extent { bounds: self.bounds.union(o.bounds), centroids: self.centroids.union(o.centroids) }
    }
}

#[derive(Clone, Copy)]
struct Bin {
    bounds: Aabb,
    count: u32,
}

type Bins = [[Bin; BINS]; 3];

const EMPTY_BINS: Bins = [[Bin { bounds: Aabb::EMPTY, count: 0 }; BINS]; 3];

fn merge_bins(mut a: Bins, b: Bins) -> Bins {
    for (aa, ba) in a.iter_mut().zip(b.iter()) {
        for (x, y) in aa.iter_mut().zip(ba.iter()) {
            x.bounds = x.bounds.union(y.bounds);
            x.count += y.count;
        }
    }
    a
}

/// Maps a centroid coordinate to its bin. The partition calls the same function, so the sides it makes are
/// exactly the ones the SAH costed.
#[inline]
fn bin_of(c: f32, min: f32, scale: f32, bins: usize) -> usize {
    (((c - min) * scale) as usize).min(bins - 1)
}

/// Bins for a node of `n` primitives: the sweep over bins costs as much as binning a few dozen primitives, and
/// near the leaves finer bins barely change the split.
fn bin_count(n: usize) -> usize {
    if n <= 64 {
        8
    } else if n <= 1024 {
        16
    } else {
        BINS
    }
}

/// `floor(log2(n)) + 1`: the number of levels halving takes to reach one primitive.
fn levels(n: usize) -> usize {
    (usize::BITS - n.leading_zeros()) as usize
}

struct Builder<'a> {
    prims: &'a Prims,
}

impl Builder<'_> {
    fn extent(&self, idx: &[u32]) -> Extent {
        let one = |acc: Extent, &i: &u32| {
            let i = i as usize;
            let mut c = acc.centroids;
            c.grow(self.prims.centroids[i]);
            Extent { bounds: acc.bounds.union(self.prims.bounds[i]), centroids: c }
        };
        if idx.len() >= PARALLEL_REDUCE {
            idx.par_chunks(REDUCE_CHUNK)
                .map(|ch| ch.iter().fold(Extent::EMPTY, one))
                .reduce(|| Extent::EMPTY, Extent::merge)
        } else {
            idx.iter().fold(Extent::EMPTY, one)
        }
    }

    fn bins(&self, idx: &[u32], cmin: Vec3, scale: Vec3, nb: usize) -> Bins {
        // Bins are 2.7 kB: filled in place, never passed by value per primitive.
        let fill = |idx: &[u32]| {
            let mut bins = EMPTY_BINS;
            for &i in idx {
                let i = i as usize;
                let c = self.prims.centroids[i];
                let b = self.prims.bounds[i];
                for (a, bins) in bins.iter_mut().enumerate() {
                    let bin = &mut bins[bin_of(c[a], cmin[a], scale[a], nb)];
                    bin.bounds = bin.bounds.union(b);
                    bin.count += 1;
                }
            }
            bins
        };
        if idx.len() >= PARALLEL_REDUCE {
            idx.par_chunks(REDUCE_CHUNK).map(fill).reduce(|| EMPTY_BINS, merge_bins)
        } else {
            fill(idx)
        }
    }

    /// Builds the subtree over `idx`, which starts at `offset` in the global primitive order.
    fn build(&self, idx: &mut [u32], offset: usize, depth: usize) -> BuildNode {
        let n = idx.len();
        let ext = self.extent(idx);
        let leaf = BuildNode::Leaf { bounds: ext.bounds, start: offset as u32, count: n as u32 };
        if n <= 1 {
            return leaf;
        }
        // Close to the depth limit the SAH could keep peeling off single primitives; median splits halve the
        // count, so from here the subtree stays within MAX_DEPTH and the traversal stacks cannot overflow.
        let forced_median = depth + levels(n) >= MAX_DEPTH;
        let (axis, mid) = match (!forced_median).then(|| self.sah_split(idx, &ext)).flatten() {
            Some((axis, split_bin, cost)) => {
                if n <= MAX_LEAF && cost >= n as f32 {
                    return leaf;
                }
                let cmin = ext.centroids.min[axis];
                let nb = bin_count(n);
                let scale = bin_scale(&ext, axis, nb);
                let mid =
                    partition(idx, |i| bin_of(self.prims.centroids[i as usize][axis], cmin, scale, nb) < split_bin);
                (axis, mid)
            }
            None => {
                if n <= MAX_LEAF {
                    return leaf;
                }
                // All centroids coincide (or the depth limit is near): split the set in half by a total order.
                let d = ext.centroids.max - ext.centroids.min;
                let axis = if d.x >= d.y && d.x >= d.z {
                    0
                } else if d.y >= d.z {
                    1
                } else {
                    2
                };
                let c = &self.prims.centroids;
                idx.select_nth_unstable_by(n / 2, |&a, &b| {
                    c[a as usize][axis].total_cmp(&c[b as usize][axis]).then(a.cmp(&b))
                });
                (axis, n / 2)
            }
        };
        let (left, right) = idx.split_at_mut(mid);
        let (l, r) = if n >= PARALLEL_SUBTREE {
            rayon::join(|| self.build(left, offset, depth + 1), || self.build(right, offset + mid, depth + 1))
        } else {
            (self.build(left, offset, depth + 1), self.build(right, offset + mid, depth + 1))
        };
        BuildNode::Interior { bounds: ext.bounds, axis: axis as u32, children: Box::new([l, r]) }
    }

    /// The best binned SAH split: (axis, first bin of the right side, cost in triangle tests), or `None` when the
    /// centroids cannot be separated.
    fn sah_split(&self, idx: &[u32], ext: &Extent) -> Option<(usize, usize, f32)> {
        let d = ext.centroids.max - ext.centroids.min;
        if !(d.x > 0.0 || d.y > 0.0 || d.z > 0.0) {
            return None;
        }
        let nb = bin_count(idx.len());
        let scale = Vec3::new(bin_scale(ext, 0, nb), bin_scale(ext, 1, nb), bin_scale(ext, 2, nb));
        let bins = self.bins(idx, ext.centroids.min, scale, nb);
        let parent_area = ext.bounds.half_area();
        let mut best: Option<(usize, usize, f32)> = None;
        for (axis, bins) in bins.iter().enumerate() {
            if d[axis] <= 0.0 {
                continue;
            }
            // Sweep from the right to know each suffix's area and count, then from the left.
            let mut right_area = [0.0f32; BINS];
            let mut right_count = [0u32; BINS];
            let mut acc = Aabb::EMPTY;
            let mut cnt = 0;
            for k in (1..nb).rev() {
                acc = acc.union(bins[k].bounds);
                cnt += bins[k].count;
                right_area[k] = acc.half_area();
                right_count[k] = cnt;
            }
            let mut acc = Aabb::EMPTY;
            let mut cnt = 0;
            for k in 1..nb {
                acc = acc.union(bins[k - 1].bounds);
                cnt += bins[k - 1].count;
                if cnt == 0 || right_count[k] == 0 {
                    continue;
                }
                let cost = acc.half_area() * cnt as f32 + right_area[k] * right_count[k] as f32;
                // Strict comparison: the first best split in (axis, bin) order wins, deterministically.
                if best.is_none_or(|b| cost < b.2) {
                    best = Some((axis, k, cost));
                }
            }
        }
        best.map(|(a, k, cost)| {
            let cost = if parent_area > 0.0 { COST_TRAVERSAL + cost / parent_area } else { COST_TRAVERSAL };
            (a, k, cost)
        })
    }
}

/// Bins per unit of centroid extent along `axis` (0 when the extent is empty).
fn bin_scale(ext: &Extent, axis: usize, bins: usize) -> f32 {
    let d = ext.centroids.max[axis] - ext.centroids.min[axis];
    if d > 0.0 {
        // Slightly under `bins` so the largest centroid lands in the last bin, not past it.
        bins as f32 * (1.0 - 1e-6) / d
    } else {
        0.0
    }
}

/// Moves the elements satisfying `left` to the front and returns their count (Hoare; sequential, deterministic).
fn partition(idx: &mut [u32], left: impl Fn(u32) -> bool) -> usize {
    let (mut i, mut j) = (0, idx.len());
    loop {
        while i < j && left(idx[i]) {
            i += 1;
        }
        while i < j && !left(idx[j - 1]) {
            j -= 1;
        }
        if i >= j {
            return i;
        }
        idx.swap(i, j - 1);
        i += 1;
        j -= 1;
    }
}

fn to_arrays(b: &Aabb) -> ([f32; 3], [f32; 3]) {
    (b.min.to_array(), b.max.to_array())
}

struct Flattener {
    pairs: Vec<NodePair>,
    leaves: usize,
    max_depth: usize,
}

impl Flattener {
    fn set(&mut self, slot: usize, node: Node) {
        self.pairs[slot >> 1].0[slot & 1] = node;
    }

    fn flatten(&mut self, node: &BuildNode, slot: usize, depth: usize) {
        self.max_depth = self.max_depth.max(depth);
        match node {
            BuildNode::Leaf { bounds, start, count } => {
                let (min, max) = to_arrays(bounds);
                self.leaves += 1;
                self.set(slot, Node::leaf(min, max, *start, *count));
            }
            BuildNode::Interior { bounds, axis, children } => {
                let (min, max) = to_arrays(bounds);
                let first = 2 * self.pairs.len();
                self.pairs.push(NodePair([Node::EMPTY; 2]));
                self.set(slot, Node::interior(min, max, first as u32, *axis));
                self.flatten(&children[0], first, depth + 1);
                self.flatten(&children[1], first + 1, depth + 1);
            }
        }
    }
}

pub(crate) fn build(triangles: &[[Vec3; 3]]) -> Built {
    let start = Instant::now();
    let valid: Vec<u32> =
        (0..triangles.len() as u32).into_par_iter().filter(|&i| !is_degenerate(&triangles[i as usize])).collect();
    let degenerate = triangles.len() - valid.len();
    let prims = Prims {
        bounds: valid.par_iter().map(|&i| Aabb::of_triangle(&triangles[i as usize])).collect(),
        centroids: valid
            .par_iter()
            .map(|&i| {
                let t = &triangles[i as usize];
                // The box centre, not the vertex mean: it bins long slivers by where their bounds are.
                let b = Aabb::of_triangle(t);
                (b.min + b.max) * 0.5
            })
            .collect(),
    };
    let mut idx: Vec<u32> = (0..valid.len() as u32).collect();
    let mut fl = Flattener { pairs: vec![NodePair([Node::EMPTY; 2])], leaves: 0, max_depth: 0 };
    let mut scale = 0.0f32;
    if !valid.is_empty() {
        let root = Builder { prims: &prims }.build(&mut idx, 0, 0);
        let b = root.bounds();
        scale = b.min.abs().max(b.max.abs()).max_element();
        fl.flatten(&root, 0, 0);
        // Dropping a deep boxed tree recursively is fine: its depth is bounded by MAX_DEPTH.
        drop(root);
    }
    let tris: Vec<Tri> = idx
        .par_iter()
        .map(|&k| {
            let id = valid[k as usize];
            Tri::new(&triangles[id as usize], id)
        })
        .collect();
    let nodes = if valid.is_empty() { 0 } else { 2 * fl.pairs.len() - 1 };
    let stats = BuildStats {
        triangles: triangles.len(),
        degenerate,
        nodes,
        leaves: fl.leaves,
        max_depth: fl.max_depth,
        build_time: start.elapsed(),
    };
    Built { pairs: fl.pairs, tris, scale, stats }
}
