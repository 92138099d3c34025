//! Rays and hits, one at a time and as structure-of-arrays packets.
//!
//! The single-ray types are the reference path: every packet kernel is tested ray for ray against it.

use glam::Vec3;

/// A ray `origin + t * direction` for `t` in `[tnear, tfar]`. The direction need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Direction; its length scales `t`.
    pub direction: Vec3,
    /// Start of the valid interval.
    pub tnear: f32,
    /// End of the valid interval.
    pub tfar: f32,
}

/// The closest hit of a ray: distance `t` and the triangle's index in scene order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit, `+inf` on a miss.
    pub t: f32,
    /// Triangle index, [`Hit::MISS`] on a miss.
    pub prim: u32,
}

impl Hit {
    /// The triangle index of a miss.
    pub const MISS: u32 = u32::MAX;
    /// No hit yet.
    pub const NONE: Hit = Hit { t: f32::INFINITY, prim: Hit::MISS };

    /// True when the ray hit something.
    pub fn is_hit(&self) -> bool {
        self.prim != Hit::MISS
    }
}

/// The largest packet any kernel takes: 16x16 pixels.
pub const MAX_PACKET: usize = 256;

/// A packet of rays as borrowed structure-of-arrays slices, all of one length `n <= MAX_PACKET`.
#[derive(Clone, Copy, Debug)]
pub struct PacketRays<'a> {
    /// Origins, x components.
    pub ox: &'a [f32],
    /// Origins, y components.
    pub oy: &'a [f32],
    /// Origins, z components.
    pub oz: &'a [f32],
    /// Directions, x components.
    pub dx: &'a [f32],
    /// Directions, y components.
    pub dy: &'a [f32],
    /// Directions, z components.
    pub dz: &'a [f32],
    /// Interval starts.
    pub tnear: &'a [f32],
    /// Interval ends.
    pub tfar: &'a [f32],
}

impl<'a> PacketRays<'a> {
    /// Rays `range` of the columns `[ox, oy, oz, dx, dy, dz, tnear, tfar]`: the one place a packet view is made,
    /// whoever holds the columns ([`RaySoa`], the pipeline's [`crate::stream::RayStream`], another packet).
    ///
    /// # Panics
    /// If `range` reaches past the end of a column.
    #[inline]
    pub fn from_columns(columns: [&'a [f32]; 8], range: std::ops::Range<usize>) -> PacketRays<'a> {
        let [ox, oy, oz, dx, dy, dz, tnear, tfar] = columns.map(|c| &c[range.clone()]);
        PacketRays { ox, oy, oz, dx, dy, dz, tnear, tfar }
    }

    /// The columns, in [`PacketRays::from_columns`] order.
    #[inline]
    pub fn columns(&self) -> [&'a [f32]; 8] {
        [self.ox, self.oy, self.oz, self.dx, self.dy, self.dz, self.tnear, self.tfar]
    }

    /// Rays `range` of this packet.
    ///
    /// # Panics
    /// If `range` reaches past the end of the packet.
    #[inline]
    pub fn range(&self, range: std::ops::Range<usize>) -> PacketRays<'a> {
        PacketRays::from_columns(self.columns(), range)
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.ox.len()
    }

    /// True when the packet holds no rays.
    pub fn is_empty(&self) -> bool {
        self.ox.is_empty()
    }

    /// Ray `i` as a single [`Ray`].
    pub fn ray(&self, i: usize) -> Ray {
        Ray {
            origin: Vec3::new(self.ox[i], self.oy[i], self.oz[i]),
            direction: Vec3::new(self.dx[i], self.dy[i], self.dz[i]),
            tnear: self.tnear[i],
            tfar: self.tfar[i],
        }
    }
}

/// Rays as owned structure-of-arrays columns: for callers that hold `&[Ray]` and want [`PacketRays`] views of any
/// range of them (tests, benchmarks, tools). The render pipeline keeps its rays in arena streams instead.
#[derive(Clone, Debug, Default)]
pub struct RaySoa {
    cols: [Vec<f32>; 8],
}

impl RaySoa {
    /// Copies `rays` into columns.
    pub fn new(rays: &[Ray]) -> RaySoa {
        let col = |f: fn(&Ray) -> f32| rays.iter().map(f).collect::<Vec<f32>>();
        RaySoa {
            cols: [
                col(|r| r.origin.x),
                col(|r| r.origin.y),
                col(|r| r.origin.z),
                col(|r| r.direction.x),
                col(|r| r.direction.y),
                col(|r| r.direction.z),
                col(|r| r.tnear),
                col(|r| r.tfar),
            ],
        }
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.cols[0].len()
    }

    /// True when there are no rays.
    pub fn is_empty(&self) -> bool {
        self.cols[0].is_empty()
    }

    /// Rays `range` as a packet view.
    ///
    /// # Panics
    /// If `range` reaches past the last ray.
    pub fn packet(&self, range: std::ops::Range<usize>) -> PacketRays<'_> {
        PacketRays::from_columns(self.cols.each_ref().map(Vec::as_slice), range)
    }
}
