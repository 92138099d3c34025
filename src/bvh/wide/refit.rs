//! Refitting a wide tree to moved vertices: the topology stays, the blocks take the new corners and every child
//! box is recomputed bottom up from them (see `bvh::refit` for why the hits stay exact).

use super::{ChildRef, WideBvh, BLOCK};
use crate::bvh::build::Box3;
use crate::bvh::refit::{box_of, scale_of, stored, RefitError};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;

impl<const N: usize> WideBvh<N> {
    /// Moves the tree's triangles to `triangles` (the list given to the binary build, with new corners) and
    /// recomputes every child box bottom up and the culling slack's scale, keeping the topology. A [`Bvh`]
    /// refits the wide tree it caches itself ([`Bvh::refit`]); this is for a wide tree collapsed by hand
    /// ([`WideBvh::from_bvh`]). Call it after [`Bvh::refit`] of the tree it was collapsed from succeeded: a
    /// triangle the build left out is not in the wide tree either.
    ///
    /// [`Bvh`]: crate::bvh::Bvh
    /// [`Bvh::refit`]: crate::bvh::Bvh::refit
    ///
    /// # Errors
    /// [`RefitError::TriangleCount`] if a leaf names a triangle past the end of `triangles` (the tree is then
    /// unchanged).
    pub fn refit(&mut self, triangles: &[[Vec3; 3]]) -> Result<(), RefitError> {
        let last = self.blocks.iter().flat_map(|b| b.id).max();
        if let Some(last) = last.filter(|&l| l as usize >= triangles.len()) {
            return Err(RefitError::TriangleCount { expected: last as usize + 1, found: triangles.len() });
        }
        self.refit_stored(triangles);
        Ok(())
    }

    /// [`WideBvh::refit`] for triangles known to cover every id of the tree.
    pub(crate) fn refit_stored(&mut self, triangles: &[[Vec3; 3]]) {
        self.blocks.par_iter_mut().for_each(|b| {
            for lane in 0..BLOCK {
                let t = stored(&triangles[b.id[lane] as usize], b.id[lane]);
                for (corner, v) in t.v.iter().enumerate() {
                    for (axis, &x) in v.iter().enumerate() {
                        b.v[corner][axis][lane] = x;
                    }
                }
            }
        });
        // Children before parents: a node's interior children always come after it (the collapse appends them).
        for i in (0..self.nodes.len()).rev() {
            for lane in 0..N {
                let c = self.nodes[i].child[lane];
                if c == ChildRef::EMPTY {
                    continue;
                }
                let b = if c.is_leaf() {
                    let (first, count) = (c.index() as usize, c.count() as usize);
                    let blocks = &self.blocks[first..first + count.div_ceil(BLOCK)];
                    box_of((0..count).map(|j| blocks[j / BLOCK].tri(j % BLOCK)))
                } else {
                    self.node_box(c.index() as usize)
                };
                let w = &mut self.nodes[i];
                for a in 0..3 {
                    w.planes[a][lane] = b.lo[a];
                    w.planes[a + 3][lane] = b.hi[a];
                }
            }
        }
        self.scale = scale_of(&self.node_box(0));
    }

    /// The union of node `i`'s child boxes.
    fn node_box(&self, i: usize) -> Box3 {
        let p = &self.nodes[i].planes;
        (0..N).fold(Box3::EMPTY, |b, lane| Box3 {
            lo: b.lo.min(Vec3A::new(p[0][lane], p[1][lane], p[2][lane])),
            hi: b.hi.max(Vec3A::new(p[3][lane], p[4][lane], p[5][lane])),
        })
    }
}
