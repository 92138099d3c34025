//! Structure-of-arrays ray and hit streams, allocated in the tile's bumpalo arena.
//!
//! A [`RayStream`] holds one batch of rays, every field in its own contiguous slice, so that traversal reads only
//! origins, directions and intervals, and shading reads only what it needs. All of a tile's streams live in one arena,
//! reset before the next tile: no ray ever causes a heap allocation of its own.

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use glam::Vec3;

use crate::ray::PacketRays;

/// The kind of a ray, which decides the queue it waits in and how its answer is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum RayType {
    /// Camera rays (depth 0).
    Primary = 0,
    /// Rays toward a point light; only occlusion is asked.
    Shadow = 1,
    /// Mirror reflection rays.
    Reflection = 2,
    /// Rays transmitted through a dielectric interface.
    Refraction = 3,
}

impl RayType {
    /// Every ray type, in index order.
    pub const ALL: [RayType; 4] = [RayType::Primary, RayType::Shadow, RayType::Reflection, RayType::Refraction];
    /// Number of ray types.
    pub const COUNT: usize = 4;

    /// The type's position in [`RayType::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as the CLI and reports print it.
    pub fn name(self) -> &'static str {
        match self {
            RayType::Primary => "primary",
            RayType::Shadow => "shadow",
            RayType::Reflection => "reflection",
            RayType::Refraction => "refraction",
        }
    }
}

/// The dielectrics a ray is inside, innermost last: up to four material indices packed into a `u64`.
///
/// Entering or leaving is decided by whether the material is already on the stack, not by the winding of the
/// triangle, so glass inside glass and liquid in glass work with meshes of either orientation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MediumStack(u64);

impl MediumStack {
    const EMPTY_SLOT: u64 = 0xFFFF;
    /// Outside every object: the ray travels through vacuum (index of refraction 1).
    pub const VACUUM: MediumStack = MediumStack(u64::MAX);
    /// How deep dielectrics may nest; a fifth level drops the outermost.
    pub const DEPTH: usize = 4;

    /// The innermost medium's material index, if any.
    pub fn top(self) -> Option<u32> {
        let slot = self.0 & Self::EMPTY_SLOT;
        (slot != Self::EMPTY_SLOT).then_some(slot as u32)
    }

    /// True when `material` is one of the media the ray is inside.
    pub fn contains(self, material: u32) -> bool {
        (0..Self::DEPTH).any(|k| (self.0 >> (16 * k)) & Self::EMPTY_SLOT == u64::from(material as u16))
    }

    /// The stack after entering `material`.
    pub fn push(self, material: u32) -> MediumStack {
        MediumStack((self.0 << 16) | u64::from(material as u16))
    }

    /// The stack after leaving `material`, wherever it sits (overlapping objects need not nest properly).
    pub fn remove(self, material: u32) -> MediumStack {
        let mut kept = Self::VACUUM.0;
        for k in (0..Self::DEPTH).rev() {
            let slot = (self.0 >> (16 * k)) & Self::EMPTY_SLOT;
            if slot != Self::EMPTY_SLOT && slot != u64::from(material as u16) {
                kept = (kept << 16) | slot;
            }
        }
        MediumStack(kept)
    }
}

/// One ray with everything the pipeline carries for it, as pushed into or read from a [`RayStream`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayRecord {
    /// Origin.
    pub origin: Vec3,
    /// Direction (not necessarily normalised; shadow rays reach the light at `t = 1`).
    pub direction: Vec3,
    /// Interval start.
    pub tnear: f32,
    /// Interval end.
    pub tfar: f32,
    /// Throughput: the weight of this ray's radiance in its pixel. For shadow rays, the whole contribution the light
    /// makes if the ray is unoccluded.
    pub weight: Vec3,
    /// Pixel index `y * width + x`.
    pub pixel: u32,
    /// Sample index within the pixel.
    pub sample: u32,
    /// Bounce depth: camera rays are 0; a shadow ray has its parent hit's depth.
    pub depth: u16,
    /// The ray's type.
    pub kind: RayType,
    /// The dielectrics the ray travels inside.
    pub medium: MediumStack,
    /// Run key: rays spawned from one run of same-material hits in one packet share it (Manta's runs).
    pub run: u32,
}

/// A batch of rays as structure of arrays, in an arena.
pub struct RayStream<'a> {
    /// Origins, x.
    pub ox: BVec<'a, f32>,
    /// Origins, y.
    pub oy: BVec<'a, f32>,
    /// Origins, z.
    pub oz: BVec<'a, f32>,
    /// Directions, x.
    pub dx: BVec<'a, f32>,
    /// Directions, y.
    pub dy: BVec<'a, f32>,
    /// Directions, z.
    pub dz: BVec<'a, f32>,
    /// Interval starts.
    pub tnear: BVec<'a, f32>,
    /// Interval ends.
    pub tfar: BVec<'a, f32>,
    /// Throughput, red.
    pub wr: BVec<'a, f32>,
    /// Throughput, green.
    pub wg: BVec<'a, f32>,
    /// Throughput, blue.
    pub wb: BVec<'a, f32>,
    /// Pixel indices.
    pub pixel: BVec<'a, u32>,
    /// Sample indices.
    pub sample: BVec<'a, u32>,
    /// Bounce depths.
    pub depth: BVec<'a, u16>,
    /// Ray types.
    pub kind: BVec<'a, RayType>,
    /// Medium stacks.
    pub medium: BVec<'a, MediumStack>,
    /// Run keys.
    pub run: BVec<'a, u32>,
}

impl<'a> RayStream<'a> {
    /// An empty stream with room for `capacity` rays, allocated once in `arena`.
    pub fn with_capacity_in(capacity: usize, arena: &'a Bump) -> Self {
        RayStream {
            ox: BVec::with_capacity_in(capacity, arena),
            oy: BVec::with_capacity_in(capacity, arena),
            oz: BVec::with_capacity_in(capacity, arena),
            dx: BVec::with_capacity_in(capacity, arena),
            dy: BVec::with_capacity_in(capacity, arena),
            dz: BVec::with_capacity_in(capacity, arena),
            tnear: BVec::with_capacity_in(capacity, arena),
            tfar: BVec::with_capacity_in(capacity, arena),
            wr: BVec::with_capacity_in(capacity, arena),
            wg: BVec::with_capacity_in(capacity, arena),
            wb: BVec::with_capacity_in(capacity, arena),
            pixel: BVec::with_capacity_in(capacity, arena),
            sample: BVec::with_capacity_in(capacity, arena),
            depth: BVec::with_capacity_in(capacity, arena),
            kind: BVec::with_capacity_in(capacity, arena),
            medium: BVec::with_capacity_in(capacity, arena),
            run: BVec::with_capacity_in(capacity, arena),
        }
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.ox.len()
    }

    /// True when the stream holds no rays.
    pub fn is_empty(&self) -> bool {
        self.ox.is_empty()
    }

    /// Rays the stream holds without growing.
    pub fn capacity(&self) -> usize {
        self.ox.capacity()
    }

    /// Removes every ray, keeping the storage.
    pub fn clear(&mut self) {
        self.truncate(0);
    }

    /// Keeps the first `len` rays.
    pub fn truncate(&mut self, len: usize) {
        self.ox.truncate(len);
        self.oy.truncate(len);
        self.oz.truncate(len);
        self.dx.truncate(len);
        self.dy.truncate(len);
        self.dz.truncate(len);
        self.tnear.truncate(len);
        self.tfar.truncate(len);
        self.wr.truncate(len);
        self.wg.truncate(len);
        self.wb.truncate(len);
        self.pixel.truncate(len);
        self.sample.truncate(len);
        self.depth.truncate(len);
        self.kind.truncate(len);
        self.medium.truncate(len);
        self.run.truncate(len);
    }

    /// Appends one ray.
    #[inline]
    pub fn push(&mut self, r: RayRecord) {
        self.ox.push(r.origin.x);
        self.oy.push(r.origin.y);
        self.oz.push(r.origin.z);
        self.dx.push(r.direction.x);
        self.dy.push(r.direction.y);
        self.dz.push(r.direction.z);
        self.tnear.push(r.tnear);
        self.tfar.push(r.tfar);
        self.wr.push(r.weight.x);
        self.wg.push(r.weight.y);
        self.wb.push(r.weight.z);
        self.pixel.push(r.pixel);
        self.sample.push(r.sample);
        self.depth.push(r.depth);
        self.kind.push(r.kind);
        self.medium.push(r.medium);
        self.run.push(r.run);
    }

    /// Ray `i` as a record.
    #[inline]
    pub fn get(&self, i: usize) -> RayRecord {
        RayRecord {
            origin: Vec3::new(self.ox[i], self.oy[i], self.oz[i]),
            direction: Vec3::new(self.dx[i], self.dy[i], self.dz[i]),
            tnear: self.tnear[i],
            tfar: self.tfar[i],
            weight: self.weight(i),
            pixel: self.pixel[i],
            sample: self.sample[i],
            depth: self.depth[i],
            kind: self.kind[i],
            medium: self.medium[i],
            run: self.run[i],
        }
    }

    /// Ray `i`'s throughput: the weight of its radiance in its pixel.
    #[inline]
    pub fn weight(&self, i: usize) -> Vec3 {
        Vec3::new(self.wr[i], self.wg[i], self.wb[i])
    }

    /// Overwrites ray `i`.
    #[inline]
    pub fn set(&mut self, i: usize, r: RayRecord) {
        self.ox[i] = r.origin.x;
        self.oy[i] = r.origin.y;
        self.oz[i] = r.origin.z;
        self.dx[i] = r.direction.x;
        self.dy[i] = r.direction.y;
        self.dz[i] = r.direction.z;
        self.tnear[i] = r.tnear;
        self.tfar[i] = r.tfar;
        self.wr[i] = r.weight.x;
        self.wg[i] = r.weight.y;
        self.wb[i] = r.weight.z;
        self.pixel[i] = r.pixel;
        self.sample[i] = r.sample;
        self.depth[i] = r.depth;
        self.kind[i] = r.kind;
        self.medium[i] = r.medium;
        self.run[i] = r.run;
    }

    /// Moves the last `count` rays (or all, if fewer) into `out`, which is cleared first, keeping their order.
    pub fn pop_batch_into(&mut self, count: usize, out: &mut RayStream<'_>) {
        out.clear();
        let start = self.len().saturating_sub(count);
        for i in start..self.len() {
            out.push(self.get(i));
        }
        self.truncate(start);
    }

    /// The geometric part of rays `range` as a packet view for the traversal kernels.
    #[inline]
    pub fn packet(&self, range: std::ops::Range<usize>) -> PacketRays<'_> {
        let columns = [&self.ox, &self.oy, &self.oz, &self.dx, &self.dy, &self.dz, &self.tnear, &self.tfar];
        PacketRays::from_columns(columns.map(|c| c.as_slice()), range)
    }
}

/// A packet: a contiguous range of a batch that the traversal kernels take together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Packet {
    /// First ray of the packet.
    pub start: u32,
    /// Number of rays.
    pub len: u32,
}

impl Packet {
    /// The packet's rays as a range.
    pub fn range(self) -> std::ops::Range<usize> {
        self.start as usize..(self.start + self.len) as usize
    }
}

/// Closest-hit answers for a batch: per ray, the distance and the triangle (`u32::MAX` on a miss).
pub struct HitStream<'a> {
    /// Hit distances, `+inf` on a miss.
    pub t: BVec<'a, f32>,
    /// Triangle indices in scene order, [`crate::ray::Hit::MISS`] on a miss.
    pub prim: BVec<'a, u32>,
}

impl<'a> HitStream<'a> {
    /// An empty hit stream with room for `capacity` answers.
    pub fn with_capacity_in(capacity: usize, arena: &'a Bump) -> Self {
        HitStream { t: BVec::with_capacity_in(capacity, arena), prim: BVec::with_capacity_in(capacity, arena) }
    }

    /// Makes room for `n` answers, all misses.
    pub fn reset(&mut self, n: usize) {
        self.t.clear();
        self.prim.clear();
        self.t.resize(n, f32::INFINITY);
        self.prim.resize(n, crate::ray::Hit::MISS);
    }
}
