//! Binned SAH build, parallel over subtrees, deterministic whatever the thread count; optional spatial splits
//! (see [`super::spatial`]).
//!
//! # Determinism
//!
//! Every decision is a function of the references a subtree holds, and the parallel reductions (bounds, bin
//! counts) are exact (float min/max and integer sums do not depend on the order of evaluation), so the tree is the
//! same on 1 or 64 threads. Partitions are sequential within a node, and every subtree writes its nodes and
//! references into slices fixed before it starts, whichever thread builds it.
//!
//! # Memory
//!
//! The build works on [`PrimRef`]s (a reference's box and triangle, 32 bytes) partitioned in place, so binning
//! reads memory in order. A subtree whose references may grow to `cap` (spatial splits duplicate references) owns
//! `cap` reference slots and `cap - 1` node pairs (a tree over `cap` leaves has `cap - 1` interior nodes, each
//! owning the pair of its children), so no node is ever allocated on its own; [`emit`] then copies the used pairs
//! into depth-first order and the references into leaf order.

use super::node::{Node, NodePair};
use super::spatial::{self, SpatialSplit};
use super::triangle::Tri;
use super::{is_degenerate, BuildQuality, BuildStats, MAX_DEPTH};
use glam::{BVec4A, Vec3, Vec3A, Vec4};
use rayon::prelude::*;
use std::time::Instant;

/// Most SAH bins per axis for object splits (large nodes); small nodes use fewer, see [`bin_count`].
const BINS: usize = 32;
/// Largest leaf; larger sets are always split. Two blocks of four: what the wide kernels test in one 8-lane step.
const MAX_LEAF: usize = 8;
/// SAH cost of a traversal step (testing the two children's boxes), relative to one triangle (or block) test.
pub(super) const COST_TRAVERSAL: f32 = 1.0;
/// Subtrees smaller than this are built on the current thread.
const PARALLEL_SUBTREE: usize = 4096;
/// Nodes with more references than this bin in parallel.
pub(super) const PARALLEL_REDUCE: usize = 1 << 16;
/// Chunk of references one task bins during a parallel reduction.
pub(super) const REDUCE_CHUNK: usize = 1 << 14;

/// What each [`BuildQuality`] sets.
#[derive(Clone, Copy, Debug)]
pub(super) struct Config {
    /// log2 of the number of triangles the SAH counts as one leaf test: 0 counts every triangle, 2 counts blocks
    /// of four (the wide leaves' [`BLOCK`](super::wide) layout: three triangles cost what four do).
    pub(super) log_block: u32,
    /// Spatial splits, and the most references per triangle they may make (`None`: object splits only).
    pub(super) spatial: Option<f32>,
}

impl Config {
    pub(super) fn of(quality: BuildQuality) -> Config {
        match quality {
            BuildQuality::Fast => Config { log_block: 0, spatial: None },
            BuildQuality::Medium => Config { log_block: 2, spatial: None },
            BuildQuality::High => Config { log_block: 2, spatial: Some(spatial::MAX_REPLICATION) },
        }
    }

    /// Leaf tests for `n` triangles: `n` rounded up to whole blocks, in blocks.
    #[inline]
    pub(super) fn blocks(&self, n: usize) -> f32 {
        ((n + (1 << self.log_block) - 1) >> self.log_block) as f32
    }
}

/// What the build produces, before `Bvh` wraps it.
pub(crate) struct Built {
    pub(crate) pairs: Vec<NodePair>,
    pub(crate) tris: Vec<Tri>,
    pub(crate) scale: f32,
    pub(crate) stats: BuildStats,
    /// The triangles left out as degenerate, in increasing order: a refit must rebuild if one becomes valid.
    pub(crate) dropped: Vec<u32>,
}

/// A box with SIMD corners (the fourth lane is 0 and never read).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Box3 {
    pub(super) lo: Vec3A,
    pub(super) hi: Vec3A,
}

impl Box3 {
    /// Contains nothing: growing it needs no special case.
    pub(super) const EMPTY: Box3 = Box3 { lo: Vec3A::INFINITY, hi: Vec3A::NEG_INFINITY };

    #[inline(always)]
    pub(super) fn union(self, o: Box3) -> Box3 {
        Box3 { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }

    #[inline(always)]
    pub(super) fn intersect(self, o: Box3) -> Box3 {
        Box3 { lo: self.lo.max(o.lo), hi: self.hi.min(o.hi) }
    }

    #[inline(always)]
    pub(super) fn grow(&mut self, p: Vec3A) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }

    /// True when some axis is inverted (`lo > hi`): the box contains nothing.
    #[inline(always)]
    pub(super) fn is_empty(&self) -> bool {
        self.lo.cmpgt(self.hi).any()
    }

    /// Half the surface area, what the SAH compares; 0 for an empty box.
    #[inline(always)]
    pub(super) fn half_area(&self) -> f32 {
        let d = self.hi - self.lo;
        if d.cmplt(Vec3A::ZERO).any() {
            return 0.0;
        }
        d.x * d.y + d.y * d.z + d.z * d.x
    }

    fn to_node_corners(self) -> ([f32; 3], [f32; 3]) {
        (self.lo.to_array(), self.hi.to_array())
    }
}

/// A reference to a triangle during the build: the box of the part of the triangle it stands for (the whole
/// triangle, or after spatial splits a clipped piece) and the triangle's index in the caller's list.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(super) struct PrimRef {
    /// Lower corner; the fourth lane holds the triangle index's bits (never used as a number, see [`PrimRef::lo`]).
    lo: Vec4,
    /// Upper corner; the fourth lane holds how many more times spatial splits may cut this reference (a small
    /// whole number, 0 without spatial splits).
    hi: Vec4,
}

/// Selects the x, y, z lanes of a [`PrimRef`] corner.
const XYZ: BVec4A = BVec4A::new(true, true, true, false);

impl PrimRef {
    #[inline(always)]
    pub(super) fn new(b: Box3, id: u32, splits: u32) -> PrimRef {
        PrimRef { lo: b.lo.extend(f32::from_bits(id)), hi: b.hi.extend(splits as f32) }
    }

    /// How many more times spatial splits may cut this reference.
    #[inline(always)]
    pub(super) fn splits(&self) -> u32 {
        self.hi.w as u32
    }

    /// The lower corner, with the index's lane cleared so that no arithmetic ever sees it (as a float it would be
    /// a denormal, which costs microcode assists). The upper corner's fourth lane, a small whole number, is
    /// harmless: every use of these vectors reads only x, y and z.
    #[inline(always)]
    pub(super) fn lo(&self) -> Vec3A {
        Vec3A::from_vec4(Vec4::select(XYZ, self.lo, Vec4::ZERO))
    }

    #[inline(always)]
    pub(super) fn hi(&self) -> Vec3A {
        Vec3A::from_vec4(self.hi)
    }

    #[inline(always)]
    pub(super) fn bounds(&self) -> Box3 {
        Box3 { lo: self.lo(), hi: self.hi() }
    }

    /// The triangle's index in the caller's list.
    #[inline(always)]
    pub(super) fn id(&self) -> u32 {
        self.lo.w.to_bits()
    }

    /// Twice the box centre: what object splits bin (the factor 2 is folded into the bin scale).
    #[inline(always)]
    fn center2(&self) -> Vec3A {
        self.lo() + self.hi()
    }
}

/// Bounds of a set of references and of their doubled centres.
#[derive(Clone, Copy, Debug)]
pub(super) struct Extent {
    pub(super) bounds: Box3,
    pub(super) centers: Box3,
}

impl Extent {
    pub(super) const EMPTY: Extent = Extent { bounds: Box3::EMPTY, centers: Box3::EMPTY };

    #[inline(always)]
    fn grow(&mut self, r: &PrimRef) {
        let (lo, hi) = (r.lo(), r.hi());
        self.bounds.lo = self.bounds.lo.min(lo);
        self.bounds.hi = self.bounds.hi.max(hi);
        self.centers.grow(lo + hi);
    }

    fn merge(self, o: Extent) -> Extent {
        Extent { bounds: self.bounds.union(o.bounds), centers: self.centers.union(o.centers) }
    }

    /// The extent of `refs`, in parallel for large sets (exact whatever the split into chunks).
    pub(super) fn of(refs: &[PrimRef]) -> Extent {
        let fold = |refs: &[PrimRef]| {
            let mut e = Extent::EMPTY;
            for r in refs {
                e.grow(r);
            }
            e
        };
        if refs.len() >= PARALLEL_REDUCE {
            refs.par_chunks(REDUCE_CHUNK).map(fold).reduce(|| Extent::EMPTY, Extent::merge)
        } else {
            fold(refs)
        }
    }
}

/// One object-split bin per axis: the bounds of the references whose centre falls in it, and their count.
#[derive(Clone, Copy)]
struct Bin {
    bounds: Box3,
    count: u32,
}

impl Bin {
    const EMPTY: Bin = Bin { bounds: Box3::EMPTY, count: 0 };
}

/// The bins of the three axes, `NB` per axis, on the stack and sized by the node: a node near the leaves clears 8
/// bins per axis, not 32. (Allocating and clearing 32 per axis for each of the conference room's 125k nodes was
/// 18% of the fast build's instructions, callgrind: 1.60 G before, 1.32 G after.)
type Bins<const NB: usize> = [[Bin; NB]; 3];

fn merge_bins<const NB: usize>(mut a: Bins<NB>, b: Bins<NB>) -> Bins<NB> {
    for (aa, ba) in a.iter_mut().zip(b.iter()) {
        for (x, y) in aa.iter_mut().zip(ba.iter()) {
            x.bounds = x.bounds.union(y.bounds);
            x.count += y.count;
        }
    }
    a
}

/// Bins for a node of `n` references: the sweep over bins costs as much as binning a few dozen references, and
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

/// `floor(log2(n)) + 1`: the number of levels halving takes to reach one reference.
fn levels(n: usize) -> usize {
    (usize::BITS - n.leading_zeros()) as usize
}

/// How a node's doubled centres map to object-split bins: `bin = min((c - min) * scale, bins - 1)` per axis. The
/// partition calls the same arithmetic (IEEE operations lane by lane, so SIMD and scalar agree), so the sides it
/// makes are exactly the ones the SAH costed.
#[derive(Clone, Copy)]
struct BinMap {
    min: Vec3A,
    scale: Vec3A,
    bins: usize,
}

impl BinMap {
    fn new(centers: &Box3, bins: usize) -> BinMap {
        let d = centers.hi - centers.lo;
        // Slightly under `bins` so the largest centre lands in the last bin, not past it.
        let k = Vec3A::splat(bins as f32 * (1.0 - 1e-6));
        let scale = Vec3A::select(d.cmpgt(Vec3A::ZERO), k / d, Vec3A::ZERO);
        BinMap { min: centers.lo, scale, bins }
    }

    /// Clamped as floats, in one vector step, then truncated through `i32`: what `(x as usize).min(last)` gives,
    /// without the long saturating float-to-`u64` sequence per lane (13% of the object binning's time).
    #[inline(always)]
    fn of(&self, c: Vec3A) -> [usize; 3] {
        let b = ((c - self.min) * self.scale).clamp(Vec3A::ZERO, Vec3A::splat((self.bins - 1) as f32));
        [b.x as i32 as usize, b.y as i32 as usize, b.z as i32 as usize]
    }

    #[inline(always)]
    fn of_axis(&self, c: Vec3A, axis: usize) -> usize {
        ((c[axis] - self.min[axis]) * self.scale[axis]).clamp(0.0, (self.bins - 1) as f32) as i32 as usize
    }
}

/// A chosen split of a node's references.
pub(super) enum Split {
    /// By centre bin along `axis`: bins `< bin` go left.
    Object {
        axis: usize,
        bin: usize,
        map_min: Vec3A,
        map_scale: Vec3A,
        bins: usize,
        cost: f32,
        left: Box3,
        right: Box3,
    },
    /// By a plane, references crossing it split in two (see [`super::spatial`]).
    Spatial(SpatialSplit),
}

pub(super) struct Builder<'a> {
    pub(super) config: Config,
    /// The caller's triangles, which spatial splits clip.
    pub(super) triangles: &'a [[Vec3; 3]],
    /// Half area of the root box.
    root_area: f32,
}

impl Builder<'_> {
    fn bins<const NB: usize>(&self, refs: &[PrimRef], map: &BinMap) -> Bins<NB> {
        let fill = |refs: &[PrimRef]| {
            let mut bins = [[Bin::EMPTY; NB]; 3];
            for r in refs {
                let b = r.bounds();
                let k = map.of(b.lo + b.hi);
                for (axis, bins) in bins.iter_mut().enumerate() {
                    let bin = &mut bins[k[axis]];
                    bin.bounds = bin.bounds.union(b);
                    bin.count += 1;
                }
            }
            bins
        };
        if refs.len() >= PARALLEL_REDUCE {
            refs.par_chunks(REDUCE_CHUNK).map(fill).reduce(|| [[Bin::EMPTY; NB]; 3], merge_bins)
        } else {
            fill(refs)
        }
    }

    /// The best binned object split, or `None` when the centres cannot be separated. Its cost is the SAH of the
    /// children: the sum of their half areas times their leaf tests ([`Config::blocks`]).
    fn object_split(&self, refs: &[PrimRef], ext: &Extent) -> Option<Split> {
        let d = ext.centers.hi - ext.centers.lo;
        if !d.cmpgt(Vec3A::ZERO).any() {
            return None;
        }
        match bin_count(refs.len()) {
            8 => self.object_split_in::<8>(refs, ext),
            16 => self.object_split_in::<16>(refs, ext),
            _ => self.object_split_in::<BINS>(refs, ext),
        }
    }

    /// [`Builder::object_split`] with `NB` bins per axis.
    fn object_split_in<const NB: usize>(&self, refs: &[PrimRef], ext: &Extent) -> Option<Split> {
        let d = ext.centers.hi - ext.centers.lo;
        let map = BinMap::new(&ext.centers, NB);
        let bins = self.bins::<NB>(refs, &map);
        // (axis, bin, cost, left, right)
        let mut best: Option<(usize, usize, f32, Box3, Box3)> = None;
        for (axis, bins) in bins.iter().enumerate() {
            if d[axis] <= 0.0 {
                continue;
            }
            // Sweep from the right to know each suffix's box and count, then from the left.
            let mut right_box = [Box3::EMPTY; NB];
            let mut right_count = [0usize; NB];
            let mut acc = Box3::EMPTY;
            let mut cnt = 0;
            for k in (1..NB).rev() {
                acc = acc.union(bins[k].bounds);
                cnt += bins[k].count as usize;
                right_box[k] = acc;
                right_count[k] = cnt;
            }
            let mut acc = Box3::EMPTY;
            let mut cnt = 0;
            for k in 1..NB {
                acc = acc.union(bins[k - 1].bounds);
                cnt += bins[k - 1].count as usize;
                if cnt == 0 || right_count[k] == 0 {
                    continue;
                }
                let cost = acc.half_area() * self.config.blocks(cnt)
                    + right_box[k].half_area() * self.config.blocks(right_count[k]);
                // Strict comparison: the first best split in (axis, bin) order wins, deterministically.
                if best.is_none_or(|b| cost < b.2) {
                    best = Some((axis, k, cost, acc, right_box[k]));
                }
            }
        }
        best.map(|(axis, bin, cost, left, right)| Split::Object {
            axis,
            bin,
            map_min: map.min,
            map_scale: map.scale,
            bins: NB,
            cost,
            left,
            right,
        })
    }

    /// Builds the subtree over `refs[..n]`, which starts at `offset` in the global reference order. The subtree
    /// may use all of `refs` (its capacity, for references spatial splits add) and all of `pairs` (`refs.len() -
    /// 1` node pairs, from global pair index `pair_base`). Returns the subtree's root node.
    #[allow(clippy::too_many_arguments)] // one recursive step's whole state; bundling it would only rename it
    fn build(
        &self,
        refs: &mut [PrimRef],
        n: usize,
        ext: &Extent,
        offset: usize,
        pairs: &mut [NodePair],
        pair_base: usize,
        depth: usize,
    ) -> Node {
        let (lo, hi) = ext.bounds.to_node_corners();
        let leaf = Node::leaf(lo, hi, offset as u32, n as u32);
        if n <= 1 {
            return leaf;
        }
        let area = ext.bounds.half_area();
        // Close to the depth limit the SAH could keep peeling off single references; median splits halve the
        // count, so from here the subtree stays within MAX_DEPTH and the traversal stacks cannot overflow.
        let forced_median = depth + levels(n) >= MAX_DEPTH;
        let mut split = if forced_median { None } else { self.object_split(&refs[..n], ext) };
        if self.config.spatial.is_some() && !forced_median {
            if let Some(s) = spatial::try_split(self, &refs[..n], refs.len() - n, ext, split.as_ref(), self.root_area) {
                split = Some(Split::Spatial(s));
            }
        }
        let cost = match &split {
            Some(Split::Object { cost, .. }) => COST_TRAVERSAL * area + cost,
            Some(Split::Spatial(s)) => COST_TRAVERSAL * area + s.cost,
            None => f32::INFINITY,
        };
        if n <= MAX_LEAF && (split.is_none() || area * self.config.blocks(n) <= cost) {
            return leaf;
        }
        let (axis, nl, nr, el, er) = match split {
            Some(Split::Object { axis, bin, map_min, map_scale, bins, .. }) => {
                let map = BinMap { min: map_min, scale: map_scale, bins };
                let (mid, el, er) = partition(&mut refs[..n], |r| map.of_axis(r.center2(), axis) < bin);
                (axis, mid, n - mid, el, er)
            }
            Some(Split::Spatial(s)) => {
                let (nl, nr) = spatial::partition(self, refs, n, &s);
                let (el, er) = (Extent::of(&refs[..nl]), Extent::of(&refs[nl..nl + nr]));
                (s.axis, nl, nr, el, er)
            }
            None => {
                // All centres coincide (or the depth limit is near): split the set in half by a total order.
                let d = ext.centers.hi - ext.centers.lo;
                let axis = if d.x >= d.y && d.x >= d.z {
                    0
                } else if d.y >= d.z {
                    1
                } else {
                    2
                };
                refs[..n].select_nth_unstable_by(n / 2, |a, b| {
                    a.center2()[axis].total_cmp(&b.center2()[axis]).then(a.id().cmp(&b.id()))
                });
                (axis, n / 2, n - n / 2, Extent::of(&refs[..n / 2]), Extent::of(&refs[n / 2..n]))
            }
        };
        // Share the spare reference slots between the children by their counts, and move the right child's
        // references up to make room for the left child's share (only as many as the share: the order within a
        // child does not matter).
        let spare = refs.len() - nl - nr;
        let may_split =
            |e: &Extent| self.config.spatial.is_some() && spatial::may_split(e.bounds.half_area(), self.root_area);
        // A child that can take no spatial split gets no spare slots (sparing the copy that would make room).
        let spare_l = match (may_split(&el), may_split(&er)) {
            (true, true) => (spare as u64 * nl as u64 / (nl + nr) as u64) as usize,
            (true, false) => spare,
            (false, _) => 0,
        };
        if spare_l > 0 {
            let k = spare_l.min(nr);
            refs.copy_within(nl..nl + k, nl + spare_l + nr - k);
        }
        let cap_l = nl + spare_l;
        let (refs_l, refs_r) = refs.split_at_mut(cap_l);
        let (own, rest) = pairs.split_at_mut(1);
        let (pairs_l, pairs_r) = rest.split_at_mut(cap_l - 1);
        let (base_l, base_r) = (pair_base + 1, pair_base + cap_l);
        let (l, r) = if n >= PARALLEL_SUBTREE {
            rayon::join(
                || self.build(refs_l, nl, &el, offset, pairs_l, base_l, depth + 1),
                || self.build(refs_r, nr, &er, offset + cap_l, pairs_r, base_r, depth + 1),
            )
        } else {
            (
                self.build(refs_l, nl, &el, offset, pairs_l, base_l, depth + 1),
                self.build(refs_r, nr, &er, offset + cap_l, pairs_r, base_r, depth + 1),
            )
        };
        own[0] = NodePair([l, r]);
        Node::interior(lo, hi, 2 * pair_base as u32, axis as u32)
    }
}

/// Moves the references satisfying `left` to the front (Hoare; sequential, deterministic) and returns their count
/// with the extents of both sides, gathered on the way.
fn partition(refs: &mut [PrimRef], left: impl Fn(&PrimRef) -> bool) -> (usize, Extent, Extent) {
    let (mut el, mut er) = (Extent::EMPTY, Extent::EMPTY);
    let (mut i, mut j) = (0, refs.len());
    loop {
        while i < j && left(&refs[i]) {
            el.grow(&refs[i]);
            i += 1;
        }
        while i < j && !left(&refs[j - 1]) {
            er.grow(&refs[j - 1]);
            j -= 1;
        }
        if i >= j {
            return (i, el, er);
        }
        refs.swap(i, j - 1);
        el.grow(&refs[i]);
        er.grow(&refs[j - 1]);
        i += 1;
        j -= 1;
    }
}

/// Walks the built tree from the root, copying the pairs in use into depth-first order and the references into
/// leaf order, and sums up what [`BuildStats`] reports.
struct Emitter<'a> {
    from: &'a [NodePair],
    refs: &'a [PrimRef],
    pairs: Vec<NodePair>,
    order: Vec<u32>,
    leaves: usize,
    max_depth: usize,
    /// Sums of half area: over interior nodes, over leaves times their triangles, times their blocks of four.
    interior_area: f64,
    leaf_area_tris: f64,
    leaf_area_blocks: f64,
}

impl Emitter<'_> {
    /// Copies `node` (at depth `depth`) into slot `slot` of the new pairs.
    fn emit(&mut self, node: Node, slot: usize, depth: usize) {
        self.max_depth = self.max_depth.max(depth);
        let area = Box3 { lo: Vec3A::from_array(node.min), hi: Vec3A::from_array(node.max) }.half_area() as f64;
        if node.is_leaf() {
            let (first, count) = (node.index as usize, node.count() as usize);
            let new_first = self.order.len() as u32;
            self.order.extend(self.refs[first..first + count].iter().map(PrimRef::id));
            self.leaves += 1;
            self.leaf_area_tris += area * count as f64;
            self.leaf_area_blocks += area * count.div_ceil(4) as f64;
            self.pairs[slot >> 1].0[slot & 1] = Node { index: new_first, ..node };
        } else {
            self.interior_area += area;
            let [l, r] = self.from[node.index as usize >> 1].0;
            let first = 2 * self.pairs.len();
            self.pairs.push(NodePair([Node::EMPTY; 2]));
            self.pairs[slot >> 1].0[slot & 1] = Node { index: first as u32, ..node };
            self.emit(l, first, depth + 1);
            self.emit(r, first + 1, depth + 1);
        }
    }
}

pub(crate) fn build(triangles: &[[Vec3; 3]], quality: BuildQuality) -> Built {
    let start = Instant::now();
    let config = Config::of(quality);
    let mut refs: Vec<PrimRef> = (0..triangles.len() as u32)
        .into_par_iter()
        .filter(|&i| !is_degenerate(&triangles[i as usize]))
        .map(|i| {
            let t = &triangles[i as usize];
            let (a, b, c) = (Vec3A::from(t[0]), Vec3A::from(t[1]), Vec3A::from(t[2]));
            PrimRef::new(Box3 { lo: a.min(b).min(c), hi: a.max(b).max(c) }, i, 0)
        })
        .collect();
    if config.spatial.is_some() {
        spatial::set_split_budgets(&mut refs);
    }
    let n = refs.len();
    let degenerate = triangles.len() - n;
    // Spatial splits may add references up to the budget: the slots are there from the start.
    let cap = match config.spatial {
        Some(max) if n > 0 => ((n as f64 * max as f64) as usize).max(n),
        _ => n,
    };
    refs.resize(cap, PrimRef::new(Box3::EMPTY, 0, 0));
    // Pair slots as the subtrees own them (see the module docs); pair 0 is unused, the root's children are pair 1.
    let mut built = if n > 0 { vec![NodePair([Node::EMPTY; 2]); cap] } else { Vec::new() };
    let mut e = Emitter {
        from: &[],
        refs: &[],
        pairs: vec![NodePair([Node::EMPTY; 2])],
        order: Vec::with_capacity(cap),
        leaves: 0,
        max_depth: 0,
        interior_area: 0.0,
        leaf_area_tris: 0.0,
        leaf_area_blocks: 0.0,
    };
    let mut scale = 0.0f32;
    let mut root_area = 0.0f64;
    if n > 0 {
        let ext = Extent::of(&refs[..n]);
        let b = ext.bounds;
        scale = b.lo.abs().max(b.hi.abs()).max_element();
        root_area = b.half_area() as f64;
        let builder = Builder { config, triangles, root_area: b.half_area() };
        let root = builder.build(&mut refs, n, &ext, 0, &mut built[1..], 1, 0);
        e.from = &built;
        e.refs = &refs;
        e.emit(root, 0, 0);
    }
    let Emitter { pairs, order, leaves, max_depth, interior_area, leaf_area_tris, leaf_area_blocks, .. } = e;
    let tris: Vec<Tri> = order.par_iter().map(|&id| Tri::new(&triangles[id as usize], id)).collect();
    let nodes = if n == 0 { 0 } else { 2 * pairs.len() - 1 };
    // A flat root (all triangles in one plane, say) has no area to normalise by; its cost is then left at 0.
    let norm = if root_area > 0.0 { 1.0 / root_area } else { 0.0 };
    let stats = BuildStats {
        triangles: triangles.len(),
        degenerate,
        references: tris.len(),
        nodes,
        leaves,
        max_depth,
        sah_cost: ((COST_TRAVERSAL as f64 * interior_area + leaf_area_tris) * norm) as f32,
        sah_block_cost: ((COST_TRAVERSAL as f64 * interior_area + leaf_area_blocks) * norm) as f32,
        quality,
        build_time: start.elapsed(),
    };
    let dropped = if degenerate == 0 {
        Vec::new()
    } else {
        (0..triangles.len() as u32).into_par_iter().filter(|&i| is_degenerate(&triangles[i as usize])).collect()
    };
    Built { pairs, tris, scale, stats, dropped }
}
