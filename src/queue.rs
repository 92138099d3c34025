//! Per-depth bounded ray queues, one per secondary ray type, drained deepest first.
//!
//! The render loop always takes its next batch from the deepest non-empty queue. A batch of at most `capacity`
//! rays at depth `d` spawns reflection and refraction rays into depth `d + 1`, whose queues are empty at that
//! moment (nothing deeper is waiting), so each receives at most `capacity` rays. Shadow rays have no children; their
//! queue is traced whenever it cannot take another light's worth. Rays waiting are therefore bounded by
//! `(max_depth + 1) * 3 * capacity`, whatever the image size.

use bumpalo::Bump;

use crate::stream::{RayRecord, RayStream, RayType};

/// The secondary ray types that have queues.
pub const QUEUED_TYPES: [RayType; 3] = [RayType::Shadow, RayType::Reflection, RayType::Refraction];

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

/// All queues of one tile: for each depth, one queue per type in [`QUEUED_TYPES`], allocated when first used.
pub struct QueueSet<'a> {
    arena: &'a Bump,
    capacity: usize,
    levels: bumpalo::collections::Vec<'a, [Option<RayQueue<'a>>; 3]>,
    peak: usize,
}

fn slot(kind: RayType) -> usize {
    match kind {
        RayType::Shadow => 0,
        RayType::Reflection => 1,
        RayType::Refraction => 2,
        RayType::Primary => unreachable!("camera rays are never queued"),
    }
}

impl<'a> QueueSet<'a> {
    /// Queues for depths `0..=max_depth`, each holding at most `capacity` rays.
    pub fn new_in(max_depth: u32, capacity: usize, arena: &'a Bump) -> Self {
        let levels = bumpalo::collections::Vec::from_iter_in((0..=max_depth).map(|_| [None, None, None]), arena);
        QueueSet { arena, capacity, levels, peak: 0 }
    }

    /// The queue for `kind` rays at `depth`.
    pub fn queue(&mut self, depth: u32, kind: RayType) -> &mut RayQueue<'a> {
        let (arena, capacity) = (self.arena, self.capacity);
        self.levels[depth as usize][slot(kind)].get_or_insert_with(|| RayQueue::new_in(capacity, arena))
    }

    /// The deepest non-empty queue, shadow rays first within a depth (they free their room without spawning).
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

    /// The bound the design guarantees on rays in flight: `(max_depth + 1) * 3 * capacity`, plus one batch in hand.
    pub fn bound(max_depth: u32, capacity: usize) -> usize {
        (max_depth as usize + 1) * 3 * capacity + capacity
    }
}
