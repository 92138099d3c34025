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

use crate::stream::{RayAppender, RayRecord, RayStream, RayType};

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

    /// Appends up to `room` rays (at most what the queue can still take) through [`RayStream::append_with`]:
    /// the queue's check is made once for the whole batch, and each ray costs one check and a store per column.
    ///
    /// # Panics
    /// When `fill` pushes more rays than the queue can take: as for [`RayQueue::push`], a bug, not an input
    /// problem.
    #[inline]
    pub fn append_with<R>(&mut self, room: usize, fill: impl FnOnce(&mut RayAppender<'_>) -> R) -> R {
        let room = room.min(self.remaining());
        self.rays.append_with(room, fill)
    }

    /// Moves the last `count` rays (or all, if fewer) into `batch`, which is cleared first, keeping their order:
    /// [`RayStream::pop_batch_into`]. When the batch takes every ray and has room for a whole queue, the two
    /// streams trade storage instead of copying the rays column by column: the queue keeps the batch's old
    /// (cleared) columns. The render loop's batches are built that large, and a queue at depth `d + 1` usually
    /// holds no more than one batch, so most batches cost no copy.
    pub fn pop_batch_into(&mut self, count: usize, batch: &mut RayStream<'a>) {
        if self.rays.len() <= count && batch.capacity() >= self.capacity {
            std::mem::swap(&mut self.rays, batch);
            self.rays.clear();
        } else {
            self.rays.pop_batch_into(count, batch);
        }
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
///
/// Only the plan's types have places: a Whitted scene's depth holds its shadow, reflection and refraction queues
/// and no empty area-shadow or glossy ones. Finding the deepest queue and counting the rays in flight (once per
/// batch) therefore look at no queue of an effect the scene does not use, and, from a bound on the deepest
/// non-empty depth, at no depth above the rays in flight: with `max_depth = 50` and rays at depth 3, three
/// levels, not fifty-one.
pub struct QueueSet<'a> {
    arena: &'a Bump,
    capacity: usize,
    /// The plan's queued types in drain order (a prefix of [`QUEUED_TYPES`] filtered by the plan).
    order: [RayType; 6],
    /// How many of `order` are in use: the queues per depth.
    per_depth: usize,
    /// `place[slot(kind)]`: where `kind` is in `order`, if the plan queues it.
    place: [Option<u8>; 6],
    /// The queues, depth after depth, `per_depth` each.
    queues: bumpalo::collections::Vec<'a, Option<RayQueue<'a>>>,
    /// No queue deeper than this holds a ray: raised by [`QueueSet::queue`] (the only way rays get in), lowered
    /// by [`QueueSet::deepest`] to the depth it finds.
    deepest_bound: usize,
    peak: usize,
}

impl<'a> QueueSet<'a> {
    /// Queues for depths `0..=max_depth` and the types `kinds`, each holding at most `capacity` rays.
    pub fn new_in(max_depth: u32, capacity: usize, kinds: &[RayType], arena: &'a Bump) -> Self {
        let mut order = [RayType::Shadow; 6];
        let mut place = [None; 6];
        let mut per_depth = 0;
        for kind in QUEUED_TYPES.into_iter().filter(|k| kinds.contains(k)) {
            order[per_depth] = kind;
            place[slot(kind)] = Some(per_depth as u8);
            per_depth += 1;
        }
        let slots = (max_depth as usize + 1) * per_depth;
        let queues = bumpalo::collections::Vec::from_iter_in((0..slots).map(|_| None), arena);
        QueueSet { arena, capacity, order, per_depth, place, queues, deepest_bound: 0, peak: 0 }
    }

    /// True when the set has a queue for `kind` rays.
    #[inline]
    pub fn has(&self, kind: RayType) -> bool {
        kind != RayType::Primary && self.place[slot(kind)].is_some()
    }

    /// The queue for `kind` rays at `depth`.
    ///
    /// # Panics
    /// When `kind` has no queue in this set: the render plan, derived from the same scene as the shading, decides
    /// what can be spawned, so such a ray is a bug.
    pub fn queue(&mut self, depth: u32, kind: RayType) -> &mut RayQueue<'a> {
        let (arena, capacity) = (self.arena, self.capacity);
        let Some(place) = self.place[slot(kind)] else {
            panic!("no {} queue: the render plan left it out", kind.name());
        };
        self.deepest_bound = self.deepest_bound.max(depth as usize);
        self.queues[depth as usize * self.per_depth + place as usize]
            .get_or_insert_with(|| RayQueue::new_in(capacity, arena))
    }

    /// The queues of depths `0..=deepest_bound`, depth after depth: all that can hold rays.
    fn live_queues(&self) -> &[Option<RayQueue<'a>>] {
        let end = ((self.deepest_bound + 1) * self.per_depth).min(self.queues.len());
        &self.queues[..end]
    }

    /// The deepest non-empty queue, shadow types first within a depth.
    pub fn deepest(&mut self) -> Option<(u32, RayType)> {
        let non_empty = |q: &Option<RayQueue<'_>>| q.as_ref().is_some_and(|q| !q.rays.is_empty());
        // Within a depth the first non-empty queue in drain order wins, so search backwards for the last
        // non-empty queue, then take its depth's first.
        let Some(last) = self.live_queues().iter().rposition(non_empty) else {
            self.deepest_bound = 0;
            return None;
        };
        let depth = last / self.per_depth;
        self.deepest_bound = depth;
        let level = &self.queues[depth * self.per_depth..last + 1];
        let first = level.iter().position(non_empty).expect("the level holds the non-empty queue `last`");
        Some((depth as u32, self.order[first]))
    }

    /// Rays waiting in all queues.
    pub fn waiting(&self) -> usize {
        self.live_queues().iter().flatten().map(|q| q.rays.len()).sum()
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

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::rng::PathKey;
    use crate::stream::MediumStack;

    fn ray(depth: u16, kind: RayType, pixel: u32) -> RayRecord {
        RayRecord {
            origin: Vec3::ZERO,
            direction: Vec3::X,
            tnear: 0.0,
            tfar: f32::INFINITY,
            weight: Vec3::ONE,
            pixel,
            sample: 0,
            depth,
            kind,
            medium: MediumStack::VACUUM,
            run: 0,
            key: PathKey::ROOT,
            lobe_pdf: 0.0,
            time: 0.0,
        }
    }

    #[test]
    fn only_the_plans_types_have_queues() {
        let arena = Bump::new();
        let queues = QueueSet::new_in(4, 8, &[RayType::Refraction, RayType::Shadow], &arena);
        let has: Vec<_> = QUEUED_TYPES.into_iter().filter(|&k| queues.has(k)).collect();
        assert_eq!(has, [RayType::Shadow, RayType::Refraction]);
        assert!(!queues.has(RayType::Primary));
    }

    /// Taking a batch gives the same rays in the same order whether the streams trade storage (the batch takes
    /// every ray and has room for a queue) or the rays are copied (a larger queue, or a smaller batch stream), and
    /// leaves the queue holding the rest, ready for more.
    #[test]
    fn taking_a_batch_by_trading_storage_or_copying_gives_the_same_rays() {
        let arena = Bump::new();
        let kinds = [RayType::Reflection];
        for (waiting, count, batch_room) in [(5, 8, 8), (5, 8, 4), (8, 8, 8), (8, 3, 8), (0, 8, 8)] {
            let mut queues = QueueSet::new_in(2, 8, &kinds, &arena);
            let queue = queues.queue(1, RayType::Reflection);
            (0..waiting).for_each(|p| queue.push(ray(1, RayType::Reflection, p)));
            let mut batch = RayStream::with_capacity_in(batch_room, &arena);
            batch.push(ray(0, RayType::Primary, 99));
            queue.pop_batch_into(count, &mut batch);
            let taken: Vec<u32> = (0..batch.len()).map(|i| batch.get(i).pixel).collect();
            let first = waiting.saturating_sub(count as u32);
            assert_eq!(taken, (first..waiting).collect::<Vec<_>>(), "{waiting} rays, batch of {count}");
            assert_eq!(queue.rays.len(), first as usize);
            assert_eq!(queue.remaining(), 8 - first as usize);
            (0..queue.remaining()).for_each(|p| queue.push(ray(1, RayType::Reflection, p as u32)));
            assert_eq!(queue.rays.len(), 8);
        }
    }

    #[test]
    #[should_panic(expected = "no glossy-reflection queue")]
    fn a_type_outside_the_plan_is_a_bug() {
        let arena = Bump::new();
        let mut queues = QueueSet::new_in(4, 8, &[RayType::Reflection], &arena);
        queues.queue(1, RayType::GlossyReflection);
    }

    /// Deepest first, shadow types first within a depth, and the bound on the deepest non-empty depth follows the
    /// rays down and up again.
    #[test]
    fn deepest_queue_first_then_shadows_first_within_a_depth() {
        let arena = Bump::new();
        let kinds = [RayType::Shadow, RayType::Reflection, RayType::Refraction];
        let mut queues = QueueSet::new_in(50, 8, &kinds, &arena);
        assert_eq!(queues.deepest(), None);
        queues.queue(2, RayType::Refraction).push(ray(2, RayType::Refraction, 0));
        queues.queue(2, RayType::Shadow).push(ray(2, RayType::Shadow, 1));
        queues.queue(1, RayType::Reflection).push(ray(1, RayType::Reflection, 2));
        queues.queue(7, RayType::Reflection).push(ray(7, RayType::Reflection, 3));
        assert_eq!(queues.waiting(), 4);
        let mut out = RayStream::with_capacity_in(8, &arena);
        let mut order = Vec::new();
        while let Some((depth, kind)) = queues.deepest() {
            order.push((depth, kind));
            queues.queue(depth, kind).rays.pop_batch_into(8, &mut out);
            if (depth, kind) == (2, RayType::Shadow) {
                // A child deeper than everything waiting, spawned after the bound came down to depth 2.
                queues.queue(3, RayType::Reflection).push(ray(3, RayType::Reflection, 4));
            }
        }
        let expected = [
            (7, RayType::Reflection),
            (2, RayType::Shadow),
            (3, RayType::Reflection),
            (2, RayType::Refraction),
            (1, RayType::Reflection),
        ];
        assert_eq!(order, expected);
        assert_eq!(queues.waiting(), 0);
    }

    #[test]
    fn a_plan_without_queues_has_nothing_waiting() {
        let arena = Bump::new();
        let mut queues = QueueSet::new_in(3, 8, &[], &arena);
        assert_eq!((queues.deepest(), queues.waiting()), (None, 0));
    }
}
