//! What a render did, per bounce depth and ray type.

use crate::stream::RayType;

/// Counters for the rays of one depth and one type.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BounceStats {
    /// Rays traced.
    pub rays: u64,
    /// Rays that hit something (for shadow rays: that were occluded).
    pub hits: u64,
    /// Packets the rays travelled in (a ray traced alone is a packet of one).
    pub packets: u64,
}

impl BounceStats {
    fn add(&mut self, other: &BounceStats) {
        self.rays += other.rays;
        self.hits += other.hits;
        self.packets += other.packets;
    }

    /// Mean rays per packet: the paper's packet occupancy before any ray drops out.
    pub fn rays_per_packet(&self) -> f64 {
        if self.packets == 0 {
            0.0
        } else {
            self.rays as f64 / self.packets as f64
        }
    }
}

/// Statistics of a render. Integer counters only, so tiles merge to the same totals in any order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// `bounces[depth][ray_type.index()]`.
    pub bounces: Vec<[BounceStats; RayType::COUNT]>,
    /// The most rays in flight (waiting in queues plus the batch in hand) in any one tile.
    pub peak_rays_in_flight: u64,
    /// Film contributions that were not finite and were dropped (a correct render has none).
    pub rejected_contributions: u64,
}

impl Stats {
    /// The counters for `kind` rays at `depth`, growing the table as needed.
    pub fn bounce_mut(&mut self, depth: u32, kind: RayType) -> &mut BounceStats {
        let depth = depth as usize;
        if self.bounces.len() <= depth {
            self.bounces.resize(depth + 1, Default::default());
        }
        &mut self.bounces[depth][kind.index()]
    }

    /// Adds another tile's statistics.
    pub fn merge(&mut self, other: &Stats) {
        for (depth, level) in other.bounces.iter().enumerate() {
            for kind in RayType::ALL {
                self.bounce_mut(depth as u32, kind).add(&level[kind.index()]);
            }
        }
        self.peak_rays_in_flight = self.peak_rays_in_flight.max(other.peak_rays_in_flight);
        self.rejected_contributions += other.rejected_contributions;
    }

    /// Totals per ray type over all depths.
    pub fn by_type(&self) -> [BounceStats; RayType::COUNT] {
        let mut total = [BounceStats::default(); RayType::COUNT];
        for level in &self.bounces {
            for (t, b) in total.iter_mut().zip(level) {
                t.add(b);
            }
        }
        total
    }

    /// All rays traced.
    pub fn total_rays(&self) -> u64 {
        self.by_type().iter().map(|b| b.rays).sum()
    }

    /// The deepest depth at which any ray was traced.
    pub fn max_depth_reached(&self) -> Option<u32> {
        self.bounces.iter().rposition(|level| level.iter().any(|b| b.rays > 0)).map(|d| d as u32)
    }
}
