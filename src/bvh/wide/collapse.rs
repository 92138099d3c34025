//! Collapsing the binary SAH tree into a wide one.

use super::{ChildRef, CollapseOptions, TriBlock, WideBvh, WideNode, WideStats, BLOCK};
use crate::bvh::aabb::Aabb;
use crate::bvh::triangle::Tri;
use crate::bvh::{Bvh, Node};
use crate::simd::Arch;
use glam::Vec3;
use std::time::Instant;

/// Leaf merging: sibling leaves of a wide node are merged while the SAH estimate of their cost drops and the merged
/// leaf holds at most `MERGE_MAX` triangles (two blocks, one 8-lane test). The estimate for a leaf of box area `A`
/// and `b` blocks is `A * (LEAF_COST + b)`: a block test costs 1, visiting a leaf at all `LEAF_COST`.
///
/// (Flattening whole binary subtrees of up to 8 triangles into one leaf by the same estimate was tried too: it
/// halved the wide nodes of the conference room but doubled the triangle tests per ray and cost 10% more
/// instructions per ray, so the collapse keeps the binary tree's leaves.)
const MERGE_MAX: u32 = 2 * BLOCK as u32;
const LEAF_COST: f32 = 1.0;

/// A child of a wide node being collapsed.
enum Slot {
    /// An interior node of the binary tree.
    Node(u32),
    /// One or more binary leaves, tested as one leaf.
    Leaf { bounds: Aabb, parts: Vec<u32>, count: u32 },
}

fn aabb(n: &Node) -> Aabb {
    Aabb { min: Vec3::from_array(n.min), max: Vec3::from_array(n.max) }
}

fn leaf_cost(area: f32, count: u32) -> f32 {
    area * (LEAF_COST + count.div_ceil(BLOCK as u32) as f32)
}

/// Merges leaf slots greedily, the pair with the largest cost reduction first, while one reduces the cost.
fn merge_leaves(slots: &mut Vec<Slot>) {
    loop {
        let mut best: Option<(usize, usize, f32)> = None;
        for (i, si) in slots.iter().enumerate() {
            let Slot::Leaf { bounds: bi, count: ci, .. } = si else { continue };
            for (j, sj) in slots.iter().enumerate().skip(i + 1) {
                let Slot::Leaf { bounds: bj, count: cj, .. } = sj else { continue };
                if ci + cj > MERGE_MAX {
                    continue;
                }
                let separate = leaf_cost(bi.half_area(), *ci) + leaf_cost(bj.half_area(), *cj);
                let gain = separate - leaf_cost(bi.union(*bj).half_area(), ci + cj);
                if gain > 0.0 && best.is_none_or(|(_, _, g)| gain > g) {
                    best = Some((i, j, gain));
                }
            }
        }
        let Some((i, j, _)) = best else { return };
        let Slot::Leaf { bounds: bj, parts: pj, count: cj } = slots.remove(j) else { return };
        if let Slot::Leaf { bounds, parts, count } = &mut slots[i] {
            *bounds = bounds.union(bj);
            parts.extend(pj);
            *count += cj;
        }
    }
}

struct Collapser<'a, const N: usize> {
    bvh: &'a Bvh,
    merge: bool,
    nodes: Vec<WideNode<N>>,
    blocks: Vec<TriBlock>,
    leaves: usize,
    children: usize,
    max_depth: usize,
}

fn half_area(n: &Node) -> f32 {
    aabb(n).half_area()
}

impl<const N: usize> Collapser<'_, N> {
    /// True when binary node `i` becomes a leaf of the wide tree.
    fn is_leaf(&self, i: u32) -> bool {
        self.bvh.node(i).is_leaf()
    }

    /// The binary nodes that become the children of the wide node standing for binary node `b`: starting from
    /// `b`'s two children, the interior candidate with the largest surface area (the first of equals) is replaced
    /// by its two children until there are `N` or only leaves remain. Replacing in place keeps siblings adjacent.
    fn gather(&self, b: u32) -> Vec<u32> {
        let n = self.bvh.node(b);
        if self.is_leaf(b) {
            return vec![b];
        }
        let mut set = vec![n.index, n.index + 1];
        while set.len() < N {
            let mut pick: Option<(usize, f32)> = None;
            for (k, &c) in set.iter().enumerate() {
                if !self.is_leaf(c) {
                    let a = half_area(self.bvh.node(c));
                    if pick.is_none_or(|(_, best)| a > best) {
                        pick = Some((k, a));
                    }
                }
            }
            let Some((k, _)) = pick else { break };
            let first = self.bvh.node(set[k]).index;
            set.splice(k..=k, [first, first + 1]);
        }
        set
    }

    /// Appends the blocks of the binary leaves `parts` (as one leaf) and returns its reference.
    fn leaf(&mut self, parts: &[u32]) -> ChildRef {
        let mut tris: Vec<Tri> = Vec::new();
        for &p in parts {
            let n = self.bvh.node(p);
            let first = n.index as usize;
            tris.extend_from_slice(self.bvh.tris.get(first..first + n.count() as usize).unwrap_or(&[]));
        }
        let first_block = self.blocks.len() as u32;
        for chunk in tris.chunks(BLOCK) {
            let mut b = TriBlock { v: [[[0.0; BLOCK]; 3]; 3], id: [0; BLOCK] };
            for lane in 0..BLOCK {
                // Short blocks repeat their last triangle: same answer, so kernels need no lane mask.
                let t = &chunk[lane.min(chunk.len() - 1)];
                for (corner, v) in t.v.iter().enumerate() {
                    for (axis, &x) in v.iter().enumerate() {
                        b.v[corner][axis][lane] = x;
                    }
                }
                b.id[lane] = t.id;
            }
            self.blocks.push(b);
        }
        self.leaves += 1;
        ChildRef::leaf(first_block, tris.len() as u32)
    }

    /// Fills node `index` (already reserved) with the wide node standing for binary node `b`, then its subtree.
    ///
    /// Layout: the blocks of all leaf children are emitted first, then all interior children get consecutive
    /// indices, then each child's subtree follows. A node's children thus sit together in memory, as do its
    /// leaves' blocks.
    fn fill(&mut self, index: usize, b: u32, depth: usize) {
        let mut slots: Vec<Slot> = self
            .gather(b)
            .into_iter()
            .map(|c| {
                let n = self.bvh.node(c);
                if n.is_leaf() {
                    Slot::Leaf { bounds: aabb(n), parts: vec![c], count: n.count() }
                } else {
                    Slot::Node(c)
                }
            })
            .collect();
        if self.merge {
            merge_leaves(&mut slots);
        }
        self.children += slots.len();
        self.max_depth = self.max_depth.max(depth + 1);
        let mut interior = Vec::new();
        for (lane, slot) in slots.iter().enumerate() {
            let (bounds, r) = match slot {
                Slot::Node(c) => {
                    let child = self.nodes.len();
                    self.nodes.push(WideNode::EMPTY);
                    interior.push((child, *c));
                    (aabb(self.bvh.node(*c)), ChildRef::node(child as u32))
                }
                Slot::Leaf { bounds, parts, .. } => (*bounds, self.leaf(parts)),
            };
            let w = &mut self.nodes[index];
            for a in 0..3 {
                w.planes[a][lane] = bounds.min[a];
                w.planes[a + 3][lane] = bounds.max[a];
            }
            w.child[lane] = r;
        }
        for (child, c) in interior {
            self.fill(child, c, depth + 1);
        }
    }
}

/// The wide tree of `bvh`, with kernels on `arch`.
pub(super) fn collapse<const N: usize>(bvh: &Bvh, arch: Arch, options: &CollapseOptions) -> WideBvh<N> {
    let merge = options.merge_leaves;
    let start = Instant::now();
    let mut c =
        Collapser::<N> { bvh, merge, nodes: Vec::new(), blocks: Vec::new(), leaves: 0, children: 0, max_depth: 0 };
    if bvh.is_empty() {
        c.nodes.push(WideNode::EMPTY);
    } else {
        c.nodes.push(WideNode::EMPTY);
        c.fill(0, 0, 0);
    }
    let stats = WideStats {
        width: N,
        nodes: c.nodes.len(),
        leaves: c.leaves,
        children: c.children,
        blocks: c.blocks.len(),
        triangles: bvh.tris.len(),
        max_depth: c.max_depth,
        collapse_time: start.elapsed(),
    };
    WideBvh { nodes: c.nodes, blocks: c.blocks, scale: bvh.scale, arch, stats }
}
