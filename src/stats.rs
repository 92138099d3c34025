//! What a render did, per bounce depth and ray type.
//!
//! Rays, hits and packets are always counted (once per batch, so they cost nothing measurable). The work counters
//! (box and primitive tests, packet node visits, active lanes) and the stage timings are filled only when
//! [`RenderOptions::count_work`](crate::render::RenderOptions::count_work) is set: the render loop is then a
//! separate monomorphisation (a `const COUNT: bool` through the loop into the counted kernels), so the uncounted
//! render carries no counting code at all.
//!
//! All counters are integers, so tiles merge to the same totals in any order and the counters are identical
//! whatever the thread count. The timings (`traverse_ns`, `shade_ns`) are wall-clock and differ run to run;
//! [`Stats::counters`] drops them for comparisons.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::bvh::{BuildQuality, BuildStats};
use crate::stream::RayType;

/// What the BVH build made, as the JSON files (`render --stats`, `bench`) report it: [`BuildStats`] with the
/// time in seconds and the replication worked out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BvhSummary {
    /// The build quality.
    pub quality: BuildQuality,
    /// Wall-clock seconds of the build (on the render's worker threads).
    pub build_seconds: f64,
    /// Triangles given to the build.
    pub triangles: usize,
    /// Of those, left out of the tree (zero area or a non-finite coordinate).
    pub degenerate: usize,
    /// Triangle references in the leaves (more than the triangles kept when spatial splits cut some).
    pub references: usize,
    /// References per triangle kept ([`BuildStats::replication`]).
    pub replication: f64,
    /// Nodes, interior and leaves.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Depth of the deepest leaf.
    pub max_depth: usize,
    /// SAH cost, leaves counted per triangle ([`BuildStats::sah_cost`]).
    pub sah_cost: f32,
    /// SAH cost, leaves counted per block of four ([`BuildStats::sah_block_cost`]).
    pub sah_block_cost: f32,
}

impl From<&BuildStats> for BvhSummary {
    fn from(s: &BuildStats) -> BvhSummary {
        BvhSummary {
            quality: s.quality,
            build_seconds: s.build_time.as_secs_f64(),
            triangles: s.triangles,
            degenerate: s.degenerate,
            references: s.references,
            replication: s.replication(),
            nodes: s.nodes,
            leaves: s.leaves,
            max_depth: s.max_depth,
            sah_cost: s.sah_cost,
            sah_block_cost: s.sah_block_cost,
        }
    }
}

/// Counters for the rays of one depth and one type.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BounceStats {
    /// Rays traced.
    pub rays: u64,
    /// Rays that hit something (for shadow rays: that were occluded).
    pub hits: u64,
    /// Packets the rays travelled in (a ray traced alone is a packet of one).
    pub packets: u64,
    /// Ray/box tests, one per ray per box (work counter).
    #[serde(default)]
    pub box_tests: u64,
    /// Ray/triangle tests, one per ray per triangle (work counter).
    #[serde(default)]
    pub prim_tests: u64,
    /// BVH node visits by packets of more than one ray (work counter).
    #[serde(default)]
    pub packet_nodes: u64,
    /// Summed over those visits: the rays the packet still carried into the node (work counter).
    #[serde(default)]
    pub active_lanes: u64,
    /// Summed over those visits: the packet's size, so `active_lanes / lane_slots` is the occupancy (work counter).
    #[serde(default)]
    pub lane_slots: u64,
    /// Wall-clock nanoseconds in traversal (timed per batch; not deterministic).
    #[serde(default)]
    pub traverse_ns: u64,
    /// Wall-clock nanoseconds in shading and run numbering, or, for shadow rays, in adding unoccluded contributions
    /// to the film (timed per batch; not deterministic). Spawning is left out: it may trace a full shadow queue,
    /// which is timed as that queue's own work.
    #[serde(default)]
    pub shade_ns: u64,
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

impl BounceStats {
    /// Adds another set of counters and timings.
    pub fn add(&mut self, o: &BounceStats) {
        self.rays += o.rays;
        self.hits += o.hits;
        self.packets += o.packets;
        self.box_tests += o.box_tests;
        self.prim_tests += o.prim_tests;
        self.packet_nodes += o.packet_nodes;
        self.active_lanes += o.active_lanes;
        self.lane_slots += o.lane_slots;
        self.traverse_ns += o.traverse_ns;
        self.shade_ns += o.shade_ns;
    }

    /// Mean rays per packet: the paper's packet occupancy before any ray drops out.
    pub fn rays_per_packet(&self) -> f64 {
        ratio(self.rays, self.packets)
    }

    /// Ray/box tests per ray.
    pub fn box_tests_per_ray(&self) -> f64 {
        ratio(self.box_tests, self.rays)
    }

    /// Ray/triangle tests per ray.
    pub fn prim_tests_per_ray(&self) -> f64 {
        ratio(self.prim_tests, self.rays)
    }

    /// Mean rays a packet carries into a node it visits (the rays "along for the ride" included); 1 for rays
    /// traced alone.
    pub fn mean_active_lanes(&self) -> f64 {
        if self.packet_nodes == 0 {
            if self.rays > 0 {
                1.0
            } else {
                0.0
            }
        } else {
            ratio(self.active_lanes, self.packet_nodes)
        }
    }

    /// Occupancy: over packet node visits, the fraction of the packet's rays still carried; 1 for rays traced
    /// alone. Low occupancy means most of a packet's lanes do work for rays that no longer need the node.
    pub fn occupancy(&self) -> f64 {
        if self.lane_slots == 0 {
            if self.rays > 0 {
                1.0
            } else {
                0.0
            }
        } else {
            ratio(self.active_lanes, self.lane_slots)
        }
    }

    /// The same counters with the timings zeroed.
    pub fn counters(&self) -> BounceStats {
        BounceStats { traverse_ns: 0, shade_ns: 0, ..*self }
    }
}

/// Statistics of a render. Integer counters, so tiles merge to the same totals in any order.
///
/// In JSON (serde) the table is a flat list, `records`: one object per depth and ray type that names both, every
/// cell of the table in depth-then-type order, empty ones included, e.g.
/// `{"depth": 1, "ray_type": "reflection", "rays": 4021, "hits": 3877, "packets": 96, "box_tests": ..., ...}`, with
/// the [`BounceStats`] fields. The other fields are as below.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stats {
    /// `bounces[depth][ray_type.index()]`, types in [`RayType::ALL`] order (primary, shadow, reflection,
    /// refraction). Serialised as `records` (see above).
    #[serde(rename = "records", serialize_with = "records::serialize", deserialize_with = "records::deserialize")]
    pub bounces: Vec<[BounceStats; RayType::COUNT]>,
    /// The most rays in flight (waiting in queues plus the batch in hand) in any one tile.
    pub peak_rays_in_flight: u64,
    /// Film contributions that were not finite and were dropped (a correct render has none).
    pub rejected_contributions: u64,
    /// Whether the work counters and timings were collected (`RenderOptions::count_work`).
    #[serde(default)]
    pub work_counted: bool,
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
        self.work_counted |= other.work_counted;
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

    /// Totals per depth over all ray types.
    pub fn by_depth(&self) -> Vec<BounceStats> {
        self.bounces
            .iter()
            .map(|level| {
                let mut t = BounceStats::default();
                level.iter().for_each(|b| t.add(b));
                t
            })
            .collect()
    }

    /// Totals over everything.
    pub fn total(&self) -> BounceStats {
        let mut t = BounceStats::default();
        self.by_type().iter().for_each(|b| t.add(b));
        t
    }

    /// All rays traced.
    pub fn total_rays(&self) -> u64 {
        self.by_type().iter().map(|b| b.rays).sum()
    }

    /// The deepest depth at which any ray was traced.
    pub fn max_depth_reached(&self) -> Option<u32> {
        self.bounces.iter().rposition(|level| level.iter().any(|b| b.rays > 0)).map(|d| d as u32)
    }

    /// Every (depth, type) cell with rays in it, depth first then type.
    pub fn rows(&self) -> impl Iterator<Item = (u32, RayType, &BounceStats)> + '_ {
        self.bounces
            .iter()
            .enumerate()
            .flat_map(|(depth, level)| {
                RayType::ALL.into_iter().map(move |kind| (depth as u32, kind, &level[kind.index()]))
            })
            .filter(|(_, _, b)| b.rays > 0)
    }

    /// The same statistics with the timings zeroed: what must be identical whatever the thread count.
    pub fn counters(&self) -> Stats {
        Stats { bounces: self.bounces.iter().map(|level| level.map(|b| b.counters())).collect(), ..self.clone() }
    }

    /// A plain-text table, one line per depth and type with rays, then a total line. The work columns read `-`
    /// when the work was not counted.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:>5} {:<17} {:>11} {:>11} {:>8} {:>9} {:>9} {:>8} {:>9} {:>10} {:>10}",
            "depth",
            "type",
            "rays",
            "hits",
            "packets",
            "box/ray",
            "prim/ray",
            "lanes",
            "occupancy",
            "trav ms",
            "shade ms"
        );
        let mut line = |depth: &str, kind: &str, b: &BounceStats| {
            let _ = write!(s, "{depth:>5} {kind:<17} {:>11} {:>11} {:>8}", b.rays, b.hits, b.packets);
            if self.work_counted {
                let _ = writeln!(
                    s,
                    " {:>9.2} {:>9.2} {:>8.2} {:>9.3} {:>10.3} {:>10.3}",
                    b.box_tests_per_ray(),
                    b.prim_tests_per_ray(),
                    b.mean_active_lanes(),
                    b.occupancy(),
                    b.traverse_ns as f64 / 1e6,
                    b.shade_ns as f64 / 1e6
                );
            } else {
                let _ = writeln!(s, " {:>9} {:>9} {:>8} {:>9} {:>10} {:>10}", "-", "-", "-", "-", "-", "-");
            }
        };
        for (depth, kind, b) in self.rows() {
            line(&depth.to_string(), kind.name(), b);
        }
        line("all", "total", &self.total());
        s
    }
}

/// The JSON form of [`Stats::bounces`]: a flat list of records, each naming its depth and ray type.
mod records {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::BounceStats;
    use crate::stream::RayType;

    /// Deeper than any render goes (shadow rays of the deepest bounce included): refused on reading, so a corrupt
    /// depth cannot make the reader allocate without bound.
    const DEPTH_BOUND: u32 = crate::scene::MAX_DEPTH_LIMIT + 1;

    #[derive(Serialize)]
    struct RecordOut {
        depth: u32,
        ray_type: &'static str,
        #[serde(flatten)]
        counters: BounceStats,
    }

    #[derive(Deserialize)]
    struct RecordIn {
        depth: u32,
        ray_type: String,
        #[serde(flatten)]
        counters: BounceStats,
    }

    pub(super) fn serialize<S: Serializer>(bounces: &[[BounceStats; RayType::COUNT]], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(bounces.iter().enumerate().flat_map(|(depth, level)| {
            RayType::ALL.into_iter().map(move |kind| RecordOut {
                depth: depth as u32,
                ray_type: kind.name(),
                counters: level[kind.index()],
            })
        }))
    }

    /// Records in any order; cells without a record are zero. A record twice, an unknown type or an impossible
    /// depth is an error.
    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[BounceStats; RayType::COUNT]>, D::Error> {
        let records = Vec::<RecordIn>::deserialize(d)?;
        let mut bounces: Vec<[BounceStats; RayType::COUNT]> = Vec::new();
        let mut seen: Vec<[bool; RayType::COUNT]> = Vec::new();
        for r in records {
            let kind = RayType::ALL.into_iter().find(|k| k.name() == r.ray_type).ok_or_else(|| {
                D::Error::custom(format!(
                    "record for depth {}: unknown ray_type \"{}\" (expected one of {})",
                    r.depth,
                    r.ray_type,
                    RayType::ALL.map(|k| k.name()).join(", ")
                ))
            })?;
            if r.depth > DEPTH_BOUND {
                return Err(D::Error::custom(format!("record depth {} is beyond the limit {DEPTH_BOUND}", r.depth)));
            }
            let depth = r.depth as usize;
            if bounces.len() <= depth {
                bounces.resize(depth + 1, Default::default());
                seen.resize(depth + 1, [false; RayType::COUNT]);
            }
            if std::mem::replace(&mut seen[depth][kind.index()], true) {
                return Err(D::Error::custom(format!("two records for depth {depth}, {}", kind.name())));
            }
            bounces[depth][kind.index()] = r.counters;
        }
        Ok(bounces)
    }
}

/// The median of `values` (the mean of the middle two for an even count); `None` when there are none. NaN sorts
/// last ([`f64::total_cmp`]), so a NaN among many values moves the median by at most one place.
///
/// Every median the benchmarks and the accuracy sweep report is this one.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// What `raystream render --stats FILE.json` writes: the render's settings and its [`Stats`], unchanged.
///
/// The counters are in `stats.records`, one record per depth and ray type (see [`Stats`]), so a `jq` or pandas
/// user needs no index arithmetic: `jq '.stats.records[] | select(.ray_type == "shadow" and .rays > 0)'`, or
/// `pandas.DataFrame(json.load(f)["stats"]["records"])`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatsFile {
    /// The scene file, or `default` for the embedded scene.
    pub scene: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// The sampler's versioned name ([`crate::rng::SamplerKind::name`]); empty in files written before it was
    /// recorded.
    #[serde(default)]
    pub sampler: String,
    /// Assembly policy name.
    pub policy: String,
    /// Packet shape, `WxH`.
    pub packet: String,
    /// What a camera packet holds: `pixels` (a block at one sample) or `samples` (one pixel's samples).
    #[serde(default)]
    pub layout: String,
    /// Worker threads the render ran on (the number used, never the 0 that asks for one per core).
    pub threads: usize,
    /// The traversal kernel that ran (`single`, `wide`, `packet`; `auto` resolved); empty in files written
    /// before kernels were recorded.
    #[serde(default)]
    pub kernel: String,
    /// The SIMD path of the wide kernel (`scalar`, `sse4.1`, `avx2`, `avx512`); empty in older files.
    #[serde(default)]
    pub isa: String,
    /// Wall-clock seconds of the render itself.
    pub render_seconds: f64,
    /// The BVH the render traced (absent from files written before it was recorded).
    #[serde(default)]
    pub bvh: BvhSummary,
    /// The ray type names a record's `ray_type` takes, in [`RayType::ALL`] order (the order of each depth's
    /// records in `stats.records`).
    pub ray_types: Vec<String>,
    /// The render plan: the effects on and off, the sample dimensions drawn, the branching and the queues
    /// ([`crate::plan::RenderPlan`]); absent in files from before it existed.
    #[serde(default)]
    pub plan: Option<crate::plan::RenderPlan>,
    /// The statistics, as [`RenderOutput::stats`](crate::render::RenderOutput::stats) returns them; for an image
    /// sequence (`render --frames`), every frame's summed.
    pub stats: Stats,
    /// For an image sequence, one record per frame in frame order; empty (and absent from the JSON) for a still.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frames: Vec<FrameRecord>,
}

/// One frame of an image sequence in a [`StatsFile`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The frame number.
    pub frame: u32,
    /// The image written.
    pub file: String,
    /// Wall-clock seconds of the frame's render.
    pub render_seconds: f64,
    /// What the frame did to the BVH: `build` (the first frame), `refit (SAH ratio R)` or `rebuild (...)` with
    /// its reason (the geometry moved: [`crate::render::Renderer::update`]), or `kept` (only the camera moved).
    pub bvh_update: String,
    /// Seconds the whole update took (BVH and shading tables, or only the view).
    pub bvh_update_seconds: f64,
    /// Seconds refitting (0 without a refit).
    pub refit_seconds: f64,
    /// Seconds rebuilding after a refit was refused (0 without one; the first frame's build is in
    /// `bvh_update_seconds`).
    pub rebuild_seconds: f64,
    /// SAH cost of the BVH after a refit or rebuild, in its quality's leaf units; absent when the BVH was built or
    /// kept.
    pub sah_cost: Option<f32>,
    /// The frame's plan: its effects (motion blur in the frames where the camera moves) and sample dimensions.
    pub plan: crate::plan::RenderPlan,
    /// The frame's statistics.
    pub stats: Stats,
}

impl StatsFile {
    /// Writes the file as pretty-printed JSON, through a temporary file renamed into place.
    pub fn write(&self, path: &std::path::Path) -> crate::Result<()> {
        let json = serde_json::to_string_pretty(self).map_err(|e| crate::Error::invalid(path, e.to_string()))?;
        crate::output::write_atomic(path, json.as_bytes())
    }

    /// Reads a file [`StatsFile::write`] wrote.
    pub fn read(path: &std::path::Path) -> crate::Result<StatsFile> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::Error::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| crate::Error::invalid(path, e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Stats {
        let mut s =
            Stats { peak_rays_in_flight: 77, rejected_contributions: 1, work_counted: true, ..Stats::default() };
        *s.bounce_mut(0, RayType::Primary) =
            BounceStats { rays: 10, hits: 9, packets: 1, box_tests: 40, ..Default::default() };
        *s.bounce_mut(0, RayType::Shadow) =
            BounceStats { rays: 9, hits: 2, packets: 1, traverse_ns: 5, ..Default::default() };
        // Depth 1 stays empty, and an empty depth 3 ends the table: both must survive the round trip.
        *s.bounce_mut(2, RayType::Refraction) = BounceStats { rays: 3, hits: 3, packets: 3, ..Default::default() };
        s.bounce_mut(3, RayType::Reflection);
        s
    }

    #[test]
    fn json_is_a_flat_list_of_named_records_and_round_trips() {
        let stats = sample();
        let json: serde_json::Value = serde_json::to_value(&stats).unwrap();
        let records = json["records"].as_array().unwrap();
        assert_eq!(records.len(), 4 * RayType::COUNT, "every cell, empty ones included");
        assert!(json.get("bounces").is_none());
        let r = records.iter().find(|r| r["depth"] == 2 && r["ray_type"] == "refraction").unwrap();
        assert_eq!((r["rays"].as_u64(), r["hits"].as_u64(), r["packets"].as_u64()), (Some(3), Some(3), Some(3)));
        assert_eq!(records[1]["ray_type"], "shadow");
        assert_eq!(records[1]["traverse_ns"], 5);
        let back: Stats = serde_json::from_value(json).unwrap();
        assert_eq!(back, stats);
    }

    #[test]
    fn records_may_come_in_any_order_and_bad_ones_are_refused() {
        let json = r#"{"records": [
            {"depth": 1, "ray_type": "reflection", "rays": 4, "hits": 1, "packets": 2},
            {"depth": 0, "ray_type": "primary", "rays": 8, "hits": 8, "packets": 1}
        ], "peak_rays_in_flight": 0, "rejected_contributions": 0}"#;
        let s: Stats = serde_json::from_str(json).unwrap();
        assert_eq!(s.bounces.len(), 2);
        assert_eq!(s.bounces[1][RayType::Reflection.index()].rays, 4);
        assert_eq!(s.total_rays(), 12);
        let bad = |records: &str| {
            let json = format!(r#"{{"records": [{records}], "peak_rays_in_flight": 0, "rejected_contributions": 0}}"#);
            serde_json::from_str::<Stats>(&json).unwrap_err().to_string()
        };
        let one = r#"{"depth": 0, "ray_type": "primary", "rays": 1, "hits": 0, "packets": 1}"#;
        assert!(bad(&format!("{one}, {one}")).contains("two records for depth 0, primary"));
        let e = bad(r#"{"depth": 0, "ray_type": "camera", "rays": 1, "hits": 0, "packets": 1}"#);
        assert!(e.contains("unknown ray_type \"camera\""), "{e}");
        let e = bad(r#"{"depth": 4000000000, "ray_type": "shadow", "rays": 1, "hits": 0, "packets": 1}"#);
        assert!(e.contains("beyond the limit"), "{e}");
    }

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[5.0]), Some(5.0));
        assert_eq!(median(&[]), None);
    }
}
