//! Collapsing the binary SAH tree into a wide one.

use super::{ChildRef, TriBlock, WideBvh, WideNode, WideStats, BLOCK};
use crate::bvh::aabb::Aabb;
use crate::bvh::triangle::Tri;
use crate::bvh::{Bvh, Node};
use crate::simd::Arch;
use glam::Vec3;
use std::time::Instant;

struct Collapser<'a, const N: usize> {
    bvh: &'a Bvh,
    nodes: Vec<WideNode<N>>,
    blocks: Vec<TriBlock>,
    leaves: usize,
    children: usize,
    max_depth: usize,
}

fn half_area(n: &Node) -> f32 {
    Aabb { min: Vec3::from_array(n.min), max: Vec3::from_array(n.max) }.half_area()
}

impl<const N: usize> Collapser<'_, N> {
    /// The binary nodes that become the children of the wide node standing for binary node `b`: starting from
    /// `b`'s two children, the interior candidate with the largest surface area (the first of equals) is replaced
    /// by its two children until there are `N` or only leaves remain. Replacing in place keeps siblings adjacent.
    fn gather(&self, b: u32) -> Vec<u32> {
        let n = self.bvh.node(b);
        if n.is_leaf() {
            return vec![b];
        }
        let mut set = vec![n.index, n.index + 1];
        while set.len() < N {
            let mut pick: Option<(usize, f32)> = None;
            for (k, &c) in set.iter().enumerate() {
                let cn = self.bvh.node(c);
                if !cn.is_leaf() {
                    let a = half_area(cn);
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

    /// Appends the blocks of binary leaf `n` and returns its reference.
    fn leaf(&mut self, n: &Node) -> ChildRef {
        let first = n.index as usize;
        let tris: &[Tri] = self.bvh.tris.get(first..first + n.count() as usize).unwrap_or(&[]);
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

    /// Emits the wide node standing for binary node `b` (and its subtree) and returns its index.
    fn node(&mut self, b: u32, depth: usize) -> u32 {
        let set = self.gather(b);
        let index = self.nodes.len();
        self.nodes.push(WideNode::EMPTY);
        self.children += set.len();
        self.max_depth = self.max_depth.max(depth + 1);
        for (lane, &c) in set.iter().enumerate() {
            let cn = *self.bvh.node(c);
            let r = if cn.is_leaf() { self.leaf(&cn) } else { ChildRef::node(self.node(c, depth + 1)) };
            let w = &mut self.nodes[index];
            for a in 0..3 {
                w.planes[a][lane] = cn.min[a];
                w.planes[a + 3][lane] = cn.max[a];
            }
            w.child[lane] = r;
        }
        index as u32
    }
}

/// The wide tree of `bvh`, with kernels on `arch`.
pub(super) fn collapse<const N: usize>(bvh: &Bvh, arch: Arch) -> WideBvh<N> {
    let start = Instant::now();
    let mut c = Collapser::<N> { bvh, nodes: Vec::new(), blocks: Vec::new(), leaves: 0, children: 0, max_depth: 0 };
    if bvh.is_empty() {
        c.nodes.push(WideNode::EMPTY);
    } else {
        c.node(0, 0);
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
