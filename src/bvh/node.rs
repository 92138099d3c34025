//! The compact BVH node and the cache-line pairs siblings are stored in.

/// One BVH node: **32 bytes**, `#[repr(C)]`.
///
/// | bytes | field | meaning |
/// |---|---|---|
/// | 0..12 | `min` | lower corner of the bounding box |
/// | 12..24 | `max` | upper corner |
/// | 24..28 | `index` | interior: index of the first child (its sibling follows it); leaf: first triangle |
/// | 28..32 | `meta` | bits 0..2: split axis (interior); bits 2..32: triangle count, 0 for an interior node |
///
/// Siblings are adjacent and start at an even index, and pairs are 64-byte aligned: testing both children of a
/// node touches one cache line. The root is node 0; node 1 is an unused slot.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Lower corner of the bounding box.
    pub min: [f32; 3],
    /// Upper corner of the bounding box.
    pub max: [f32; 3],
    /// Interior node: index of the first child; leaf: index of the first triangle in leaf order.
    pub index: u32,
    /// Packed `count << 2 | axis`: a leaf's triangle count (0 marks an interior node) and an interior node's split
    /// axis (0 = x, 1 = y, 2 = z).
    pub meta: u32,
}

const _: () = assert!(size_of::<Node>() == 32);

impl Node {
    /// A node whose box contains nothing: what the unused slot beside the root holds.
    pub(crate) const EMPTY: Node = Node { min: [f32::INFINITY; 3], max: [f32::NEG_INFINITY; 3], index: 0, meta: 0 };

    /// A leaf over triangles `first..first + count` in leaf order (`count >= 1`).
    pub(crate) fn leaf(min: [f32; 3], max: [f32; 3], first: u32, count: u32) -> Node {
        debug_assert!((1..(1 << 30)).contains(&count));
        Node { min, max, index: first, meta: count << 2 }
    }

    /// An interior node whose children are `first_child` and `first_child + 1`, split along `axis`.
    pub(crate) fn interior(min: [f32; 3], max: [f32; 3], first_child: u32, axis: u32) -> Node {
        Node { min, max, index: first_child, meta: axis & 3 }
    }

    /// True for a leaf.
    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.meta >> 2 != 0
    }

    /// A leaf's triangle count; 0 for an interior node.
    #[inline(always)]
    pub fn count(&self) -> u32 {
        self.meta >> 2
    }

    /// An interior node's split axis (0 = x, 1 = y, 2 = z).
    #[inline(always)]
    pub fn axis(&self) -> usize {
        (self.meta & 3) as usize
    }
}

/// Two sibling nodes, aligned so that a pair is exactly one 64-byte cache line: a traversal step that tests both
/// children touches one line. The root sits alone in pair 0 (its sibling slot is [`Node::EMPTY`]).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct NodePair(pub(crate) [Node; 2]);

const _: () = assert!(size_of::<NodePair>() == 64);
