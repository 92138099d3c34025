//! Structure-of-arrays ray and hit streams, allocated in the tile's bumpalo arena.
//!
//! A [`RayStream`] holds one batch of rays, every field in its own contiguous slice, so that traversal reads only
//! origins, directions and intervals, and shading reads only what it needs. All of a tile's streams live in one arena,
//! reset before the next tile: no ray ever causes a heap allocation of its own.

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use glam::Vec3;

use crate::ray::PacketRays;
pub use crate::rng::PathKey;

/// The kind of a ray, which decides the queue it waits in and how its answer is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum RayType {
    /// Camera rays (depth 0).
    Primary = 0,
    /// Rays toward a point light; only occlusion is asked.
    Shadow = 1,
    /// Perfect-mirror reflection rays (mirrors, Whitted's `kr`, smooth dielectrics).
    Reflection = 2,
    /// Rays transmitted through a smooth dielectric interface.
    Refraction = 3,
    /// Rays toward a point sampled on an area light; only occlusion is asked.
    AreaShadow = 4,
    /// Reflection rays sampled from a glossy lobe or reflected off a sampled microfacet of a rough dielectric.
    GlossyReflection = 5,
    /// Rays transmitted through a sampled microfacet of a rough dielectric (frosted glass).
    GlossyRefraction = 6,
}

impl RayType {
    /// Every ray type, in index order.
    pub const ALL: [RayType; 7] = [
        RayType::Primary,
        RayType::Shadow,
        RayType::Reflection,
        RayType::Refraction,
        RayType::AreaShadow,
        RayType::GlossyReflection,
        RayType::GlossyRefraction,
    ];
    /// Number of ray types.
    pub const COUNT: usize = 7;

    /// The type's position in [`RayType::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as the CLI, reports and JSON statistics print it.
    pub fn name(self) -> &'static str {
        match self {
            RayType::Primary => "primary",
            RayType::Shadow => "shadow",
            RayType::Reflection => "reflection",
            RayType::Refraction => "refraction",
            RayType::AreaShadow => "area-shadow",
            RayType::GlossyReflection => "glossy-reflection",
            RayType::GlossyRefraction => "glossy-refraction",
        }
    }

    /// True for the types that only ask for occlusion and never have children.
    pub fn is_shadow(self) -> bool {
        matches!(self, RayType::Shadow | RayType::AreaShadow)
    }
}

/// The dielectrics a ray is inside, innermost first: up to [`MediumStack::DEPTH`] full material indices.
///
/// Entering or leaving is decided by whether the material is already on the stack, not by the winding of the
/// triangle, so glass inside glass and liquid in glass work with meshes of either orientation. Every `u32` but
/// [`MediumStack::EMPTY`] (which is [`crate::shade::NO_MATERIAL`], never a material) is a valid entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MediumStack([u32; MediumStack::DEPTH]);

impl MediumStack {
    /// The value of an empty slot.
    pub const EMPTY: u32 = u32::MAX;
    /// Outside every object: the ray travels through vacuum (index of refraction 1).
    pub const VACUUM: MediumStack = MediumStack([Self::EMPTY; Self::DEPTH]);
    /// How deep dielectrics may nest; a fifth level drops the outermost.
    pub const DEPTH: usize = 4;

    /// The innermost medium's material index, if any.
    pub fn top(self) -> Option<u32> {
        (self.0[0] != Self::EMPTY).then_some(self.0[0])
    }

    /// True when `material` is one of the media the ray is inside.
    pub fn contains(self, material: u32) -> bool {
        material != Self::EMPTY && self.0.contains(&material)
    }

    /// The stack after entering `material`.
    pub fn push(self, material: u32) -> MediumStack {
        let [a, b, c, _] = self.0;
        MediumStack([material, a, b, c])
    }

    /// The stack after leaving `material`, wherever it sits (overlapping objects need not nest properly).
    pub fn remove(self, material: u32) -> MediumStack {
        let mut kept = Self::VACUUM;
        for (n, m) in self.0.into_iter().filter(|&m| m != Self::EMPTY && m != material).enumerate() {
            kept.0[n] = m;
        }
        kept
    }
}

/// Declares a structure-of-arrays stream and its one-ray record from one list of columns, so that every method
/// that must touch all columns (allocation, push, get, set, truncate, swap) is written once, here, and the columns
/// stay private: nothing outside the stream's methods can make their lengths differ.
///
/// `split` fields are `Vec3`s stored as three `f32` columns (what the traversal kernels read as slices), with an
/// accessor of the field's name for ray `i` and slice accessors of the columns' names; `columns` are stored as one
/// column of their own type, with a slice accessor of the field's name. `len` names the column that gives the
/// stream's length (all have it). Each column names the value its unwritten room is filled with
/// (`= fill`), which [`RayStream::append_with`] writes before the rays and nothing ever reads.
macro_rules! soa_stream {
    (
        $(#[$smeta:meta])*
        pub struct $stream:ident;
        $(#[$rmeta:meta])*
        pub struct $record:ident;
        $(#[$ameta:meta])*
        pub struct $appender:ident;
        len: $len:ident;
        split { $( $(#[$vmeta:meta])* $vfield:ident: [$x:ident, $y:ident, $z:ident], )* }
        columns { $( $(#[$cmeta:meta])* $cfield:ident: $cty:ty = $fill:expr, )* }
    ) => {
        $(#[$rmeta])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $record {
            $( $(#[$vmeta])* pub $vfield: Vec3, )*
            $( $(#[$cmeta])* pub $cfield: $cty, )*
        }

        $(#[$smeta])*
        pub struct $stream<'a> {
            arena: &'a Bump,
            $( $x: BVec<'a, f32>, $y: BVec<'a, f32>, $z: BVec<'a, f32>, )*
            $( $cfield: BVec<'a, $cty>, )*
        }

        $(#[$ameta])*
        pub struct $appender<'s> {
            $( $x: &'s mut [f32], $y: &'s mut [f32], $z: &'s mut [f32], )*
            $( $cfield: &'s mut [$cty], )*
            room: usize,
            written: usize,
        }

        impl $appender<'_> {
            /// Appends one ray: one check against the room, then a store per column. Every column is a slice of
            /// exactly `room` entries cut in [`RayStream::append_with`], so once the appender is inlined there the
            /// compiler sees one length for all of them and drops the columns' own bounds checks.
            ///
            /// # Panics
            /// Past the room the appender was made with (for a queue: the deepest-first invariant was broken).
            #[inline(always)]
            pub fn push(&mut self, r: $record) {
                let i = self.written;
                assert!(i < self.room, "ray stream append past its room: the deepest-first invariant was broken");
                $( self.$x[i] = r.$vfield.x; self.$y[i] = r.$vfield.y; self.$z[i] = r.$vfield.z; )*
                $( self.$cfield[i] = r.$cfield; )*
                self.written = i + 1;
            }
        }

        impl<'a> $stream<'a> {
            /// An empty stream with room for `capacity` rays, allocated once in `arena`.
            pub fn with_capacity_in(capacity: usize, arena: &'a Bump) -> Self {
                $stream {
                    arena,
                    $(
                        $x: BVec::with_capacity_in(capacity, arena),
                        $y: BVec::with_capacity_in(capacity, arena),
                        $z: BVec::with_capacity_in(capacity, arena),
                    )*
                    $( $cfield: BVec::with_capacity_in(capacity, arena), )*
                }
            }

            /// The arena the stream lives in, for scratch streams of the same lifetime.
            pub fn arena(&self) -> &'a Bump {
                self.arena
            }

            /// Number of rays.
            pub fn len(&self) -> usize {
                self.$len.len()
            }

            /// True when the stream holds no rays.
            pub fn is_empty(&self) -> bool {
                self.$len.is_empty()
            }

            /// Rays the stream holds without growing.
            pub fn capacity(&self) -> usize {
                self.$len.capacity()
            }

            /// Removes every ray, keeping the storage.
            pub fn clear(&mut self) {
                self.truncate(0);
            }

            /// Keeps the first `len` rays.
            pub fn truncate(&mut self, len: usize) {
                $( self.$x.truncate(len); self.$y.truncate(len); self.$z.truncate(len); )*
                $( self.$cfield.truncate(len); )*
            }

            /// Moves rays `start..` to the end of `out`, column by column (a copy of each column's tail, not a
            /// record per ray), keeping their order; this stream keeps the first `start`.
            pub fn move_tail_into(&mut self, start: usize, out: &mut $stream<'_>) {
                $(
                    out.$x.extend_from_slice(&self.$x[start..]);
                    out.$y.extend_from_slice(&self.$y[start..]);
                    out.$z.extend_from_slice(&self.$z[start..]);
                )*
                $( out.$cfield.extend_from_slice(&self.$cfield[start..]); )*
                self.truncate(start);
            }

            /// Appends one ray.
            #[inline]
            pub fn push(&mut self, r: $record) {
                $( self.$x.push(r.$vfield.x); self.$y.push(r.$vfield.y); self.$z.push(r.$vfield.z); )*
                $( self.$cfield.push(r.$cfield); )*
            }

            /// Appends up to `room` rays, which `fill` pushes through the appender it is given, and returns what
            /// `fill` returns. The columns grow by `room` together (one length and capacity check each per call,
            /// not per ray), each append is one check and a store per column, and the room `fill` leaves unused
            /// is cut off again: for batches of rays made together (a packet of camera rays, one kind of child of
            /// a whole batch), where [`Self::push`] would check every column's length and capacity per ray.
            #[inline]
            pub fn append_with<R>(&mut self, room: usize, fill: impl FnOnce(&mut $appender<'_>) -> R) -> R {
                let start = self.len();
                let end = start + room;
                $( self.$x.resize(end, 0.0); self.$y.resize(end, 0.0); self.$z.resize(end, 0.0); )*
                $( self.$cfield.resize(end, $fill); )*
                let mut appender = $appender {
                    $(
                        $x: &mut self.$x[start..end],
                        $y: &mut self.$y[start..end],
                        $z: &mut self.$z[start..end],
                    )*
                    $( $cfield: &mut self.$cfield[start..end], )*
                    room,
                    written: 0,
                };
                let result = fill(&mut appender);
                let written = appender.written;
                self.truncate(start + written);
                result
            }

            /// Ray `i` as a record.
            #[inline]
            pub fn get(&self, i: usize) -> $record {
                $record {
                    $( $vfield: Vec3::new(self.$x[i], self.$y[i], self.$z[i]), )*
                    $( $cfield: self.$cfield[i], )*
                }
            }

            /// Overwrites ray `i`.
            #[inline]
            pub fn set(&mut self, i: usize, r: $record) {
                $( self.$x[i] = r.$vfield.x; self.$y[i] = r.$vfield.y; self.$z[i] = r.$vfield.z; )*
                $( self.$cfield[i] = r.$cfield; )*
            }

            /// Exchanges rays `i` and `j`.
            #[inline]
            pub fn swap(&mut self, i: usize, j: usize) {
                $( self.$x.swap(i, j); self.$y.swap(i, j); self.$z.swap(i, j); )*
                $( self.$cfield.swap(i, j); )*
            }

            $(
                $(#[$vmeta])*
                #[inline]
                pub fn $vfield(&self, i: usize) -> Vec3 {
                    Vec3::new(self.$x[i], self.$y[i], self.$z[i])
                }

                /// The x column of the field above.
                #[inline]
                pub fn $x(&self) -> &[f32] {
                    &self.$x
                }

                /// The y column of the field above.
                #[inline]
                pub fn $y(&self) -> &[f32] {
                    &self.$y
                }

                /// The z column of the field above.
                #[inline]
                pub fn $z(&self) -> &[f32] {
                    &self.$z
                }
            )*

            $(
                $(#[$cmeta])*
                ///
                /// (The whole column, one entry per ray.)
                #[inline]
                pub fn $cfield(&self) -> &[$cty] {
                    &self.$cfield
                }
            )*
        }
    };
}

soa_stream! {
    /// A batch of rays as structure of arrays, in an arena. The columns are private; every method keeps their
    /// lengths equal.
    pub struct RayStream;
    /// One ray with everything the pipeline carries for it, as pushed into or read from a [`RayStream`].
    pub struct RayRecord;
    /// Room for a batch of rays at the end of a [`RayStream`], written one record at a time:
    /// [`RayStream::append_with`].
    pub struct RayAppender;
    len: kind;
    split {
        /// Origin.
        origin: [ox, oy, oz],
        /// Direction (not necessarily normalised; shadow rays reach their light at `t = 1`).
        direction: [dx, dy, dz],
    }
    columns {
        /// Interval start.
        tnear: f32 = 0.0,
        /// Interval end.
        tfar: f32 = 0.0,
        /// Throughput: the weight of this ray's radiance in its pixel. For shadow rays, the whole contribution the
        /// light makes if the ray is unoccluded.
        weight: Vec3 = Vec3::ZERO,
        /// Pixel index `y * width + x`.
        pixel: u32 = 0,
        /// Sample index within the pixel.
        sample: u32 = 0,
        /// Bounce depth: camera rays are 0; a shadow ray has its parent hit's depth.
        depth: u16 = 0,
        /// The ray's type.
        kind: RayType = RayType::Primary,
        /// The dielectrics the ray travels inside.
        medium: MediumStack = MediumStack::VACUUM,
        /// Run key: rays spawned from one run of same-material hits in one packet share it (Manta's runs).
        run: u32 = 0,
        /// Path key: the camera ray's [`PathKey::ROOT`], then the parent's key and the child's slot hashed, set
        /// when the ray is spawned and never changed by a policy. Random numbers are keyed by it.
        key: PathKey = PathKey::ROOT,
        /// For multiple importance sampling where the ray meets an emitter: the solid-angle density with which its
        /// direction was sampled from a glossy lobe, times the number of such children its parent sent; 0 for a
        /// direction no light sample could also have produced (camera rays, mirrors, glass), which then sees an
        /// emitter with weight 1.
        lobe_pdf: f32 = 0.0,
        /// The instant the ray is traced at, in frames, within the shutter `[open, close]`: drawn once per camera
        /// sample ([`crate::rng::Dimension::Time`]) when something moves over an open shutter, and inherited by
        /// every ray of the path; the frame's time otherwise (then nothing reads it).
        time: f32 = 0.0,
    }
}

impl<'a> RayStream<'a> {
    /// Moves the last `count` rays (or all, if fewer) into `out`, which is cleared first, keeping their order.
    pub fn pop_batch_into(&mut self, count: usize, out: &mut RayStream<'_>) {
        out.clear();
        let start = self.len().saturating_sub(count);
        self.move_tail_into(start, out);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Full-width indices: 65,535 (which the old 16-bit packing confused with an empty slot) and `u32::MAX - 1`
    /// (the largest material index there can be) are media like any other.
    #[test]
    fn medium_stack_holds_full_width_material_indices() {
        for m in [0, 1, 65_535, 65_536, 1 << 31, u32::MAX - 1] {
            let inside = MediumStack::VACUUM.push(m);
            assert_eq!(inside.top(), Some(m), "{m}");
            assert!(inside.contains(m) && !MediumStack::VACUUM.contains(m), "{m}");
            assert_ne!(inside, MediumStack::VACUUM, "{m}");
            assert_eq!(inside.remove(m), MediumStack::VACUUM, "{m}");
        }
        // Nesting and leaving out of order.
        let s = MediumStack::VACUUM.push(65_535).push(u32::MAX - 1).push(7);
        assert_eq!(s.top(), Some(7));
        let s = s.remove(u32::MAX - 1);
        assert_eq!((s.top(), s.contains(65_535), s.contains(u32::MAX - 1)), (Some(7), true, false));
        assert_eq!(s.remove(7).top(), Some(65_535));
        // The empty slot is never a medium, and a fifth level drops the outermost.
        assert!(!MediumStack::VACUUM.contains(MediumStack::EMPTY));
        let deep = (1..=5).fold(MediumStack::VACUUM, |s, m| s.push(m));
        assert!(!deep.contains(1) && deep.contains(2) && deep.top() == Some(5));
    }

    #[test]
    fn streams_keep_their_columns_together() {
        let arena = Bump::new();
        let mut s = RayStream::with_capacity_in(4, &arena);
        let ray = |k: u32| RayRecord {
            origin: Vec3::splat(k as f32),
            direction: Vec3::new(1.0, k as f32, 0.0),
            tnear: 0.0,
            tfar: k as f32,
            weight: Vec3::ONE * k as f32,
            pixel: k,
            sample: k + 1,
            depth: k as u16,
            kind: RayType::GlossyReflection,
            medium: MediumStack::VACUUM.push(k),
            run: k * 2,
            key: PathKey::ROOT.child(RayType::GlossyReflection, k),
            lobe_pdf: 0.5 * k as f32,
            time: 0.25 * k as f32,
        };
        for k in 0..4 {
            s.push(ray(k));
        }
        s.swap(0, 3);
        assert_eq!((s.get(0), s.get(3)), (ray(3), ray(0)));
        s.set(1, ray(9));
        assert_eq!(s.get(1), ray(9));
        assert_eq!((s.ox()[1], s.pixel()[1], s.key()[1]), (9.0, 9, ray(9).key));
        let mut out = RayStream::with_capacity_in(4, &arena);
        s.pop_batch_into(2, &mut out);
        assert_eq!((s.len(), out.len(), out.get(1)), (2, 2, ray(0)));
        s.truncate(1);
        assert_eq!((s.len(), s.tfar().len(), s.lobe_pdf().len()), (1, 1, 1));
    }

    /// An append keeps only the rays pushed, in order after those already there, and every column as long as the
    /// stream; room left unused is cut off, and a push past the room panics.
    #[test]
    fn appends_keep_what_was_pushed_and_no_more() {
        let arena = Bump::new();
        let mut s = RayStream::with_capacity_in(2, &arena);
        let ray = |k: u32| RayRecord {
            origin: Vec3::new(k as f32, 1.0, 2.0),
            direction: Vec3::new(3.0, k as f32, 4.0),
            tnear: 0.5,
            tfar: k as f32,
            weight: Vec3::splat(k as f32),
            pixel: k,
            sample: k + 7,
            depth: 3,
            kind: RayType::Refraction,
            medium: MediumStack::VACUUM.push(k),
            run: k * 3,
            key: PathKey::ROOT.child(RayType::Refraction, k),
            lobe_pdf: 0.25,
            time: 0.75,
        };
        s.push(ray(0));
        let returned = s.append_with(5, |a| {
            (1..4).for_each(|k| a.push(ray(k)));
            "filled"
        });
        assert_eq!(returned, "filled");
        assert_eq!((s.len(), s.ox().len(), s.dz().len(), s.time().len(), s.key().len()), (4, 4, 4, 4, 4));
        assert_eq!((0..4).map(|k| s.get(k)).collect::<Vec<_>>(), (0..4).map(ray).collect::<Vec<_>>());
        s.append_with(3, |_| {});
        assert_eq!((s.len(), s.medium().len()), (4, 4));
        let overflow = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            s.append_with(1, |a| (0..2).for_each(|k| a.push(ray(k))));
        }));
        assert!(overflow.is_err(), "a push past the room must panic");
    }
}
