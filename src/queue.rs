//! Per-depth bounded ray queues, one per queued ray type of the render plan, drained deepest first.
//!
//! The render loop always takes its next batch from the deepest non-empty queue, shadow types first within a
//! depth. A batch taken from a queue at depth `d` holds at most `capacity / branching` rays, where `branching`
//! is the most children one ray sends into one queue (the plan's glossy children; 1 for Whitted scenes). Its
//! children go to the queues of depth `d + 1`, which are empty at that moment (nothing deeper is waiting), so each
//! receives at most `capacity` rays. Shadow rays have no children, and their queue is traced whenever it cannot
//! take the next light sample's rays. Rays waiting are therefore bounded by `(max_depth + 1) * queues * capacity`,
//! whatever the image size, the number of light samples or the number of glossy children.

use bumpalo::Bump;

use crate::stream::{RayRecord, RayStream, RayType};

/// The queued ray types, in the order a depth's queues are drained: shadow types first (they free their room
/// without spawning), then reflection and refraction kinds.
pub const QUEUED_TYPES: [RayType; 6] = [
    RayType::Shadow,
    RayType::AreaShadow,
    RayType::Reflection,
    RayType::GlossyReflection,
    RayType::Refraction,
    RayType::GlossyRefraction,
];

/// A bounded queue of rays of one type and one depth.
pub struct RayQueue<'a> {
    /// Rays waiting, in spawn order.
    pub rays: RayStream<'a>,
    capacity: usize,
}

impl<'a> RayQueue<'a> {
    fn new_in(capacity: usize, arena: &'a Bump) -> Self {
        RayQueue { rays: RayStream::with_capacity_in(capacity, arena), capacity }
    }

    /// Rays the queue can still take.
    pub fn remaining(&self) -> usize {
        self.capacity - self.rays.len()
    }

    /// Adds a ray.
    ///
    /// # Panics
    /// When the queue is full: the scheduler's invariant guarantees room, so a full queue is a bug, not an input
    /// problem.
    #[inline]
    pub fn push(&mut self, ray: RayRecord) {
        assert!(self.rays.len() < self.capacity, "ray queue overflow: the deepest-first invariant was broken");
        self.rays.push(ray);
    }
}

fn slot(kind: RayType) -> usize {
    match kind {
        RayType::Shadow => 0,
        RayType::AreaShadow => 1,
        RayType::Reflection => 2,
        RayType::GlossyReflection => 3,
        RayType::Refraction => 4,
        RayType::GlossyRefraction => 5,
        RayType::Primary => unreachable!("camera rays are never queued"),
    }
}

/// All queues of one tile: for each depth, one queue per type the plan queues, allocated when first used.
pub struct QueueSet<'a> {
    arena: &'a Bump,
    capacity: usize,
    kinds: [bool; 6],
    levels: bumpalo::collections::Vec<'a, [Option<RayQueue<'a>>; 6]>,
    peak: usize,
}

impl<'a> QueueSet<'a> {
    /// Queues for depths `0..=max_depth` and the types `kinds`, each holding at most `capacity` rays.
    pub fn new_in(max_depth: u32, capacity: usize, kinds: &[RayType], arena: &'a Bump) -> Self {
        let levels =
            bumpalo::collections::Vec::from_iter_in((0..=max_depth).map(|_| std::array::from_fn(|_| None)), arena);
        let mut allowed = [false; 6];
        for &k in kinds {
            allowed[slot(k)] = true;
        }
        QueueSet { arena, capacity, kinds: allowed, levels, peak: 0 }
    }

    /// The queue for `kind` rays at `depth`.
    ///
    /// # Panics
    /// When `kind` has no queue in this set: the render plan, derived from the same scene as the shading, decides
    /// what can be spawned, so such a ray is a bug.
    pub fn queue(&mut self, depth: u32, kind: RayType) -> &mut RayQueue<'a> {
        let (arena, capacity) = (self.arena, self.capacity);
        assert!(self.kinds[slot(kind)], "no {} queue: the render plan left it out", kind.name());
        self.levels[depth as usize][slot(kind)].get_or_insert_with(|| RayQueue::new_in(capacity, arena))
    }

    /// The deepest non-empty queue, shadow types first within a depth.
    pub fn deepest(&self) -> Option<(u32, RayType)> {
        self.levels.iter().enumerate().rev().find_map(|(depth, level)| {
            QUEUED_TYPES
                .into_iter()
                .zip(level)
                .find(|(_, q)| q.as_ref().is_some_and(|q| !q.rays.is_empty()))
                .map(|(kind, _)| (depth as u32, kind))
        })
    }

    /// Rays waiting in all queues.
    pub fn waiting(&self) -> usize {
        self.levels.iter().flatten().flatten().map(|q| q.rays.len()).sum()
    }

    /// Records the current number of waiting rays plus `in_hand` (the batch being processed) in the peak.
    pub fn note_in_flight(&mut self, in_hand: usize) {
        self.peak = self.peak.max(self.waiting() + in_hand);
    }

    /// The most rays that were ever in flight at once.
    pub fn peak_in_flight(&self) -> usize {
        self.peak
    }

    /// The bound the design guarantees on rays in flight with `queues` queued types per depth:
    /// `(max_depth + 1) * queues * capacity`, plus one batch in hand (at most `capacity`).
    pub fn bound(max_depth: u32, queues: usize, capacity: usize) -> usize {
        (max_depth as usize + 1) * queues * capacity + capacity
    }

    /// The largest batch taken from a queue (or generated as camera rays) when one ray sends up to `branching`
    /// children into one queue: what keeps the children of a whole batch within `capacity`.
    pub fn batch_size(capacity: usize, branching: u32) -> usize {
        (capacity / branching.max(1) as usize).max(1)
    }
}
